#version 460
//! sort_scan_serial: one workgroup turns the serial layout's segment-major counts
//! (hist[segment * 256 + digit], from sort_count_serial) into each (segment, digit)'s first
//! place in the pass's output, in place: digit-major order, segments in order within a digit,
//! so equal digits keep their input order. Invocation d owns digit d: it sums the digit's
//! counts over the segments, a scan of the 256 sums in shared memory gives the digit's start,
//! a second walk writes the running starts. Two walks of at most ~8,200 segments each (128
//! million keys) stay below lavapipe's 65,535 loop iterations.
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup scans the whole table

layout(push_constant, scalar) uniform Push {
    U32In  state;    // [16] u32 from sort_setup: segments at 11
    U32Buf hist;     // [segments, 256] u32 counts, replaced by starts
} pc;

shared uint sh_sum[SORT_BINS];

void main() {
    uint segments = pc.state.v[11];
    uint d = gl_LocalInvocationID.x;
    uint s = 0u;
    for (uint g = 0u; g < segments; g++) s += pc.hist.v[g * SORT_BINS + d];
    sh_sum[d] = s;
    barrier();
    if (d == 0u) {
        uint run = 0u;
        for (uint j = 0u; j < SORT_BINS; j++) {
            uint x = sh_sum[j];
            sh_sum[j] = run;
            run += x;
        }
    }
    barrier();
    uint run = sh_sum[d];
    for (uint g = 0u; g < segments; g++) {
        uint x = pc.hist.v[g * SORT_BINS + d];
        pc.hist.v[g * SORT_BINS + d] = run;
        run += x;
    }
}
