#version 460
//! conv_fwd: one workgroup computes a 128-channel (32 in conv_fwd_narrow) x 64-pixel tile of a
//! convolution followed by
//! ReLU, out = max(0, bias + W * im2col(in)), for every image of a batch: the implicit GEMM of
//! `common/gemm_tile.glsl` with A = the weights [Cout, Cin*k*k] and B gathered from the input
//! with stride and zero padding. Each invocation stages one output pixel's column and finishes
//! 16 (narrow: 4) channels x 8 pixels. Used by LPIPS's VGG16 and AlexNet backbones.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

const uint ITEMS_PER_GROUP = 64u;   // output pixels (of all images) per workgroup
#ifdef GEMM_NARROW
const uint ITEMS_PER_GROUP_Y = 32u;
#else
const uint ITEMS_PER_GROUP_Y = 128u;
#endif // output channels per workgroup

layout(push_constant, scalar) uniform Push {
    F32In  input_;     // [B, Cin, H, W] f32
    F32In  weight;     // [Cin*k*k, Cout] f32: W[co, ci, ky, kx] at ((ci*k + ky)*k + kx)*Cout + co
    F32In  bias;       // [Cout] f32
    F32Buf output_;    // out [B, Cout, Ho, Wo] f32, after ReLU
    uint batch;
    uint cin;
    uint cout;
    uint height;
    uint width;
    uint out_h;
    uint out_w;
    uint ksize;
    uint stride;
    uint pad;
} pc;

#include "common/gemm_tile.glsl"

// The staged column: one output pixel of one image.
bool col_ok;
uint col_base; // offset of its image in the input
int iy0, ix0;  // input position of its window's corner

float gather_a(uint k, uint m) {
    return (k < pc.cin * pc.ksize * pc.ksize && m < pc.cout) ? pc.weight.v[k * pc.cout + m] : 0.0;
}

void stage_b(uint k0) {
    uint kk2 = pc.ksize * pc.ksize;
    uint ci = k0 / kk2, rem = k0 - ci * kk2;
    uint ky = rem / pc.ksize, kx = rem - ky * pc.ksize;
    [[unroll]] for (uint kk = 0u; kk < GEMM_K; kk++) {
        int iy = iy0 + int(ky), ix = ix0 + int(kx);
        float v = 0.0;
        if (col_ok && ci < pc.cin && iy >= 0 && iy < int(pc.height) && ix >= 0 && ix < int(pc.width)) {
            v = pc.input_.v[col_base + (ci * pc.height + uint(iy)) * pc.width + uint(ix)];
        }
        put_b(kk, v);
        kx++;
        if (kx == pc.ksize) { kx = 0u; ky++; }
        if (ky == pc.ksize) { ky = 0u; ci++; }
    }
}

void main() {
    uint hw = pc.out_h * pc.out_w, cols = pc.batch * hw;
    uint n0 = gl_WorkGroupID.x * GEMM_N, m0 = gl_WorkGroupID.y * GEMM_M;
    uint t = gl_LocalInvocationID.x;
    uint col = n0 + t;
    col_ok = col < cols;
    uint b = col / hw, r = col % hw;
    col_base = b * pc.cin * pc.height * pc.width;
    iy0 = int((r / pc.out_w) * pc.stride) - int(pc.pad);
    ix0 = int((r % pc.out_w) * pc.stride) - int(pc.pad);
    gemm_tile(pc.cin * pc.ksize * pc.ksize, m0);

    [[unroll]] for (uint j = 0u; j < 8u; j++) {
        uint c = n0 + gemm_col0() + j;
        if (c >= cols) break;
        uint cb = c / hw, cr = c % hw;
        [[unroll]] for (uint q = 0u; q < 4u * GEMM_QUADS; q++) {
            uint co = m0 + gemm_row0() + q;
            if (co < pc.cout) pc.output_.v[(cb * pc.cout + co) * hw + cr] = max(0.0, gemm_value(j, q) + pc.bias.v[co]);
        }
    }
}
