#version 460
//! pack_features: one invocation writes one Gaussian's ten splatted features for the training
//! render: its colour (sigmoid of the colour logits), its camera-space surface normal with y
//! and z negated (the release's normal maps), its segmentation colour (sigmoid of the
//! segmentation logits) and its camera-space depth z.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  color_logits;  // [N,3] f32
    F32In  seg_logits;    // [N,3] f32
    F32In  normals;       // [N,3] f32 unit normals, camera space
    F32In  means;         // [N,3] f32 posed means, camera space
    F32Buf features;      // out [N,10] f32
    uint n;
    uint _pad;
} pc;

float sigmoid(float x) { return 1.0 / (1.0 + exp(-x)); }

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint f = 10u * i;
    for (uint c = 0u; c < 3u; c++) {
        pc.features.v[f + c] = sigmoid(pc.color_logits.v[3u * i + c]);
        pc.features.v[f + 3u + c] = (c == 0u ? 1.0 : -1.0) * pc.normals.v[3u * i + c];
        pc.features.v[f + 6u + c] = sigmoid(pc.seg_logits.v[3u * i + c]);
    }
    pc.features.v[f + 9u] = pc.means.v[3u * i + 2u];
}
