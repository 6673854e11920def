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
// its own counters (2^bits for a digit of `bits`, at most SORT_SERIAL_BITS), as a CPU radix
// sort does; sort_setup picks the segment length from the count (about 256 segments, 1,024 to
// 32,768 keys each, so an invocation's loops, 2,048 counters and its keys, stay below
// lavapipe's 65,535 iterations; the host widens the digit only where the counter table stays
// within an eighth of the keys, `serial_digit_max`). Fewer, longer segments than 512 of at
// most 16,384 keys: at 10 million keys and 11-bit digits the scan, one workgroup, took 27 of
// 301 ms, now 9 of 273.
const uint SORT_SERIAL_WG = 16u;
const uint SORT_SERIAL_BITS = 11u;
const uint SORT_SERIAL_BINS = 2048u;
const uint SORT_SEGMENTS = 256u;
const uint SORT_SEG_MIN = 1024u;
const uint SORT_SEG_MAX = 32768u;
