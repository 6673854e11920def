#version 460
//! maxpool_bwd: one invocation takes one input element of image 0: the sum of the output
//! gradients of every window that covers it and picked it (the first maximum in row-major
//! order, as maxpool_fwd), plus what grad_in held when accumulating, times the ReLU mask of
//! the input (a pool's input is always a ReLU output in LPIPS's backbones).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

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
