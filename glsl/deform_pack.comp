#version 460
//! deform_pack: one invocation writes one float of a dense layer's weights for `deform_dense`:
//! row r's K weights from vec4 r K4 of a DENSE_W_VEC4-vec4 range, then the rows' biases in a
//! range of MAX_HIDDEN floats (zero where the layer has no such row or column, or no bias).
//! W[r, k] is read at w_off + r rs + k cs of the packed parameters, so a transposed layer is the
//! same pack with the strides swapped.
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  params;     // the network's packed parameters
    F32Buf packed;     // out [DENSE_W_VEC4 * 4 + MAX_HIDDEN] f32
    uint w_off;
    uint rs;           // W's row stride
    uint cs;           // W's column stride
    uint b_off;        // the biases' offset (has_bias 0: zero biases)
    uint has_bias;
    uint rows;
    uint k;            // K
    uint _pad;
} pc;

void main() {
    uint e = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint wlen = DENSE_W_VEC4 * 4u, k4 = (pc.k + 3u) / 4u;
    if (e >= wlen + MAX_HIDDEN) return;
    float v = 0.0;
    if (e < wlen) {
        uint r = e / (4u * k4), c = e % (4u * k4);
        if (r < pc.rows && c < pc.k) v = pc.params.v[pc.w_off + r * pc.rs + c * pc.cs];
    } else {
        uint r = e - wlen;
        if (r < pc.rows && pc.has_bias == 1u) v = pc.params.v[pc.b_off + r];
    }
    pc.packed.v[e] = v;
}
