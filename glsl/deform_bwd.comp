#version 460
//! deform_bwd: one invocation takes one Gaussian through the whole network again (the plain
//! evaluation: triplane sample, masked 6D pose, every layer) and back, adding its share of the
//! gradient of sum(g_offset * offset) to every weight, bias, GroupNorm affine parameter, the
//! triplane and the 6D pose with float atomics. A correct, slow path: one atomic per parameter
//! and Gaussian (a reduction by GEMM over Gaussians is what training at scale needs). Its
//! working arrays live in a global buffer. Its long loops step four at a time: llvmpipe stops an
//! invocation's loops after 65,535 iterations in all (LP_MAX_TGSI_LOOP_ITERATIONS), which the
//! plain loops passed at hidden width 128, silently truncating the result.
#extension GL_EXT_control_flow_attributes : require
#include "common/buffers.glsl"
#include "common/atomic.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

const uint MAXIN = 3u * 32u + 126u;
// Working arrays of one invocation, in a global buffer.
const uint OFF_X0 = 0u;
const uint OFF_XHAT = OFF_X0 + MAXIN;
const uint OFF_Y = OFF_XHAT + MAX_LAYERS * MAX_HIDDEN;
const uint OFF_SIG = OFF_Y + MAX_LAYERS * MAX_HIDDEN;
const uint OFF_Z = OFF_SIG + MAX_LAYERS * 4u;
const uint OFF_DX = OFF_Z + MAX_HIDDEN;
const uint OFF_DZ = OFF_DX + MAX_HIDDEN;
const uint OFF_DPREV = OFF_DZ + MAX_HIDDEN;
const uint SCRATCH = OFF_DPREV + MAXIN;

layout(push_constant, scalar) uniform Push {
    F32In  triplane;    // [3, R, R, C] f32 texel-major
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32 in 0..21
    U32In  ring;        // [22,21] u32
    F32In  pose6d;      // [21,6] f32
    F32In  params;      // packed W0 b0 (W_l b_l)... W_out b_out, then (gamma_l beta_l)...
    F32In  g_offset;    // [N,3] f32 cotangent
    F32Buf d_params;    // out, same layout, accumulated
    F32Buf d_triplane;  // out [3, R, R, C], accumulated
    F32Buf d_pose6d;    // out [21,6], accumulated
    F32Buf scratch;     // [N, SCRATCH] f32 per-invocation working arrays
    uint n;
    uint channels;
    uint res;
    uint hidden;
    uint layers;        // hidden layers L
    uint _pad;
} pc;

uint in_dim() { return 3u * pc.channels + 126u; }
// Offsets in `params`.
uint w_at(uint l) {
    uint H = pc.hidden, IN = in_dim();
    return l == 0u ? 0u : H * IN + H + (l - 1u) * (H * H + H);
}
uint b_at(uint l) { uint H = pc.hidden; return w_at(l) + (l == 0u ? H * in_dim() : (l == pc.layers ? 3u * H : H * H)); }
uint gn_at(uint l) { uint H = pc.hidden; return w_at(pc.layers) + 3u * H + 3u + 2u * l * H; }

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
    uint i = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    uint dom = pc.dominant.v[i];
    if (dom == 0u) return; // zero offset, zero gradient
    uint sbase = i * SCRATCH;
    uint C = pc.channels, R = pc.res, H = pc.hidden, L = pc.layers, IN = in_dim();
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);

    // Input: triplane features, then the pose masked by the dominant joint's 4-ring.
    for (uint k = 0u; k < 3u; k++) {
        vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
        ivec2 q[4]; float w[4];
        taps(uv, q, w);
        for (uint c = 0u; c < C; c++) {
            float s = 0.0;
            for (int t = 0; t < 4; t++) if (w[t] != 0.0) s += w[t] * pc.triplane.v[((k * R + uint(q[t].y)) * R + uint(q[t].x)) * C + c];
            pc.scratch.v[sbase + OFF_X0 + (k * C + c)] = s;
        }
    }
    for (uint j = 0u; j < 21u; j++) {
        float m = float(pc.ring.v[dom * 21u + j]);
        for (uint k = 0u; k < 6u; k++) pc.scratch.v[sbase + OFF_X0 + (3u * C + 6u * j + k)] = m * pc.pose6d.v[6u * j + k];
    }

    // Forward, keeping each hidden layer's normalised values, deviations and outputs.
    for (uint l = 0u; l < L; l++) {
        uint fan = l == 0u ? IN : H;
        for (uint o = 0u; o < H; o++) {
            float s = pc.params.v[b_at(l) + o];
            for (uint k0 = 0u; k0 < fan; k0 += 4u) {
                [[unroll]] for (uint t = 0u; t < 4u; t++) {
                    uint k = k0 + t;
                    if (k < fan) s += pc.params.v[w_at(l) + o * fan + k] * (l == 0u ? pc.scratch.v[sbase + OFF_X0 + (k)] : pc.scratch.v[sbase + OFF_Y + ((l - 1u) * MAX_HIDDEN + k)]);
                }
            }
            pc.scratch.v[sbase + OFF_Z + (o)] = s;
        }
        uint per = H / 4u;
        for (uint g = 0u; g < 4u; g++) {
            float mean = 0.0;
            for (uint k = 0u; k < per; k++) mean += pc.scratch.v[sbase + OFF_Z + (g * per + k)];
            mean /= float(per);
            float var = 0.0;
            for (uint k = 0u; k < per; k++) var += (pc.scratch.v[sbase + OFF_Z + (g * per + k)] - mean) * (pc.scratch.v[sbase + OFF_Z + (g * per + k)] - mean);
            pc.scratch.v[sbase + OFF_SIG + (l * 4u + g)] = sqrt(var / float(per) + 1e-5);
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                pc.scratch.v[sbase + OFF_XHAT + ((l) * MAX_HIDDEN + o)] = (pc.scratch.v[sbase + OFF_Z + (o)] - mean) / pc.scratch.v[sbase + OFF_SIG + (l * 4u + g)];
                pc.scratch.v[sbase + OFF_Y + ((l) * MAX_HIDDEN + o)] = max(0.0, pc.params.v[gn_at(l) + o] * pc.scratch.v[sbase + OFF_XHAT + ((l) * MAX_HIDDEN + o)] + pc.params.v[gn_at(l) + H + o]);
            }
        }
    }

    // Backward.
    float dy_out[3];
    for (uint c = 0u; c < 3u; c++) dy_out[c] = 0.01 * pc.g_offset.v[3u * i + c];
    for (uint k = 0u; k < H; k++) pc.scratch.v[sbase + OFF_DX + (k)] = 0.0;
    for (uint c = 0u; c < 3u; c++) {
        atomic_add_f32(pc.d_params, b_at(L) + c, dy_out[c]);
        for (uint k = 0u; k < H; k++) {
            atomic_add_f32(pc.d_params, w_at(L) + c * H + k, dy_out[c] * pc.scratch.v[sbase + OFF_Y + ((L - 1u) * MAX_HIDDEN + k)]);
            pc.scratch.v[sbase + OFF_DX + (k)] += pc.params.v[w_at(L) + c * H + k] * dy_out[c];
        }
    }
    for (uint ll = L; ll > 0u; ll--) {
        uint l = ll - 1u;
        uint per = H / 4u;
        for (uint g = 0u; g < 4u; g++) {
            float m1 = 0.0, m2 = 0.0;
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                float d = pc.scratch.v[sbase + OFF_Y + ((l) * MAX_HIDDEN + o)] > 0.0 ? pc.scratch.v[sbase + OFF_DX + (o)] : 0.0;
                atomic_add_f32(pc.d_params, gn_at(l) + o, d * pc.scratch.v[sbase + OFF_XHAT + ((l) * MAX_HIDDEN + o)]);
                atomic_add_f32(pc.d_params, gn_at(l) + H + o, d);
                float dh = d * pc.params.v[gn_at(l) + o];
                pc.scratch.v[sbase + OFF_DZ + (o)] = dh;
                m1 += dh;
                m2 += dh * pc.scratch.v[sbase + OFF_XHAT + ((l) * MAX_HIDDEN + o)];
            }
            m1 /= float(per);
            m2 /= float(per);
            for (uint k = 0u; k < per; k++) {
                uint o = g * per + k;
                pc.scratch.v[sbase + OFF_DZ + (o)] = (pc.scratch.v[sbase + OFF_DZ + (o)] - m1 - pc.scratch.v[sbase + OFF_XHAT + ((l) * MAX_HIDDEN + o)] * m2) / pc.scratch.v[sbase + OFF_SIG + (l * 4u + g)];
            }
        }
        uint fan = l == 0u ? IN : H;
        for (uint k = 0u; k < fan; k++) pc.scratch.v[sbase + OFF_DPREV + (k)] = 0.0;
        for (uint o = 0u; o < H; o++) {
            atomic_add_f32(pc.d_params, b_at(l) + o, pc.scratch.v[sbase + OFF_DZ + (o)]);
            for (uint k0 = 0u; k0 < fan; k0 += 4u) {
                [[unroll]] for (uint t = 0u; t < 4u; t++) {
                    uint k = k0 + t;
                    if (k >= fan) continue;
                    float xin = l == 0u ? pc.scratch.v[sbase + OFF_X0 + (k)] : pc.scratch.v[sbase + OFF_Y + ((l - 1u) * MAX_HIDDEN + k)];
                    atomic_add_f32(pc.d_params, w_at(l) + o * fan + k, pc.scratch.v[sbase + OFF_DZ + (o)] * xin);
                    pc.scratch.v[sbase + OFF_DPREV + (k)] += pc.params.v[w_at(l) + o * fan + k] * pc.scratch.v[sbase + OFF_DZ + (o)];
                }
            }
        }
        if (l == 0u) {
            for (uint k = 0u; k < 3u; k++) {
                vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
                ivec2 q[4]; float w[4];
                taps(uv, q, w);
                for (uint c = 0u; c < C; c++) {
                    for (int t = 0; t < 4; t++) {
                        if (w[t] != 0.0) atomic_add_f32(pc.d_triplane, ((k * R + uint(q[t].y)) * R + uint(q[t].x)) * C + c, w[t] * pc.scratch.v[sbase + OFF_DPREV + (k * C + c)]);
                    }
                }
            }
            for (uint j = 0u; j < 21u; j++) {
                if (pc.ring.v[dom * 21u + j] == 0u) continue;
                for (uint k = 0u; k < 6u; k++) atomic_add_f32(pc.d_pose6d, 6u * j + k, pc.scratch.v[sbase + OFF_DPREV + (3u * C + 6u * j + k)]);
            }
        } else {
            for (uint k = 0u; k < H; k++) pc.scratch.v[sbase + OFF_DX + (k)] = pc.scratch.v[sbase + OFF_DPREV + (k)];
        }
    }
}
