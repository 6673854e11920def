#version 460
//! sort_scatter: one workgroup moves one 4096-key block (and its values) to their sorted places
//! for this pass's digit. Each invocation owns 16 consecutive keys; a digit-major scan of the
//! per-invocation counts gives every key a rank that keeps the input order among equal digits,
//! so the pass, and the whole sort, is stable.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    U32Buf keys_in;    // [count] u32
    U32Buf vals_in;    // [count] u32
    U32Buf state;      // [8] u32 from sort_setup: count at 0
    U32Buf hist;       // [16, stride] u32, exclusive-scanned: global start of (digit, block)
    U32Buf keys_out;   // out [count] u32
    U32Buf vals_out;   // out [count] u32
    uint stride;
    uint shift;
} pc;

shared uint sh_cnt[BINS * WG];   // [digit, invocation], then its exclusive prefix
shared uint sh_base[BINS];       // global start of the digit minus its block-local start

#include "common/block_scan.glsl"

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    if (block * BLOCK >= count) return;
    uint t = gl_LocalInvocationID.x;
    uint first = block * BLOCK + t * ITEMS;

    uint keys[ITEMS];
    uvec4 c = uvec4(0u);
    for (uint k = 0u; k < ITEMS; k++) {
        uint i = first + k;
        keys[k] = i < count ? pc.keys_in.v[i] : 0u;
        if (i < count) packed_inc(c, (keys[k] >> pc.shift) & (BINS - 1u));
    }
    for (uint d = 0u; d < BINS; d++) sh_cnt[d * WG + t] = packed_get(c, d);
    barrier();

    // Invocation t scans entries [16t, 16t + 16) of the digit-major table.
    uint s = 0u;
    for (uint j = 0u; j < 16u; j++) {
        uint x = sh_cnt[t * 16u + j];
        sh_cnt[t * 16u + j] = s;
        s += x;
    }
    block_scan(t, s);

    if (t < BINS) {
        uint e = t * WG;
        uint local_start = sh_cnt[e] + sh_part[e >> 4u] + sh_part2[t];
        sh_base[t] = pc.hist.v[t * pc.stride + block] - local_start;
    }
    barrier();

    uvec4 run = uvec4(0u);
    for (uint k = 0u; k < ITEMS; k++) {
        uint i = first + k;
        if (i >= count) break;
        uint d = (keys[k] >> pc.shift) & (BINS - 1u);
        uint e = d * WG + t;
        uint pos = sh_base[d] + sh_cnt[e] + sh_part[e >> 4u] + sh_part2[d] + packed_get(run, d);
        packed_inc(run, d);
        pc.keys_out.v[pos] = keys[k];
        pc.vals_out.v[pos] = pc.vals_in.v[i];
    }
}
