#version 460
//! face_features: one invocation takes one Gaussian of the face patch's render (the release's
//! `render_face_img`, `render_face_mask`, `render_img_geo_detach` and the face's seam map at
//! the patch camera), from the training render's packed features and the face flag f (1 on the
//! eyes and the expression's region, 0 elsewhere). Mode 0 writes its sixteen features: the
//! initial colour * f, f (the face's coverage), the colour * f (these seven reach the
//! geometry), then the colour, the auxiliary colour * f and the canonical position's colour * f
//! (rendered with the geometry detached). Mode 1 adds the colour's gradient back into the
//! training render's feature gradient: f * v[4..7] + v[7..10] (the rest are constants or
//! detached).
//! The mode is a specialization constant: llvmpipe runs both sides of a branch on a push
//! constant, masked, each storage access a loop over the lanes.
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// 0: the forward's outputs; 1: the cotangents.
layout(constant_id = 0) const uint MODE = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  features;    // [N,stride] f32 the training render's (colour at 0..3)
    F32In  face;        // [N] f32 0 / 1
    F32In  init;        // [N,3] f32 the initial colours
    F32In  v_face;      // [N,16] f32 the face render's feature gradient (mode 1)
    F32Buf out_;        // out [N,16] f32 (mode 0)
    F32Buf v_features;  // [N,stride] f32 added to (mode 1)
    uint n;
    uint stride;
    uint aux;           // the auxiliary colour's first channel
    uint canonical;     // the canonical positions' first channel
    uint _pad0;
    uint _pad1;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    float f = pc.face.v[i];
    uint s = i * pc.stride, o = 16u * i;
    if (MODE == 0u) {
        for (uint c = 0u; c < 3u; c++) {
            float rgb = pc.features.v[s + c];
            pc.out_.v[o + c] = pc.init.v[3u * i + c] * f;
            pc.out_.v[o + 4u + c] = rgb * f;
            pc.out_.v[o + 7u + c] = rgb;
            pc.out_.v[o + 10u + c] = pc.features.v[s + pc.aux + c] * f;
            pc.out_.v[o + 13u + c] = pc.features.v[s + pc.canonical + c] * f;
        }
        pc.out_.v[o + 3u] = f;
    } else {
        for (uint c = 0u; c < 3u; c++) {
            pc.v_features.v[s + c] += f * pc.v_face.v[o + 4u + c] + pc.v_face.v[o + 7u + c];
        }
    }
}
