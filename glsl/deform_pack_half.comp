#version 460
//! deform_pack_half: one invocation writes one u32 (two half floats) of a dense layer's weights
//! for `deform_dense_fp16`: row r's K weights, rounded to half precision, from uvec4 r K8 (K8 =
//! ceil(K / 8), eight halves a uvec4) of a DENSE_W_VEC4 / 2-uvec4 range, zero where the layer
//! has no such row or column (the biases stay f32, in `deform_pack`'s range). W[r, k] is read
//! as `deform_pack` reads it. Plain u32 stores and `packHalf2x16`: no 16-bit storage needed.
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  params;     // the network's packed parameters
    U32Buf packed;     // out [DENSE_W_VEC4 * 2] u32, two halves each
    uint w_off;
    uint rs;           // W's row stride
    uint cs;           // W's column stride
    uint rows;
    uint k;            // K
    uint _pad;
} pc;

float weight(uint r, uint c) {
    return r < pc.rows && c < pc.k ? pc.params.v[pc.w_off + r * pc.rs + c * pc.cs] : 0.0;
}

void main() {
    uint e = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint row = 8u * ((pc.k + 7u) / 8u);    // halves a row
    if (e >= DENSE_W_VEC4 * 2u) return;
    uint r = 2u * e / row, c = 2u * e % row;
    pc.packed.v[e] = packHalf2x16(vec2(weight(r, c), weight(r, c + 1u)));
}
