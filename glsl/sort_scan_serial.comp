#version 460
//! sort_scan_serial: one workgroup turns the serial layout's segment-major counts
//! (hist[segment * 2^bits + digit], from sort_count_serial) into each (segment, digit)'s first
//! place in the pass's output, in place: digit-major order, segments in order within a digit,
//! so equal digits keep their input order. Invocation t owns digits t, t + 256, ... (OWN of
//! them, up to SORT_SERIAL_BINS / 256): it sums each over the segments, one invocation scans the
//! digits' sums in shared memory into their starts, a second walk writes the running starts.
//! Two walks of the segments (at most 4,096 for 128 million keys) stay below lavapipe's 65,535
//! loop iterations; neighbouring lanes read neighbouring counters.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/sort.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup scans the whole table
// Digits an invocation owns: max(1, 2^bits / 256), fixed per pipeline so that its sums stay
// in registers and a narrow digit's scan does not run the wide one's masked loads (with eight
// for 256 bins, llvmpipe ran seven masked lane loops a segment: the frame's sorts 3.4 -> 5.1 ms).
layout(constant_id = 0) const uint OWN = 1u;

layout(push_constant, scalar) uniform Push {
    U32In  state;    // [16] u32 from sort_setup: segments at 11
    U32Buf hist;     // [segments, 2^bits] u32 counts, replaced by starts
    uint bits;       // the digit's width, 1..SORT_SERIAL_BITS
    uint _pad;
} pc;

shared uint sh_sum[SORT_SERIAL_BINS];

void main() {
    uint segments = pc.state.v[11];
    uint bins = 1u << pc.bits;
    uint t = gl_LocalInvocationID.x;
    // Digits past `bins` (a narrower digit) are neither read nor written; with 256 bins or
    // fewer each invocation owns at most one.
    uint s[OWN];
    [[unroll]] for (uint i = 0u; i < OWN; i++) s[i] = 0u;
    for (uint g = 0u; g < segments; g++) {
        [[unroll]] for (uint i = 0u; i < OWN; i++) {
            uint d = t + 256u * i;
            if (d < bins) s[i] += pc.hist.v[g * bins + d];
        }
    }
    [[unroll]] for (uint i = 0u; i < OWN; i++) sh_sum[t + 256u * i] = s[i];
    barrier();
    if (t == 0u) {
        uint run = 0u;
        for (uint j = 0u; j < bins; j++) {
            uint x = sh_sum[j];
            sh_sum[j] = run;
            run += x;
        }
    }
    barrier();
    [[unroll]] for (uint i = 0u; i < OWN; i++) s[i] = sh_sum[t + 256u * i];
    for (uint g = 0u; g < segments; g++) {
        [[unroll]] for (uint i = 0u; i < OWN; i++) {
            uint d = t + 256u * i;
            if (d < bins) {
                uint x = pc.hist.v[g * bins + d];
                pc.hist.v[g * bins + d] = s[i];
                s[i] += x;
            }
        }
    }
}
