#version 460
//! sort_scatter: one workgroup moves one 4096-key block (and its values) to their sorted places
//! for this pass's digit. Each invocation owns 16 consecutive keys; a digit-major scan of the
//! per-invocation counts gives every key a rank that keeps the input order among equal digits,
//! so the pass, and the whole sort, is stable.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = SORT_BLOCK;

layout(push_constant, scalar) uniform Push {
    UVec4In  keys_in;  // [count] u32, read as uvec4
    UVec4In  vals_in;  // [count] u32, read as uvec4
    U32In  state;      // [8] u32 from sort_setup: count at 0
    U32In  hist;       // [16, stride] u32, exclusive-scanned: global start of (digit, block)
    U32Buf keys_out;   // out [count] u32
    U32Buf vals_out;   // out [count] u32
    uint stride;
    uint shift;
} pc;

shared uint sh_cnt[SORT_BINS * SORT_WG];   // [digit, invocation], then its exclusive prefix
shared uint sh_base[SORT_BINS];       // global start of the digit minus its block-local start

#include "common/block_scan.glsl"

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    if (block * SORT_BLOCK >= count) return;
    uint t = gl_LocalInvocationID.x;
    uint first = block * SORT_BLOCK + t * SORT_ITEMS;

    // The invocation's 16 keys and values as four uvec4 each.
    uvec4 keys[4];
    uvec4 vals[4];
    uvec4 c = uvec4(0u);
    for (uint q = 0u; q < 4u; q++) {
        bool any = first + 4u * q < count;
        keys[q] = any ? pc.keys_in.v[first / 4u + q] : uvec4(0u);
        vals[q] = any ? pc.vals_in.v[first / 4u + q] : uvec4(0u);
        for (uint l = 0u; l < 4u; l++) {
            if (first + 4u * q + l < count) packed_inc(c, (keys[q][l] >> pc.shift) & (SORT_BINS - 1u));
        }
    }
    for (uint d = 0u; d < SORT_BINS; d++) sh_cnt[d * SORT_WG + t] = packed_get(c, d);
    barrier();

    // Invocation t scans entries [16t, 16t + 16) of the digit-major table.
    uint s = 0u;
    for (uint j = 0u; j < 16u; j++) {
        uint x = sh_cnt[t * 16u + j];
        sh_cnt[t * 16u + j] = s;
        s += x;
    }
    block_scan(t, s);

    if (t < SORT_BINS) {
        uint e = t * SORT_WG;
        uint local_start = sh_cnt[e] + sh_part[e >> 4u] + sh_part2[t];
        sh_base[t] = pc.hist.v[t * pc.stride + block] - local_start;
    }
    barrier();
    // Turn every entry into the global position of the next key of its (digit, invocation):
    // invocation t owns entries [16t, 16t + 16), all of digit t / 16.
    uint add = sh_part[t] + sh_part2[t >> 4u] + sh_base[t >> 4u];
    for (uint j = 0u; j < 16u; j++) sh_cnt[t * 16u + j] += add;
    barrier();

    // Entry (d, t) is read and bumped by invocation t alone: no race.
    for (uint k = 0u; k < SORT_ITEMS; k++) {
        uint i = first + k;
        if (i >= count) break;
        uint key = keys[k >> 2u][k & 3u];
        uint e = ((key >> pc.shift) & (SORT_BINS - 1u)) * SORT_WG + t;
        uint pos = sh_cnt[e];
        sh_cnt[e] = pos + 1u;
        pc.keys_out.v[pos] = key;
        pc.vals_out.v[pos] = vals[k >> 2u][k & 3u];
    }
}
