#version 460
//! pack_features: one invocation writes one Gaussian's sixteen splatted features for the
//! training render: its colour (sigmoid of the colour logits), its camera-space surface normal
//! with y and z negated (the release's normal maps), its segmentation colour (sigmoid of the
//! segmentation logits), its camera-space depth z, its auxiliary colour (sigmoid of the
//! `rgb_aux` logits) and its canonical position as a colour (the release's seam map:
//! ((x - centre) / half_extent + 1) / 2 per axis, x the template point plus its offset).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  color_logits;  // [N,3] f32
    F32In  seg_logits;    // [N,3] f32
    F32In  aux_logits;    // [N,3] f32
    F32In  normals;       // [N,3] f32 unit normals, camera space
    F32In  means;         // [N,3] f32 posed means, camera space
    F32In  canonical;     // [N,3] f32 template points
    F32In  offsets;       // [N,3] f32 their canonical offsets
    F32Buf features;      // out [N,16] f32
    float centre[3];      // the seam map's origin (the template's mean)
    float inv_half_extent;
    uint n;
    uint _pad;
} pc;

float sigmoid(float x) { return 1.0 / (1.0 + exp(-x)); }

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint f = 16u * i;
    for (uint c = 0u; c < 3u; c++) {
        uint k = 3u * i + c;
        pc.features.v[f + c] = sigmoid(pc.color_logits.v[k]);
        pc.features.v[f + 3u + c] = (c == 0u ? 1.0 : -1.0) * pc.normals.v[k];
        pc.features.v[f + 6u + c] = sigmoid(pc.seg_logits.v[k]);
        pc.features.v[f + 10u + c] = sigmoid(pc.aux_logits.v[k]);
        float x = pc.canonical.v[k] + pc.offsets.v[k];
        pc.features.v[f + 13u + c] = ((x - pc.centre[c]) * pc.inv_half_extent + 1.0) * 0.5;
    }
    pc.features.v[f + 9u] = pc.means.v[3u * i + 2u];
}
