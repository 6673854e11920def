#version 460
//! conv_bwd: one workgroup computes a 128-channel (32 in conv_bwd_narrow) x 64-pixel tile of
//! the gradient of a
//! convolution's input (image 0 of the batch only: the rendered image), d_in = W^T * col(g),
//! where g is d loss / d (pre-ReLU output) and col gathers, for each input pixel, the output
//! positions whose window covered it (stride a power of two, zero padding). The same implicit
//! GEMM as conv_fwd (`common/gemm_tile.glsl`). Optionally adds what is already in d_in (a
//! loss tapped this ReLU output too) and multiplies by the ReLU mask of the forward input, so
//! d_in is ready for the layer before. conv_bwd_direct (CONV_DIRECT) does the same without a
//! tile, one invocation per input element visiting only the taps whose window covered it: for
//! a first layer (3 input channels), where a tile's rows would be mostly idle and a strided
//! layer's gathered columns mostly zero.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

const uint ITEMS_PER_GROUP = 64u;   // input pixels per workgroup
#ifdef CONV_DIRECT
const uint ITEMS_PER_GROUP_Y = 1u;
#else
#ifdef GEMM_NARROW
const uint ITEMS_PER_GROUP_Y = 32u;
#else
const uint ITEMS_PER_GROUP_Y = 128u;
#endif
#endif // input channels per workgroup

layout(push_constant, scalar) uniform Push {
    F32In  grad_out;   // [Cout, Ho, Wo] f32 d loss / d pre-ReLU output
    F32In  weight_t;   // [Cout*k*k, Cin] f32: W[co, ci, ky, kx] at ((co*k + ky)*k + kx)*Cin + ci
    F32In  act;        // [Cin, H, W] f32 the forward's input (a ReLU output), read when mask = 1
    F32Buf grad_in;    // out [Cin, H, W] f32 d loss / d input (pre-ReLU when mask = 1)
    uint cin;
    uint cout;
    uint height;
    uint width;
    uint out_h;
    uint out_w;
    uint ksize;
    uint stride;       // 1, 2, 4, ...
    uint pad;
    uint accumulate;   // 1: add the value already in grad_in
    uint mask;         // 1: zero where act <= 0
    uint _pad;
} pc;

#include "common/gemm_tile.glsl"

bool col_ok;
int py, px; // the staged input pixel plus padding

float gather_a(uint k, uint m) {
    return (k < pc.cout * pc.ksize * pc.ksize && m < pc.cin) ? pc.weight_t.v[k * pc.cin + m] : 0.0;
}

void stage_b(uint k0) {
    uint kk2 = pc.ksize * pc.ksize;
    uint co = k0 / kk2, rem = k0 - co * kk2;
    uint ky = rem / pc.ksize, kx = rem - ky * pc.ksize;
    int sm = int(pc.stride) - 1, sh = findLSB(pc.stride);
    [[unroll]] for (uint kk = 0u; kk < GEMM_K; kk++) {
        int ny = py - int(ky), nx = px - int(kx);
        int oy = ny >> sh, ox = nx >> sh;
        float v = 0.0;
        if (col_ok && co < pc.cout && ny >= 0 && nx >= 0 && (ny & sm) == 0 && (nx & sm) == 0 && oy < int(pc.out_h) && ox < int(pc.out_w)) {
            v = pc.grad_out.v[(co * pc.out_h + uint(oy)) * pc.out_w + uint(ox)];
        }
        put_b(kk, v);
        kx++;
        if (kx == pc.ksize) { kx = 0u; ky++; }
        if (ky == pc.ksize) { ky = 0u; co++; }
    }
}

// The gradient value for input element `at`: accumulated and masked as the kernel's options say.
void store(uint at, float v) {
    if (pc.accumulate != 0u) v += pc.grad_in.v[at];
    if (pc.mask != 0u && !(pc.act.v[at] > 0.0)) v = 0.0;
    pc.grad_in.v[at] = v;
}

#ifdef CONV_DIRECT
void main() {
    uint hw = pc.height * pc.width;
    uint q = gl_WorkGroupID.x * 64u + gl_LocalInvocationID.x, ci = gl_WorkGroupID.y;
    if (q >= hw || ci >= pc.cin) return;
    int y = int(q / pc.width + pc.pad), x = int(q % pc.width + pc.pad), s = int(pc.stride), k = int(pc.ksize);
    float acc = 0.0;
    for (int ky = y % s; ky < k; ky += s) {
        int oy = (y - ky) / s;
        if (oy < 0 || oy >= int(pc.out_h)) continue;
        for (int kx = x % s; kx < k; kx += s) {
            int ox = (x - kx) / s;
            if (ox < 0 || ox >= int(pc.out_w)) continue;
            for (uint co = 0u; co < pc.cout; co++) {
                acc += pc.weight_t.v[((co * pc.ksize + uint(ky)) * pc.ksize + uint(kx)) * pc.cin + ci] * pc.grad_out.v[(co * pc.out_h + uint(oy)) * pc.out_w + uint(ox)];
            }
        }
    }
    store(ci * hw + q, acc);
}
#else
void main() {
    uint hw = pc.height * pc.width;
    uint n0 = gl_WorkGroupID.x * GEMM_N, m0 = gl_WorkGroupID.y * GEMM_M;
    uint t = gl_LocalInvocationID.x;
    uint col = n0 + t;
    col_ok = col < hw;
    py = int(col / pc.width) + int(pc.pad);
    px = int(col % pc.width) + int(pc.pad);
    gemm_tile(pc.cout * pc.ksize * pc.ksize, m0);

    [[unroll]] for (uint j = 0u; j < 8u; j++) {
        uint c = n0 + gemm_col0() + j;
        if (c >= hw) break;
        [[unroll]] for (uint q = 0u; q < 4u * GEMM_QUADS; q++) {
            uint ci = m0 + gemm_row0() + q;
            if (ci >= pc.cin) continue;
            store(ci * hw + c, gemm_value(j, q));
        }
    }
}
#endif
