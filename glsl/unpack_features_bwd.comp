#version 460
//! unpack_features_bwd: one invocation takes one Gaussian's gradient on its ten packed
//! features (pack_features) back to what they came from: the colour and segmentation logits
//! (through the sigmoid, from the packed values), the camera-space normal (un-negating y and
//! z) and the posed mean's z, which it adds to the mean's gradient from the render.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  features;      // [N,10] f32 from pack_features
    F32In  v_features;    // [N,10] f32
    F32Buf v_color;       // out [N,3] f32 d / d colour logits
    F32Buf v_seg;         // out [N,3] f32 d / d segmentation logits
    F32Buf v_normals;     // out [N,3] f32 d / d normals
    F32Buf v_means;       // in/out [N,3] f32 d / d posed means, the z path added
    uint n;
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint f = 10u * i;
    for (uint c = 0u; c < 3u; c++) {
        float y = pc.features.v[f + c];
        pc.v_color.v[3u * i + c] = pc.v_features.v[f + c] * y * (1.0 - y);
        float s = pc.features.v[f + 6u + c];
        pc.v_seg.v[3u * i + c] = pc.v_features.v[f + 6u + c] * s * (1.0 - s);
        pc.v_normals.v[3u * i + c] = (c == 0u ? 1.0 : -1.0) * pc.v_features.v[f + 3u + c];
    }
    pc.v_means.v[3u * i + 2u] += pc.v_features.v[f + 9u];
}
