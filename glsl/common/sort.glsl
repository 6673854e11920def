// Constants of the portable radix sort: 4-bit digits, 256 invocations, 16 keys each.
// Each invocation owns 16 consecutive keys, which keeps ranks stable with no subgroup
// operation and no assumption on subgroup size.
const uint SORT_RADIX_BITS = 4u;
const uint SORT_BINS = 16u;
const uint SORT_WG = 256u;
const uint SORT_ITEMS = 16u;
const uint SORT_BLOCK = SORT_WG * SORT_ITEMS;

// Sixteen 8-bit counters packed in a uvec4 (an invocation counts at most 16 keys).
uint packed_get(uvec4 c, uint d) { return (c[d >> 2u] >> ((d & 3u) * 8u)) & 0xffu; }
void packed_inc(inout uvec4 c, uint d) { c[d >> 2u] += 1u << ((d & 3u) * 8u); }
