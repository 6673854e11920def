#version 460
//! sort_scan: one workgroup replaces the digit-major histogram (256 x blocks u32, the block
//! count from sort_setup) by its exclusive prefix sum. Each invocation owns one contiguous
//! chunk: one pass sums it, a scan of the 256 sums in shared memory offsets the chunks, a second
//! pass writes. A single workgroup keeps a sort pass to three dependent dispatches (count, scan,
//! scatter) without relying on forward progress between workgroups; its loops stay far below
//! lavapipe's 65,535-iteration limit (about 6,000 at 50 million keys).
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup scans the whole table

layout(push_constant, scalar) uniform Push {
    U32In  state;     // [8] u32 from sort_setup: blocks at 5
    UVec4Buf hist;    // [256 * blocks] u32 read as uvec4, scanned in place
} pc;

shared uint sh_sum[SORT_WG];

void main() {
    uint n4 = SORT_BINS * pc.state.v[5] / 4u;
    uint t = gl_LocalInvocationID.x;
    uint chunk = (n4 + SORT_WG - 1u) / SORT_WG;
    uint begin = min(t * chunk, n4), end = min(begin + chunk, n4);
    uint s = 0u;
    for (uint q = begin; q < end; q++) {
        uvec4 v = pc.hist.v[q];
        s += v.x + v.y + v.z + v.w;
    }
    sh_sum[t] = s;
    barrier();
    if (t == 0u) {
        uint run = 0u;
        for (uint j = 0u; j < SORT_WG; j++) {
            uint x = sh_sum[j];
            sh_sum[j] = run;
            run += x;
        }
    }
    barrier();
    uint run = sh_sum[t];
    for (uint q = begin; q < end; q++) {
        uvec4 v = pc.hist.v[q];
        uvec4 o;
        o.x = run; run += v.x;
        o.y = run; run += v.y;
        o.z = run; run += v.z;
        o.w = run; run += v.w;
        pc.hist.v[q] = o;
    }
}
