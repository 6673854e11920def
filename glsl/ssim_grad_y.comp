#version 460
//! ssim_grad_y: one invocation takes a run of RUN rows of two neighbouring columns (one where
//! the width is odd; four with QUAD) of one channel: it blurs the map's three partials (ssim_map_y's, blurred
//! along x by `blur`) along y and adds d SSIM / d x = b0 + 2 x b1 + y b2, scaled by the term's
//! weight, to the image's cotangent. The second half of the backward's separable blur with
//! the gradient fused in: the blurred partials never go to memory (llvmpipe 22.3 loads and
//! stores per lane and component). Taps in `blur`'s order.
//! With `l1_sums` it also takes the L1 term that goes with the SSIM term (the release's ImgLoss:
//! the same channels, target and pixel weight): its weighted absolute error, summed over the
//! run and stored for the reduction, and its gradient, added with SSIM's. The L1 kernel read the
//! same image and target elements and read and wrote the same cotangent again.
//! CPU twins: cpu::loss::ssim_weighted (its gradient), cpu::loss::l1.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"
#include "common/ssim.glsl"

layout(local_size_x = 256) in;

const uint GRAD_RUN = 16u;   // rows per invocation
// 1: four neighbouring columns an invocation (W a multiple of 4), each row's partials one vec4
// texel fetch in the `_texels` variant, whose `partials_t` then holds vec4s (a texel fetch
// costs about the same whatever its width on lavapipe 22.3).
layout(constant_id = 0) const uint QUAD = 0u;
const uint NC = QUAD == 1u ? 4u : 2u;   // columns an invocation, at most

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32
    F32In  target;      // [H,W,K] f32
    F32In  partials;    // [K,3,H,W] f32 blurred along x
    F32In  weight;      // [H,W] f32 the L1 term's per-pixel weight, or 0 for ones
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf l1_sums;     // out [invocations] f32 the L1 term's sum over each run, or 0: no L1 term
    ImageView view;
    uint width;
    uint height;
    float grad_scale;   // d loss / d SSIM divided by H W K (for w (1 - SSIM): -w / (H W K))
    float l1_scale;     // the L1 term's weight / (H W K)
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout): inputs as texels; the cotangent stays a
// storage read-modify-write.
layout(set = 0, binding = 0) uniform textureBuffer image_t;      // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;     // [H,W,K] f32
layout(set = 0, binding = 2) uniform textureBuffer partials_t;   // [K,3,H,W] f32
layout(set = 0, binding = 3) uniform textureBuffer weight_t;     // [H,W] f32 (another buffer when absent, never read)
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
float partial_at(uint at) { return texelFetch(partials_t, int(at)).x; }
vec4 partial4_at(uint at) { return texelFetch(partials_t, int(at / 4u)); }
float weight_at(uint p) { return texelFetch(weight_t, int(p)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
float partial_at(uint at) { return pc.partials.v[at]; }
vec4 partial4_at(uint at) { return vec4(load_pair(uint64_t(pc.partials), at), load_pair(uint64_t(pc.partials), at + 2u)); }
float weight_at(uint p) { return pc.weight.v[p]; }
#endif

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint W = pc.width, H = pc.height, K = pc.view.channels, P = pc.view.pixels;
    SsimColumns c;
    if (!ssim_columns(i, W, H, K, GRAD_RUN, QUAD == 1u, c)) return;
    uint k = c.k;
    int first = int(c.r * GRAD_RUN) - 5;
    uint pbase = k * 3u * P;

    bool l1 = uint64_t(pc.l1_sums) != 0ul, weighted = uint64_t(pc.weight) != 0ul;
    float l1_sum = 0.0;
    // v[q][t][j]: partial q of row first + t, column col + j (zero outside the image).
    float v[3][GRAD_RUN + 10u][4];   // columns past NC unused
#define LOAD_ROW(t) if (QUAD == 1u) SSIM_LOAD_ROW4(v, t, 3u, partial4_at, pbase, first, c, W, H, P, NC) else SSIM_LOAD_ROW(v, t, 3u, partial_at, pbase, first, c, W, H, P)
    [[unroll]] for (uint t = 0u; t < 10u; t++) LOAD_ROW(t)
    [[unroll]] for (uint o = 0u; o < GRAD_RUN; o++) {
        LOAD_ROW(o + 10u)
        uint at = c.r * GRAD_RUN + o;
        if (at >= H) break;
        [[unroll]] for (uint j = 0u; j < NC; j++) {
            if (j >= c.cols) break;
            float b[3];
            [[unroll]] for (uint q = 0u; q < 3u; q++) {
                b[q] = 0.0;
                [[unroll]] for (uint t = 0u; t < 11u; t++) b[q] += SSIM_WINDOW[t] * v[q][o + t][j];
            }
            uint p = at * W + c.col + j;
            uint dst = p * pc.view.stride + pc.view.offset + k;
            float x = image_at(dst), y = target_at(p * K + k);
            float g = pc.grad_scale * (b[0] + 2.0 * x * b[1] + y * b[2]);
            if (l1) {
                float s = weighted ? weight_at(p) : 1.0, d = x - y;
                l1_sum += s * abs(d);
                g += pc.l1_scale * s * sign(d);
            }
            pc.v_image.v[dst] += g;
        }
    }
#undef LOAD_ROW
    if (l1) pc.l1_sums.v[i] = l1_sum;
}
