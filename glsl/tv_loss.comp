#version 460
//! tv_loss: one invocation takes one (pixel, channel) of the release's TVReg on a masked image
//! (hand total variation): with m = alpha > threshold, it keeps its two forward differences'
//! terms (I_p - I_right)^2 m_p m_right / n_x + (I_p - I_below)^2 m_p m_below / n_y for the
//! reduction, and adds to v_image the gradient of the four differences it takes part in (its
//! own two and its left and upper neighbours'), so no two invocations write one entry.
//! Outside the mask it only writes a zero term.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered
    F32In  alpha;       // [H,W] f32 the same render's alpha (the mask's source)
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [H*W*K] f32 per-element terms (their sum is the loss)
    ImageView view;
    uint width;
    float threshold;    // mask where alpha > threshold (0.9)
    float inv_nx;       // 1 / (K H (W-1)), 0 when W = 1
    float inv_ny;       // 1 / (K (H-1) W), 0 when H = 1
    float weight;       // the term's weight (gradient only)
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels.
layout(set = 0, binding = 0) uniform textureBuffer image_t;   // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer alpha_t;   // [H,W] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float alpha_at(uint p) { return texelFetch(alpha_t, int(p)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float alpha_at(uint p) { return pc.alpha.v[p]; }
#endif

float value(uint p, uint k) {
    return image_at(p * pc.view.stride + pc.view.offset + k);
}

float m(uint p) {
    return alpha_at(p) > pc.threshold ? 1.0 : 0.0;
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint K = pc.view.channels;
    if (i >= pc.view.pixels * K) return;
    uint p = i / K, k = i % K;
    uint w = pc.width, h = pc.view.pixels / w;
    uint x = p % w, y = p / w;
    float mp = m(p);
    // Outside the mask every difference it takes part in is weighted 0: a zero term and no
    // gradient, without the neighbours' loads (a hand covers a few percent of the image).
    if (mp == 0.0) {
        pc.terms.v[i] = 0.0;
        return;
    }
    float v = value(p, k);
    float term = 0.0, g = 0.0;
    if (x + 1u < w) {
        float d = v - value(p + 1u, k), mm = mp * m(p + 1u);
        term += d * d * mm * pc.inv_nx;
        g += 2.0 * d * mm * pc.inv_nx;
    }
    if (y + 1u < h) {
        float d = v - value(p + w, k), mm = mp * m(p + w);
        term += d * d * mm * pc.inv_ny;
        g += 2.0 * d * mm * pc.inv_ny;
    }
    if (x > 0u) {
        float d = value(p - 1u, k) - v, mm = mp * m(p - 1u);
        g -= 2.0 * d * mm * pc.inv_nx;
    }
    if (y > 0u) {
        float d = value(p - w, k) - v, mm = mp * m(p - w);
        g -= 2.0 * d * mm * pc.inv_ny;
    }
    pc.terms.v[i] = term;
    pc.v_image.v[p * pc.view.stride + pc.view.offset + k] += pc.weight * g;
}
