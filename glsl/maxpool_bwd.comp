#version 460
//! maxpool_bwd: one invocation takes one input element of image 0: the sum of the output
//! gradients of every window that covers it and picked it (the first maximum in row-major
//! order, as maxpool_fwd), plus what grad_in held when accumulating, times the ReLU mask of
//! the input (a pool's input is always a ReLU output in LPIPS's backbones).
//! WINDOWS (`maxpool_bwd_windows`, pools whose windows do not overlap: ksize == stride, KS of
//! the spec constant): one invocation takes one cell of KS x KS inputs (the grid of ceil(H /
//! KS) x ceil(W / KS) cells covers every input, a window's cell or an uncovered edge), finds
//! its window's pick once and writes all of the cell's gradients: each input is read once
//! instead of once per element of its window, and the loops unroll (`bench lpips`, VGG's 2x2
//! pools: 696-717 -> 102-117 ms on Mesa 22.3.6).
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

// WINDOWS: the window's side (= its stride).
layout(constant_id = 0) const uint KS = 2u;

layout(push_constant, scalar) uniform Push {
    F32In  input_;     // [C, H, W] f32 the forward's input (image 0)
    F32In  grad_out;   // [C, Ho, Wo] f32
    F32Buf grad_in;    // out [C, H, W] f32 d loss / d pre-ReLU input
    uint planes;
    uint height;
    uint width;
    uint out_h;
    uint out_w;
    uint ksize;
    uint stride;
    uint accumulate;   // 1: add the value already in grad_in
} pc;

#ifdef WINDOWS
void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint cw = (pc.width + KS - 1u) / KS, ch = (pc.height + KS - 1u) / KS;
    if (i >= pc.planes * ch * cw) return;
    uint plane = i / (ch * cw), r = i % (ch * cw), cy = r / cw, cx = r % cw;
    uint base = plane * pc.height * pc.width;
    // A cell inside the output is its window (floor-sized: every element inside the image).
    bool window = cy < pc.out_h && cx < pc.out_w;
    float v[KS * KS];
    uint pick = 0u;
    float best = 0.0;
    [[unroll]] for (uint t = 0u; t < KS * KS; t++) {
        uint y = cy * KS + t / KS, x = cx * KS + t % KS;
        bool inside = y < pc.height && x < pc.width;
        v[t] = inside ? pc.input_.v[base + y * pc.width + x] : 0.0;
        // The first maximum in row-major order, as maxpool_fwd.
        if (t == 0u || v[t] > best) {
            best = v[t];
            pick = t;
        }
    }
    float go = window ? pc.grad_out.v[(plane * pc.out_h + cy) * pc.out_w + cx] : 0.0;
    [[unroll]] for (uint t = 0u; t < KS * KS; t++) {
        uint y = cy * KS + t / KS, x = cx * KS + t % KS;
        if (y < pc.height && x < pc.width) {
            uint at = base + y * pc.width + x;
            float g = pc.accumulate != 0u ? pc.grad_in.v[at] : 0.0;
            g = window && t == pick ? g + go : g;
            pc.grad_in.v[at] = v[t] > 0.0 ? g : 0.0;
        }
    }
}
#else
// Whether window (oy, ox) picks input (y, x).
bool picks(uint base, uint oy, uint ox, uint y, uint x) {
    uint y0 = oy * pc.stride, x0 = ox * pc.stride;
    uint by = y0, bx = x0;
    float best = pc.input_.v[base + y0 * pc.width + x0];
    for (uint ky = 0u; ky < pc.ksize; ky++) {
        for (uint kx = 0u; kx < pc.ksize; kx++) {
            float v = pc.input_.v[base + (y0 + ky) * pc.width + x0 + kx];
            if (v > best) { best = v; by = y0 + ky; bx = x0 + kx; }
        }
    }
    return by == y && bx == x;
}

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint hw = pc.height * pc.width;
    if (i >= pc.planes * hw) return;
    uint plane = i / hw, r = i % hw, y = r / pc.width, x = r % pc.width;
    uint base = plane * hw;
    float g = pc.accumulate != 0u ? pc.grad_in.v[i] : 0.0;
    float a = pc.input_.v[i];
    if (a > 0.0) {
        // Windows oy with oy*s <= y < oy*s + k, inside the output.
        uint oy_lo = y + pc.stride >= pc.ksize ? (y + pc.stride - pc.ksize) / pc.stride : 0u;
        uint ox_lo = x + pc.stride >= pc.ksize ? (x + pc.stride - pc.ksize) / pc.stride : 0u;
        uint oy_hi = min(y / pc.stride + 1u, pc.out_h), ox_hi = min(x / pc.stride + 1u, pc.out_w);
        for (uint oy = oy_lo; oy < oy_hi; oy++) {
            for (uint ox = ox_lo; ox < ox_hi; ox++) {
                if (picks(base, oy, ox, y, x)) g += pc.grad_out.v[(plane * pc.out_h + oy) * pc.out_w + ox];
            }
        }
    } else {
        g = 0.0;
    }
    pc.grad_in.v[i] = g;
}
#endif
