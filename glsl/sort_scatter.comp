#version 460
//! sort_scatter: one workgroup moves one 4096-key block (and its values) to their sorted places
//! for this pass's 8-bit digit. The block is first sorted stably by the digit in shared memory,
//! as (digit, local index) entries, in two 4-bit passes (each invocation ranks 16 consecutive
//! entries with packed counters and a digit-major scan); an entry's rank among equal digits is
//! then its local position minus the digit's first, so the pass, and the whole sort, is stable.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = SORT_BLOCK;

// Each key's value is its index (`RadixSort::record_indexed`, a first pass): vals_in and
// vals_at are not read.
layout(constant_id = 0) const bool INDEXED = false;

layout(push_constant, scalar) uniform Push {
    UVec4In  keys_in;  // [count] u32, read as uvec4
    UVec4In  vals_in;  // [count] u32, read as uvec4
    U32In  keys_at;    // keys_in again, read one key at a time (the gather)
    U32In  vals_at;    // vals_in again
    U32In  state;      // [8] u32 from sort_setup: count at 0, blocks at 5
    U32In  hist;       // [256, blocks] u32, exclusive-scanned: global start of (digit, block)
    U32Buf keys_out;   // out [count] u32
    U32Buf vals_out;   // out [count] u32
    uint shift;
    uint bits;         // digit bits this pass sorts (1..8): one local 4-bit pass per 4 bits
} pc;

// Entries (digit << 12 | local index) in local order; during a 4-bit pass, the digit-major
// counters [16, invocation] instead (every entry is in registers then).
shared uint sh[SORT_BLOCK];
shared uint sh_first[SORT_BINS];   // each digit's first position in the sorted block

#include "common/block_scan.glsl"

void main() {
    uint block = flat_workgroup();
    uint count = pc.state.v[0];
    uint blocks = pc.state.v[5];
    if (block >= blocks) return;
    uint t = gl_LocalInvocationID.x;
    uint valid = min(SORT_BLOCK, count - block * SORT_BLOCK);
    uint ent[SORT_ITEMS];
    [[unroll]] for (uint q = 0u; q < 4u; q++) {
        uint lp = t * SORT_ITEMS + 4u * q;
        uvec4 key = lp < valid ? pc.keys_in.v[(block * SORT_BLOCK + lp) / 4u] : uvec4(0u);
        [[unroll]] for (uint l = 0u; l < 4u; l++) {
            uint d = (key[l] >> pc.shift) & (SORT_BINS - 1u);
            ent[4u * q + l] = (d << 12u) | (lp + l);
        }
    }

    for (uint pass = 0u; pass < (pc.bits + 3u) / 4u; pass++) {
        uint nib = 12u + 4u * pass;
        uvec4 c = uvec4(0u);
        [[unroll]] for (uint k = 0u; k < SORT_ITEMS; k++) {
            if (t * SORT_ITEMS + k < valid) packed_inc(c, (ent[k] >> nib) & 15u);
        }
        barrier(); // earlier readers of `sh` are done
        [[unroll]] for (uint d = 0u; d < 16u; d++) sh[d * SORT_WG + t] = packed_get(c, d);
        barrier();
        uint s = 0u;
        for (uint j = 0u; j < 16u; j++) {
            uint x = sh[t * 16u + j];
            sh[t * 16u + j] = s;
            s += x;
        }
        block_scan(t, s);
        uint add = sh_part[t] + sh_part2[t >> 4u];
        for (uint j = 0u; j < 16u; j++) sh[t * 16u + j] += add;
        barrier();
        // Counter (d, t) is read and bumped by invocation t alone: no race.
        uint pos[SORT_ITEMS];
        [[unroll]] for (uint k = 0u; k < SORT_ITEMS; k++) {
            pos[k] = 0u;
            if (t * SORT_ITEMS + k < valid) {
                uint e = ((ent[k] >> nib) & 15u) * SORT_WG + t;
                pos[k] = sh[e];
                sh[e] = pos[k] + 1u;
            }
        }
        barrier(); // every counter read before entries overwrite them
        [[unroll]] for (uint k = 0u; k < SORT_ITEMS; k++) {
            if (t * SORT_ITEMS + k < valid) sh[pos[k]] = ent[k];
        }
        barrier();
        [[unroll]] for (uint k = 0u; k < SORT_ITEMS; k++) ent[k] = sh[t * SORT_ITEMS + k];
    }

    // A digit's first position is where the sorted digits change.
    for (uint j = 0u; j < SORT_ITEMS; j++) {
        uint p = j * SORT_WG + t;
        if (p >= valid) break;
        uint d = sh[p] >> 12u;
        if (p == 0u || (sh[p - 1u] >> 12u) != d) sh_first[d] = p;
    }
    barrier();
    for (uint j = 0u; j < SORT_ITEMS; j++) {
        uint p = j * SORT_WG + t;
        if (p >= valid) break;
        uint e = sh[p];
        uint d = e >> 12u;
        uint g = block * SORT_BLOCK + (e & 4095u);
        uint dst = pc.hist.v[d * blocks + block] + (p - sh_first[d]);
        pc.keys_out.v[dst] = pc.keys_at.v[g];
        pc.vals_out.v[dst] = INDEXED ? g : pc.vals_at.v[g];
    }
}
