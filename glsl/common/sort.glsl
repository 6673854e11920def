// Constants of the portable radix sort: 8-bit digits, 256 invocations, 16 keys each (a block
// of 4096 keys a workgroup). A block's keys are ranked by a stable local sort in shared memory
// (two 4-bit passes over the digit), which needs no subgroup operation and no assumption on
// subgroup size.
const uint SORT_RADIX_BITS = 8u;
const uint SORT_BINS = 256u;
const uint SORT_WG = 256u;
const uint SORT_ITEMS = 16u;
const uint SORT_BLOCK = SORT_WG * SORT_ITEMS;

// Sixteen 8-bit counters packed in a uvec4 (an invocation counts at most 16 keys).
uint packed_get(uvec4 c, uint d) { return (c[d >> 2u] >> ((d & 3u) * 8u)) & 0xffu; }
void packed_inc(inout uvec4 c, uint d) { c[d >> 2u] += 1u << ((d & 3u) * 8u); }

// The serial layout (a CPU device's: `sort_count_serial`, `sort_scan_serial`,
// `sort_scatter_serial`): one invocation walks one segment of consecutive keys in order, with
// its own 256 counters, as a CPU radix sort does; sort_setup picks the segment length from the
// count (about 512 segments, 1,024 to 16,384 keys each, so an invocation's loops stay far below
// lavapipe's 65,535 iterations and the counter table below a quarter of the keys).
const uint SORT_SERIAL_WG = 16u;
const uint SORT_SEGMENTS = 512u;
const uint SORT_SEG_MIN = 1024u;
const uint SORT_SEG_MAX = 16384u;
