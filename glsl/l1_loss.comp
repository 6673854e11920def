#version 460
//! l1_loss: one invocation takes PIXELS pixels of a rendered image (a workgroup's lanes take
//! neighbouring pixels), all the term's channels: their weighted, masked absolute errors against
//! the target (or squared errors, for L2 terms and PSNR), summed for the reduction (one value
//! an invocation), and the term's gradient, added to the image's cotangent. Pixels, not
//! (pixel, channel) elements, an invocation: no integer division (llvmpipe divides lane by
//! lane), the weight and mask loaded once. One sum for several pixels: the per-element stores
//! and the reduction's first pass over them took as long as the term. Not a workgroup's sum:
//! on llvmpipe its barrier cost more than the stores it saves (5 ms of a 512x512 term).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint PIXELS = 4u;              // pixels an invocation
const uint ITEMS_PER_GROUP = 1024u;  // pixels

// The term's channels, fixed per pipeline so that the channel loop unrolls (1..16), or 0:
// `view.channels` at run time.
layout(constant_id = 0) const uint CHANNELS = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered
    F32In  target;      // [H,W,K] f32
    F32In  weight;      // [H,W] f32 per-pixel weight, or 0 for ones
    F32In  mask;        // [H,W] f32 mask, or 0 for ones
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [ceil(H*W / 1024) * 256] f32 per-invocation sums of the element losses
    ImageView view;
    float grad_scale;   // term weight / (H W K)
    uint squared;       // 1: (x - y)^2 instead of |x - y|
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): the inputs read as texels (one gather for
// eight lanes on lavapipe 22.3, where a storage load loops over the lanes); an absent weight
// or mask binding holds the image's buffer, never read. The cotangent stays a storage
// read-modify-write (written here).
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W,K] f32
layout(set = 0, binding = 2) uniform textureBuffer weight_t;   // [H,W] f32
layout(set = 0, binding = 3) uniform textureBuffer mask_t;     // [H,W] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
float weight_at(uint p) { return texelFetch(weight_t, int(p)).x; }
float mask_at(uint p) { return texelFetch(mask_t, int(p)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
float weight_at(uint p) { return pc.weight.v[p]; }
float mask_at(uint p) { return pc.mask.v[p]; }
#endif

// Pixel p's terms summed over its channels, their gradients added to the cotangent.
float pixel(uint p) {
    uint K = CHANNELS > 0u ? CHANNELS : pc.view.channels;
    float s = 1.0;
    if (uint64_t(pc.weight) != 0ul) s *= weight_at(p);
    if (uint64_t(pc.mask) != 0ul) s *= mask_at(p);
    // A term of weight 0 (the MSE kept for PSNR) leaves the cotangent alone.
    bool grads = pc.grad_scale != 0.0;
    bool squared = pc.squared != 0u;
    uint at = p * pc.view.stride + pc.view.offset;
    float term = 0.0;
    [[unroll]] for (uint k = 0u; k < K; k++) {
        float d = image_at(at + k) - target_at(p * K + k);
        term += squared ? s * d * d : s * abs(d);
        if (grads) pc.v_image.v[at + k] += pc.grad_scale * s * (squared ? 2.0 * d : sign(d));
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
