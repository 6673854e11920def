#version 460
//! unpack_features_bwd: one invocation takes one Gaussian's gradient on its sixteen packed
//! features (pack_features) back to what they came from: the colour, segmentation and
//! auxiliary colour logits (through the sigmoid, from the packed values), the camera-space
//! normal (un-negating y and z) and the posed mean's z, which it adds to the mean's gradient
//! from the render. The seam map's channels carry no gradient. With `aux_to_color` the
//! auxiliary channels' gradient belongs to the colour instead (the photo's seam term renders
//! the colour, geometry detached, in those channels' place) and `rgb_aux` gets none.
//! The `_texels` variant reads the two [N,16] inputs as four vec4 texels each.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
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

#ifdef TEXELS
// The `_texels` variant (a CPU device's: on Mesa 22.3 storage loads loop over the lanes, on
// Mesa 25 each gathers one float): four vec4 texels a Gaussian.
layout(set = 0, binding = 0) uniform textureBuffer features_t;    // [N,16] f32 as vec4s
layout(set = 0, binding = 1) uniform textureBuffer v_features_t;  // [N,16] f32 as vec4s
#endif

// Gaussian i's sixteen values of `features` (or, with `cot`, of `v_features`).
void load16(uint i, bool cot, out float v[16]) {
#ifdef TEXELS
    [[unroll]] for (uint q = 0u; q < 4u; q++) {
        vec4 t = cot ? texelFetch(v_features_t, int(4u * i + q)) : texelFetch(features_t, int(4u * i + q));
        v[4u * q] = t.x; v[4u * q + 1u] = t.y; v[4u * q + 2u] = t.z; v[4u * q + 3u] = t.w;
    }
#else
    [[unroll]] for (uint c = 0u; c < 16u; c++) v[c] = cot ? pc.v_features.v[16u * i + c] : pc.features.v[16u * i + c];
#endif
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    float f[16], g[16];
    load16(i, false, f);
    load16(i, true, g);
    bool to_color = pc.aux_to_color != 0u;
    [[unroll]] for (uint c = 0u; c < 3u; c++) {
        uint k = 3u * i + c;
        float y = f[c], a = f[10u + c], s = f[6u + c];
        float g_aux = g[10u + c];
        float g_col = g[c] + (to_color ? g_aux : 0.0);
        pc.v_color.v[k] = g_col * y * (1.0 - y);
        pc.v_aux.v[k] = to_color ? 0.0 : g_aux * a * (1.0 - a);
        pc.v_seg.v[k] = g[6u + c] * s * (1.0 - s);
        pc.v_normals.v[k] = (c == 0u ? 1.0 : -1.0) * g[3u + c];
    }
    pc.v_means.v[3u * i + 2u] += g[9];
}
