#version 460
//! unpack_features_bwd: one invocation takes one Gaussian's gradient on its sixteen packed
//! features (pack_features) back to what they came from: the colour, segmentation and
//! auxiliary colour logits (through the sigmoid, from the packed values), the camera-space
//! normal (un-negating y and z) and the posed mean's z, which it adds to the mean's gradient
//! from the render. The seam map's channels carry no gradient. With `aux_to_color` the
//! auxiliary channels' gradient belongs to the colour instead (the photo's seam term renders
//! the colour, geometry detached, in those channels' place) and `rgb_aux` gets none.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  features;      // [N,16] f32 from pack_features
    F32In  v_features;    // [N,16] f32
    F32Buf v_color;       // out [N,3] f32 d / d colour logits
    F32Buf v_seg;         // out [N,3] f32 d / d segmentation logits
    F32Buf v_aux;         // out [N,3] f32 d / d auxiliary colour logits
    F32Buf v_normals;     // out [N,3] f32 d / d normals
    F32Buf v_means;       // in/out [N,3] f32 d / d posed means, the z path added
    uint n;
    uint aux_to_color;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint f = 16u * i;
    for (uint c = 0u; c < 3u; c++) {
        uint k = 3u * i + c;
        float y = pc.features.v[f + c];
        float a = pc.features.v[f + 10u + c];
        float g_aux = pc.v_features.v[f + 10u + c];
        float g_col = pc.v_features.v[f + c] + (pc.aux_to_color != 0u ? g_aux : 0.0);
        pc.v_color.v[k] = g_col * y * (1.0 - y);
        pc.v_aux.v[k] = pc.aux_to_color != 0u ? 0.0 : g_aux * a * (1.0 - a);
        float s = pc.features.v[f + 6u + c];
        pc.v_seg.v[k] = pc.v_features.v[f + 6u + c] * s * (1.0 - s);
        pc.v_normals.v[k] = (c == 0u ? 1.0 : -1.0) * pc.v_features.v[f + 3u + c];
    }
    pc.v_means.v[3u * i + 2u] += pc.v_features.v[f + 9u];
}
