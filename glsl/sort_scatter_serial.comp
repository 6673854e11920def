#version 460
//! sort_scatter_serial: one invocation walks its segment's keys in order (the serial layout,
//! common/sort.glsl) and moves each key and value to its digit's next place, its counter in
//! hist (sort_scan_serial's starts, bumped in place) read and bumped by this invocation alone:
//! a stable pass with no shared memory, no barrier and no local sort. Keys and values come as
//! u32 texels (one gather for eight lanes on lavapipe). The passes between the first and the
//! last keep each key with its value as one (key, value) pair (IN_PAIRS, OUT_PAIRS: one uvec2
//! texel fetch and one 64-bit store a key instead of two of each, and half the write streams
//! a segment keeps open).
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = SORT_SERIAL_WG) in;

layout(set = 0, binding = 0) uniform utextureBuffer keys_t;   // [count] u32, or [count] uvec2 pairs (IN_PAIRS)
layout(set = 0, binding = 1) uniform utextureBuffer vals_t;   // [count] u32 (not read with IN_PAIRS)

layout(constant_id = 0) const bool IN_PAIRS = false;
layout(constant_id = 1) const bool OUT_PAIRS = false;
// Each key's value is its index (`RadixSort::record_indexed`, a first pass): vals_t is not
// read, and the producer of the keys stores no values.
layout(constant_id = 2) const bool INDEXED = false;

layout(push_constant, scalar) uniform Push {
    U32In  state;      // [16] u32 from sort_setup: count at 0, segments at 11, segment length at 12
    U32Buf hist;       // [segments, 2^bits] u32 next place of each (segment, digit), bumped
    U32Buf keys_out;   // out [count] u32, or [count] uvec2 pairs (OUT_PAIRS)
    U32Buf vals_out;   // out [count] u32 (not written with OUT_PAIRS)
    uint shift;        // bit offset of this pass's digit
    uint bits;         // the digit's width, 1..SORT_SERIAL_BITS
} pc;

void main() {
    uint seg = flat_workgroup() * SORT_SERIAL_WG + gl_LocalInvocationID.x;
    if (seg >= pc.state.v[11]) return;
    uint count = pc.state.v[0];
    uint len = pc.state.v[12];
    uint mask = (1u << pc.bits) - 1u;
    uint row = seg << pc.bits;
    uint begin = seg * len;
    uint end = min(begin + len, count);
    uint shift = pc.shift;
    for (uint i = begin; i < end; i++) {
        uvec2 kv;
        if (IN_PAIRS) {
            kv = texelFetch(keys_t, int(i)).xy;
        } else {
            kv = uvec2(texelFetch(keys_t, int(i)).x, INDEXED ? i : texelFetch(vals_t, int(i)).x);
        }
        uint c = row + ((kv.x >> shift) & mask);
        uint dst = pc.hist.v[c];
        pc.hist.v[c] = dst + 1u;
        if (OUT_PAIRS) {
            PairsBuf(uint64_t(pc.keys_out)).v[dst] = packUint2x32(kv);
        } else {
            pc.keys_out.v[dst] = kv.x;
            pc.vals_out.v[dst] = kv.y;
        }
    }
}
