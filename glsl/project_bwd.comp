#version 460
//! project_bwd: one invocation takes one Gaussian's splat gradient (uv, conic, effective
//! opacity, depth) back to its mean, sigma and opacity, through the opacity compensation, the
//! 2D and 3D filters and the clamped EWA Jacobian; features pass through. The f64 twin is
//! `persona_kernels::cpu::project::project_bwd`.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/frame.glsl"
#include "common/project.glsl"

layout(local_size_x = 256) in;

// TEXELS: `means_t` holds vec3s (`Texels::features(means, 3)`), else floats.
layout(constant_id = 0) const bool VEC3 = false;

layout(push_constant, scalar) uniform Push {
    FrameIn frame;        // Frame
    F32In  means;          // [N,3] f32
    F32In  sigmas;         // [N] f32
    F32In  opacities;      // [N] f32
    F32In  v_splat;        // [N, stride] f32 from rasterize_bwd / accumulate_isects
    F32Buf v_means;        // out [N,3] f32
    F32Buf v_sigmas;       // out [N] f32
    F32Buf v_opacities;    // out [N] f32
    F32Buf v_features;     // out [N,C] f32
    uint stride;           // splat_grad_stride(C): 8 + C rounded up to a multiple of 4
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels.
// The splat gradients as vec4s: on lavapipe 22.3 a vec4 fetch costs about what a float's does,
// and a row of 8 + C floats is (8 + C) / 4 of them (`bench train-step --avatar`, sixteen
// channels: 28 fetches a Gaussian before, 9 with the means as one vec3).
layout(set = 0, binding = 0) uniform textureBuffer means_t;      // [N,3] f32 (vec3s with VEC3)
layout(set = 0, binding = 1) uniform textureBuffer sigmas_t;     // [N] f32
layout(set = 0, binding = 2) uniform textureBuffer opacities_t;  // [N] f32
layout(set = 0, binding = 3) uniform textureBuffer v_splat_t;    // [N, stride / 4] vec4
#include "common/texel_vec3.glsl"
vec3 mean_of(uint i) { return fetch3(means_t, i); }
float sigma_at(uint i) { return texelFetch(sigmas_t, int(i)).x; }
float opacity_at(uint i) { return texelFetch(opacities_t, int(i)).x; }
vec4 v_splat4(uint q) { return texelFetch(v_splat_t, int(q)); }
#else
vec3 mean_of(uint i) { return vec3(pc.means.v[3u * i], pc.means.v[3u * i + 1u], pc.means.v[3u * i + 2u]); }
float sigma_at(uint i) { return pc.sigmas.v[i]; }
float opacity_at(uint i) { return pc.opacities.v[i]; }
vec4 v_splat4(uint q) { return vec4(pc.v_splat.v[4u * q], pc.v_splat.v[4u * q + 1u], pc.v_splat.v[4u * q + 2u], pc.v_splat.v[4u * q + 3u]); }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    Frame f = pc.frame.f;
    if (i >= f.n_gaussians) return;
    uint C = f.channels;
    uint q0 = i * pc.stride / 4u;
    // The features' gradients pass through four at a time, stored in pairs where C is even
    // (then every pair is aligned: llvmpipe 22.3 stores per lane and component).
    for (uint c = 0u; c < C; c += 4u) {
        vec4 t = v_splat4(q0 + 2u + c / 4u);
        uint at = i * C + c;
        if (C % 2u == 0u) {
            store_pair(uint64_t(pc.v_features), at, t.xy);
            if (c + 2u < C) store_pair(uint64_t(pc.v_features), at + 2u, t.zw);
        } else {
            [[unroll]] for (uint e = 0u; e < 4u; e++) {
                if (c + e < C) pc.v_features.v[at + e] = t[e];
            }
        }
    }

    vec3 mean = mean_of(i);
    float sigma = sigma_at(i);
    float opacity = opacity_at(i);
    Splat s = project_splat(f, mean, sigma, opacity);
    vec3 v_mean = vec3(0.0);
    float v_sigma = 0.0, v_opacity = 0.0;
    if (s.visible) {
        vec4 s0 = v_splat4(q0), s1 = v_splat4(q0 + 1u);
        vec2 v_uv = s0.xy;
        vec3 v_conic = vec3(s0.zw, s1.x);
        float v_o = s1.y;
        float v_z = s1.z;

        vec3 p = vec3(
            f.rot[0] * mean.x + f.rot[1] * mean.y + f.rot[2] * mean.z + f.trans[0],
            f.rot[3] * mean.x + f.rot[4] * mean.y + f.rot[5] * mean.z + f.trans[1],
            f.rot[6] * mean.x + f.rot[7] * mean.y + f.rot[8] * mean.z + f.trans[2]);
        float var = sigma * sigma;
        float f3 = 1.0;
        if (f.filter3d > 0.0) {
            f3 = pow(var / (var + f.filter3d), 1.5);
            var += f.filter3d;
        }
        float W = float(f.width), H = float(f.height);
        float lim_xn = f.cx / f.fx + 0.3 * W / (2.0 * f.fx);
        float lim_xp = (W - f.cx) / f.fx + 0.3 * W / (2.0 * f.fx);
        float lim_yn = f.cy / f.fy + 0.3 * H / (2.0 * f.fy);
        float lim_yp = (H - f.cy) / f.fy + 0.3 * H / (2.0 * f.fy);
        float rz = 1.0 / p.z;
        float rx_raw = p.x * rz, ry_raw = p.y * rz;
        float rx = clamp(rx_raw, -lim_xn, lim_xp), ry = clamp(ry_raw, -lim_yn, lim_yp);
        float j00 = f.fx * rz, j02 = -f.fx * rx * rz;
        float j11 = f.fy * rz, j12 = -f.fy * ry * rz;
        float sxx = var * (j00 * j00 + j02 * j02);
        float sxy = var * (j02 * j12);
        float syy = var * (j11 * j11 + j12 * j12);
        float A = sxx + f.filter2d, B = sxy, Cc = syy + f.filter2d;
        float det_f = A * Cc - B * B;
        float det = sxx * syy - sxy * sxy;
        bool comp_on = f.compensation != 0u;
        float comp = comp_on ? sqrt(max(0.0, det / det_f)) : 1.0;

        v_opacity = v_o * f3 * comp;
        float v_comp = v_o * opacity * f3;
        float v_f3 = v_o * opacity * comp;

        float d2 = det_f * det_f;
        float v_A = v_conic.x * (-Cc * Cc / d2) + v_conic.y * (B * Cc / d2) + v_conic.z * (1.0 / det_f - A * Cc / d2);
        float v_B = v_conic.x * (2.0 * B * Cc / d2) + v_conic.y * (-1.0 / det_f - 2.0 * B * B / d2) + v_conic.z * (2.0 * A * B / d2);
        float v_C = v_conic.x * (1.0 / det_f - A * Cc / d2) + v_conic.y * (B * A / d2) + v_conic.z * (-A * A / d2);
        if (comp_on && det > 0.0) {
            v_A += v_comp * 0.5 * comp * (syy / det - Cc / det_f);
            v_C += v_comp * 0.5 * comp * (sxx / det - A / det_f);
            v_B += v_comp * 0.5 * comp * (-2.0 * sxy / det + 2.0 * B / det_f);
        }
        float v_var = v_A * (j00 * j00 + j02 * j02) + v_B * j02 * j12 + v_C * (j11 * j11 + j12 * j12);
        float v_j00 = v_A * 2.0 * var * j00;
        float v_j02 = v_A * 2.0 * var * j02 + v_B * var * j12;
        float v_j11 = v_C * 2.0 * var * j11;
        float v_j12 = v_C * 2.0 * var * j12 + v_B * var * j02;

        vec3 v_p = vec3(0.0);
        v_p.x += v_uv.x * f.fx * rz;
        v_p.y += v_uv.y * f.fy * rz;
        v_p.z += -v_uv.x * f.fx * p.x * rz * rz - v_uv.y * f.fy * p.y * rz * rz + v_z;
        v_p.z += v_j00 * -f.fx * rz * rz + v_j11 * -f.fy * rz * rz;
        float v_rx = v_j02 * -f.fx * rz;
        float v_ry = v_j12 * -f.fy * rz;
        v_p.z += v_j02 * f.fx * rx * rz * rz + v_j12 * f.fy * ry * rz * rz;
        if (rx_raw > -lim_xn && rx_raw < lim_xp) {
            v_p.x += v_rx * rz;
            v_p.z += v_rx * -p.x * rz * rz;
        }
        if (ry_raw > -lim_yn && ry_raw < lim_yp) {
            v_p.y += v_ry * rz;
            v_p.z += v_ry * -p.y * rz * rz;
        }
        v_mean = vec3(
            f.rot[0] * v_p.x + f.rot[3] * v_p.y + f.rot[6] * v_p.z,
            f.rot[1] * v_p.x + f.rot[4] * v_p.y + f.rot[7] * v_p.z,
            f.rot[2] * v_p.x + f.rot[5] * v_p.y + f.rot[8] * v_p.z);
        v_sigma = v_var * 2.0 * sigma;
        if (f.filter3d > 0.0) {
            float s2 = sigma * sigma;
            float q = s2 / (s2 + f.filter3d);
            float dq = 2.0 * sigma * f.filter3d / ((s2 + f.filter3d) * (s2 + f.filter3d));
            v_sigma += v_f3 * 1.5 * sqrt(q) * dq;
        }
    }
    pc.v_means.v[3u * i] = v_mean.x;
    pc.v_means.v[3u * i + 1u] = v_mean.y;
    pc.v_means.v[3u * i + 2u] = v_mean.z;
    pc.v_sigmas.v[i] = v_sigma;
    pc.v_opacities.v[i] = v_opacity;
}
