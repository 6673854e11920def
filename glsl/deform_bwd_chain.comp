#version 460
//! deform_bwd_chain: one invocation takes one Gaussian of a batch through the network again and
//! back, writing what the weight gradients need as rows of the batch's arrays (no atomics on
//! the parameters; `deform_bwd_reduce` sums the rows): per hidden layer its output y_l, the
//! first layer's triplane sample, the ReLU-masked output gradient d_l and d_l * xhat_l (for
//! beta and gamma), the pre-norm gradient dz_l, and the output's cotangent. The triplane's
//! gradient (W0's triplane columns transposed times dz_0, at the four bilinear taps of each
//! plane) is added with float atomics. A Gaussian whose dominant joint is 0 has zero offset and
//! writes zero rows. Loops step four at a time (lavapipe stops an invocation's loops after
//! 65,535 iterations in all): about 24,000 at 128 wide and 3 hidden layers.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/atomic.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  triplane;    // [3, C, R, R] f32
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32 in 0..21
    F32In  h_pose;      // [22, H] f32 the first layer's pose half plus b0 (deform_pose)
    F32In  params;      // packed W0 b0 (W_l b_l)... W_out b_out, then (gamma_l beta_l)...
    F32In  g_offset;    // [N,3] f32 cotangent of the offsets
    F32Buf rows;        // out [B, ROW] f32 per Gaussian of the batch (layout in row_at)
    F32Buf d_triplane;  // [3, C, R, R] f32, accumulated
    uint first;         // the batch's first Gaussian
    uint count;         // B
    uint channels;
    uint res;
    uint hidden;
    uint layers;        // hidden layers L
} pc;

uint in_dim() { return 3u * pc.channels + 126u; }
uint w_at(uint l) {
    uint H = pc.hidden, IN = in_dim();
    return l == 0u ? 0u : H * IN + H + (l - 1u) * (H * H + H);
}
uint b_at(uint l) { uint H = pc.hidden; return w_at(l) + (l == 0u ? H * in_dim() : (l == pc.layers ? 3u * H : H * H)); }
uint gn_at(uint l) { uint H = pc.hidden; return w_at(pc.layers) + 3u * H + 3u + 2u * l * H; }

// A batch row: [y_l (L*H) | dz_l (L*H) | d_l (L*H) | d_l xhat_l (L*H) | tri (3C) | dout (4) | dy (H) | sig (4L)].
uint row_len() { return 4u * pc.layers * pc.hidden + 3u * pc.channels + 4u + pc.hidden + 4u * pc.layers; }
uint y_at(uint l) { return l * pc.hidden; }
uint dz_at(uint l) { return (pc.layers + l) * pc.hidden; }
uint d_at(uint l) { return (2u * pc.layers + l) * pc.hidden; }
uint gx_at(uint l) { return (3u * pc.layers + l) * pc.hidden; }
uint tri_at() { return 4u * pc.layers * pc.hidden; }
uint dout_at() { return tri_at() + 3u * pc.channels; }
uint dy_at() { return dout_at() + 4u; }
uint sig_at(uint l) { return dy_at() + pc.hidden + 4u * l; }

void taps(vec2 uv, out ivec2 q[4], out float w[4]) {
    float R = float(pc.res);
    vec2 ij = ((uv + 1.0) * R - 1.0) * 0.5;
    vec2 f0 = floor(ij), fr = ij - f0;
    ivec2 c0 = ivec2(f0);
    for (int t = 0; t < 4; t++) {
        int dx = t & 1, dy = t >> 1;
        q[t] = c0 + ivec2(dx, dy);
        w[t] = (dx == 0 ? 1.0 - fr.x : fr.x) * (dy == 0 ? 1.0 - fr.y : fr.y);
        if (q[t].x < 0 || q[t].y < 0 || q[t].x >= int(pc.res) || q[t].y >= int(pc.res)) w[t] = 0.0;
    }
}

void main() {
    uint b = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (b >= pc.count) return;
    uint i = pc.first + b;
    uint C = pc.channels, R = pc.res, H = pc.hidden, L = pc.layers, IN = in_dim();
    uint row = b * row_len();
    uint dom = pc.dominant.v[i];
    if (dom == 0u) {
        // Zero offset, zero gradient: every row entry the reductions read is 0.
        for (uint k = 0u; k < dy_at(); k++) pc.rows.v[row + k] = 0.0;
        return;
    }
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        ivec2 q[4]; float w[4];
        taps(uv, q, w);
        for (uint c = 0u; c < C; c++) {
            float s = 0.0;
            for (int t = 0; t < 4; t++) if (w[t] != 0.0) s += w[t] * pc.triplane.v[((k * C + c) * R + uint(q[t].y)) * R + uint(q[t].x)];
            pc.rows.v[row + tri_at() + k * C + c] = s;
        }
    }

    // Forward: z_l into dz_l's slot and xhat_l into gx_l's (both overwritten by the backward).
    for (uint l = 0u; l < L; l++) {
        uint fan = l == 0u ? 3u * C : H;
        uint src = l == 0u ? tri_at() : y_at(l - 1u);
        for (uint o = 0u; o < H; o++) {
            float s = l == 0u ? pc.h_pose.v[dom * H + o] : pc.params.v[b_at(l) + o];
            uint wrow = w_at(l) + o * (l == 0u ? IN : H);
            for (uint k0 = 0u; k0 < fan; k0 += 4u) {
                [[unroll]] for (uint t = 0u; t < 4u; t++) {
                    uint k = k0 + t;
                    if (k < fan) s += pc.params.v[wrow + k] * pc.rows.v[row + src + k];
                }
            }
            pc.rows.v[row + dz_at(l) + o] = s;
        }
        uint per = H / 4u;
        for (uint g = 0u; g < 4u; g++) {
            float mean = 0.0;
            for (uint k = 0u; k < per; k++) mean += pc.rows.v[row + dz_at(l) + g * per + k];
            mean /= float(per);
            float var = 0.0;
            for (uint k = 0u; k < per; k++) {
                float d = pc.rows.v[row + dz_at(l) + g * per + k] - mean;
                var += d * d;
            }
            float sig = sqrt(var / float(per) + 1e-5);
            pc.rows.v[row + sig_at(l) + g] = sig;
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                float xh = (pc.rows.v[row + dz_at(l) + o] - mean) / sig;
                pc.rows.v[row + gx_at(l) + o] = xh;
                pc.rows.v[row + y_at(l) + o] = max(0.0, pc.params.v[gn_at(l) + o] * xh + pc.params.v[gn_at(l) + H + o]);
            }
        }
    }

    // Backward: the output's cotangent (x 0.01, the gate), then each layer down.
    for (uint c = 0u; c < 3u; c++) pc.rows.v[row + dout_at() + c] = 0.01 * pc.g_offset.v[3u * i + c];
    pc.rows.v[row + dout_at() + 3u] = 0.0;
    for (uint k = 0u; k < H; k++) {
        float s = 0.0;
        for (uint c = 0u; c < 3u; c++) s += pc.params.v[w_at(L) + c * H + k] * pc.rows.v[row + dout_at() + c];
        pc.rows.v[row + dy_at() + k] = s;
    }
    for (uint ll = L; ll > 0u; ll--) {
        uint l = ll - 1u;
        uint per = H / 4u;
        for (uint g = 0u; g < 4u; g++) {
            float m1 = 0.0, m2 = 0.0;
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                float d = pc.rows.v[row + y_at(l) + o] > 0.0 ? pc.rows.v[row + dy_at() + o] : 0.0;
                float xh = pc.rows.v[row + gx_at(l) + o];
                pc.rows.v[row + d_at(l) + o] = d;
                float dh = d * pc.params.v[gn_at(l) + o];
                m1 += dh;
                m2 += dh * xh;
                pc.rows.v[row + dz_at(l) + o] = dh; // dz's slot holds dh until the second sweep
            }
            m1 /= float(per);
            m2 /= float(per);
            float sig = pc.rows.v[row + sig_at(l) + g];
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                float xh = pc.rows.v[row + gx_at(l) + o];
                float dh = pc.rows.v[row + dz_at(l) + o];
                pc.rows.v[row + dz_at(l) + o] = (dh - m1 - xh * m2) / sig;
                pc.rows.v[row + gx_at(l) + o] = pc.rows.v[row + d_at(l) + o] * xh;
            }
        }
        if (l > 0u) {
            // dy_{l-1} = W_l^T dz_l
            for (uint k = 0u; k < H; k++) pc.rows.v[row + dy_at() + k] = 0.0;
            for (uint o = 0u; o < H; o++) {
                float dz = pc.rows.v[row + dz_at(l) + o];
                uint wrow = w_at(l) + o * H;
                for (uint k0 = 0u; k0 < H; k0 += 4u) {
                    [[unroll]] for (uint t = 0u; t < 4u; t++) pc.rows.v[row + dy_at() + k0 + t] += pc.params.v[wrow + k0 + t] * dz;
                }
            }
        }
    }

    // The triplane: W0's triplane columns transposed times dz_0, at each plane's taps.
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        ivec2 q[4]; float w[4];
        taps(uv, q, w);
        for (uint c = 0u; c < C; c++) {
            uint col = k * C + c;
            float s = 0.0;
            for (uint o0 = 0u; o0 < H; o0 += 4u) {
                [[unroll]] for (uint t = 0u; t < 4u; t++) s += pc.params.v[(o0 + t) * IN + col] * pc.rows.v[row + dz_at(0u) + o0 + t];
            }
            for (int t = 0; t < 4; t++) {
                if (w[t] != 0.0) atomic_add_f32(pc.d_triplane, ((k * C + c) * R + uint(q[t].y)) * R + uint(q[t].x), w[t] * s);
            }
        }
    }
}
