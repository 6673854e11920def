#version 460
//! tv_loss: one invocation takes PIXELS pixels (a workgroup's lanes take neighbouring pixels),
//! all their channels, of the release's TVReg on a masked image (hand total variation): with m = alpha > threshold, it keeps the sum over its
//! channels of each pixel's two forward differences' terms (I_p - I_right)^2 m_p m_right / n_x +
//! (I_p - I_below)^2 m_p m_below / n_y for the reduction, and adds to v_image the gradient of
//! the four differences each channel takes part in (its own two and its left and upper
//! neighbours'), so no two invocations write one entry. Outside the mask its term is zero
//! and it loads nothing more. Pixels, not (pixel, channel) elements: the five masks are loaded
//! once. One sum of the pixels' terms an invocation is stored for the reduction (as l1_loss).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint PIXELS = 4u;              // pixels an invocation
const uint ITEMS_PER_GROUP = 1024u;  // pixels

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered
    F32In  alpha;       // [H,W] f32 the same render's alpha (the mask's source)
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [ceil(H*W / 1024) * 256] f32 per-invocation sums of the pixels' terms (their sum is the loss)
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

// Pixel p's term (the sum over its channels), its gradient added to v_image.
float pixel(uint p) {
    float mp = m(p);
    // Outside the mask every difference it takes part in is weighted 0: a zero term and no
    // gradient, without the neighbours' loads or the divisions (a hand covers a few percent
    // of the image; llvmpipe divides lane by lane).
    if (mp == 0.0) return 0.0;
    uint w = pc.width, h = pc.view.pixels / w;
    uint x = p % w, y = p / w;
    // The differences' weights m_p m_q (0 where the neighbour is outside the image).
    float m_right = x + 1u < w ? mp * m(p + 1u) : 0.0;
    float m_below = y + 1u < h ? mp * m(p + w) : 0.0;
    float m_left = x > 0u ? mp * m(p - 1u) : 0.0;
    float m_above = y > 0u ? mp * m(p - w) : 0.0;
    float term = 0.0;
    for (uint k = 0u; k < pc.view.channels; k++) {
        float v = value(p, k);
        float g = 0.0;
        if (x + 1u < w) {
            float d = v - value(p + 1u, k);
            term += d * d * m_right * pc.inv_nx;
            g += 2.0 * d * m_right * pc.inv_nx;
        }
        if (y + 1u < h) {
            float d = v - value(p + w, k);
            term += d * d * m_below * pc.inv_ny;
            g += 2.0 * d * m_below * pc.inv_ny;
        }
        if (x > 0u) g -= 2.0 * (value(p - 1u, k) - v) * m_left * pc.inv_nx;
        if (y > 0u) g -= 2.0 * (value(p - w, k) - v) * m_above * pc.inv_ny;
        pc.v_image.v[p * pc.view.stride + pc.view.offset + k] += pc.weight * g;
    }
    return term;
}

void main() {
    uint group = flat_workgroup();
    // Workgroups past the last pixel (a dispatch split over two dimensions) write nothing; the
    // last one's lanes past it write a zero sum.
    if (group * ITEMS_PER_GROUP >= pc.view.pixels) return;
    uint first = group * ITEMS_PER_GROUP + gl_LocalInvocationID.x;
    float sum = 0.0;
    [[unroll]] for (uint q = 0u; q < PIXELS; q++) {
        uint p = first + q * 256u;
        if (p < pc.view.pixels) sum += pixel(p);
    }
    pc.terms.v[group * 256u + gl_LocalInvocationID.x] = sum;
}
