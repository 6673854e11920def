#version 460
//! sort_count_serial: one invocation counts the digits (`bits` wide, at most SORT_SERIAL_BITS)
//! of one segment of consecutive keys (the serial layout, common/sort.glsl) at the pass's shift
//! into its own row of the segment-major table hist[segment * 2^bits + digit], zeroed first,
//! so nothing needs clearing and no two invocations touch the same counter. Keys come as u32
//! texels: eight lanes' keys, a segment length apart, are one gather on lavapipe, where a
//! storage load loops over lanes. With IN_PAIRS the keys are the .x of (key, value) pairs (a
//! middle pass's input, see sort_scatter_serial).
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = SORT_SERIAL_WG) in;

layout(set = 0, binding = 0) uniform utextureBuffer keys_t;   // [count] u32, or [count] uvec2 (IN_PAIRS)

layout(constant_id = 0) const bool IN_PAIRS = false;

layout(push_constant, scalar) uniform Push {
    U32In  state;    // [16] u32 from sort_setup: count at 0, segments at 11, segment length at 12
    U32Buf hist;     // out [segments, 2^bits] u32
    uint shift;      // bit offset of this pass's digit
    uint bits;       // the digit's width, 1..SORT_SERIAL_BITS
} pc;

void main() {
    uint seg = flat_workgroup() * SORT_SERIAL_WG + gl_LocalInvocationID.x;
    if (seg >= pc.state.v[11]) return;
    uint count = pc.state.v[0];
    uint len = pc.state.v[12];
    uint bins = 1u << pc.bits;
    uint row = seg * bins;
    for (uint d = 0u; d < bins; d++) pc.hist.v[row + d] = 0u;
    uint begin = seg * len;
    uint end = min(begin + len, count);
    uint shift = pc.shift;
    for (uint i = begin; i < end; i++) {
        uint d = (texelFetch(keys_t, int(i)).x >> shift) & (bins - 1u);
        pc.hist.v[row + d] += 1u;
    }
}
