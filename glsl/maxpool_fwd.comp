#version 460
//! maxpool_fwd: one invocation takes one output element of a k x k, stride-s max-pool without
//! padding (floor-sized output, as torch's and flax's defaults): the largest value of its
//! window, the first one in row-major order on ties (maxpool_bwd routes to the same one).
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  input_;     // [planes, H, W] f32
    F32Buf output_;    // out [planes, Ho, Wo] f32
    uint planes;
    uint height;
    uint width;
    uint out_h;
    uint out_w;
    uint ksize;
    uint stride;
    uint _pad;
} pc;

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    uint hw = pc.out_h * pc.out_w;
    if (i >= pc.planes * hw) return;
    uint plane = i / hw, r = i % hw;
    uint y0 = (r / pc.out_w) * pc.stride, x0 = (r % pc.out_w) * pc.stride;
    uint base = plane * pc.height * pc.width;
    float best = pc.input_.v[base + y0 * pc.width + x0];
    for (uint ky = 0u; ky < pc.ksize; ky++) {
        for (uint kx = 0u; kx < pc.ksize; kx++) {
            float v = pc.input_.v[base + (y0 + ky) * pc.width + x0 + kx];
            if (v > best) best = v;
        }
    }
    pc.output_.v[i] = best;
}
