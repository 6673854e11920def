#version 460
//! conv_rows: one invocation computes a stride-1 convolution for NP (16) consecutive pixels of
//! one output row and MR (32; 4 in conv_rows_narrow) channels, out[co, y, x] = sum over
//! (ci, ky, kx) of W[co, ci, ky, kx] in[ci, y + ky - PAD, x + kx - PAD] (zero padding,
//! PAD = (KS - 1) / 2: the output has the input's size), then, as asked, the bias and a ReLU
//! (LPIPS's forward) or the value already in `out` and a ReLU mask (LPIPS's backward: the input
//! gradient of a stride-1 layer is this convolution of the output's gradient with the taps
//! flipped, `flip`, and the channels swapped, which `weight_t` already is).
//! The register tile for CPU devices (llvmpipe), where every load whose address is not built
//! from constants and push constants alone is a loop over the lanes (Mesa 22.3), about as
//! costly as forty multiply-adds: every invocation of a workgroup works on the same channels,
//! so per (ci, ky) each lane loads its share of the KS x MR weights and the subgroup shares
//! them by broadcasts at constant lanes (one load serves SG lanes), and one row of NP + KS - 1
//! input values serves KS x NP x MR multiply-adds from registers; where widths and channel
//! counts are even, two floats come in one 64-bit load. The `_texels` variants read the input
//! as texels and, with WVEC4, the weights as vec4 texels instead of the broadcasts (on lavapipe
//! 22.3 a broadcast is a loop over the lanes: LPIPS twice as fast); with IVEC4 (widths that are
//! multiples of 4) the input comes four columns a texel, six fetches a row of 18 values instead
//! of 18, since a vec4 fetch costs about what a float's does there. A GPU keeps the shared-memory tile
//! (`conv_fwd`, `conv_bwd`): 512 accumulators per invocation would spill there.
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint KS = 3u;   // kernel size (taps per row)
layout(constant_id = 1) const uint SG = 8u;   // subgroup size
layout(constant_id = 2) const uint PAIRS = 0u; // 1: the width is even; inputs are loaded two at a time
layout(constant_id = 3) const uint WPAIRS = 0u; // 1: cout is a multiple of MR; weights are loaded two at a time
layout(constant_id = 4) const uint WVEC4 = 0u;  // TEXELS: 1: the weights come as vec4 texels (w_t; cout a multiple of 4)
layout(constant_id = 5) const uint IVEC4 = 0u;  // TEXELS: 1: input_t is a vec4 view (width and in_at multiples of 4)

const uint NP = 16u;                          // output pixels of a row per invocation
#ifdef CONV_NARROW
const uint MR = 4u;                           // output channels per workgroup
#else
const uint MR = 32u;
#endif
const uint WL = (KS * MR + SG - 1u) / SG;     // weight loads per lane per (ci, ky)
const uint WL2 = (KS * MR / 2u + SG - 1u) / SG; // the same, two weights a load (MR is even)
const uint PAD = (KS - 1u) / 2u;              // "same" padding
const uint NV = NP + KS - 1u;                 // input values per (ci, ky)
const uint ODD = PAD % 2u;                    // the first value's place in its pair
const uint NPAIR = (ODD + NV + 1u) / 2u;

// With IVEC4, the columns come in blocks of four from the block holding x0 - PAD: LB blocks
// before x0's, NB in all, v[0] at value SKIP of the first.
const uint LB = (PAD + 3u) / 4u;
const uint NB = LB + (NP - 1u + PAD) / 4u + 1u;
const uint SKIP = 4u * LB - PAD;

const uint MQ = MR / 4u;
const uint ITEMS_PER_GROUP = 64u;             // row segments of NP pixels per workgroup
const uint ITEMS_PER_GROUP_Y = MR;

layout(push_constant, scalar) uniform Push {
    F32In  input_;     // [B, Cin, H, W] f32
    F32In  weight;     // [Cin*KS*KS, Cout] f32: W[co, ci, ky, kx] at ((ci*KS + ky)*KS + kx)*Cout + co
    F32In  bias;       // [Cout] f32 (bias = 1)
    F32In  act;        // [B, Cout, H, W] f32 (mask = 1): where it is <= 0 the result is 0
    F32Buf output_;    // out [B, Cout, H, W] f32
    uint batch;
    uint cin;
    uint cout;
    uint height;       // of the input and the output (stride 1, same padding)
    uint width;
    uint flip;         // 1: tap (ky, kx) reads weight (KS-1-ky, KS-1-kx)
    uint bias_relu;    // 1: out = max(0, acc + bias)
    uint accumulate;   // 1: acc plus the value already in out
    uint mask;         // 1: zero where act <= 0
    uint in_at;        // TEXELS: input_'s offset in the texel buffer, in floats (in vec4s with IVEC4)
    uint w_at;         // TEXELS with WVEC4: weight's offset in vec4s in w_t
} pc;

#ifdef TEXELS
// input_'s buffer as texels (the `_texels` variants): on lavapipe 22.3 a texel fetch of eight
// lanes is one gather, a storage load (even a 64-bit pair) a loop over the lanes.
layout(set = 0, binding = 0) uniform textureBuffer input_t;
uvec2 input_pair(PairsIn pairs, uint at) { return floatBitsToUint(vec2(texelFetch(input_t, int(pc.in_at + at)).x, texelFetch(input_t, int(pc.in_at + at + 1u)).x)); }
// The weights as vec4 texels (WVEC4): four channels of a tap in one fetch at an address every
// lane shares, eight 16-byte loads and a transpose on lavapipe 22.3, where a broadcast from
// another lane is a loop over the lanes, and a uniform buffer read at an offset built from the
// loop counters loads every lane's copy.
layout(set = 0, binding = 1) uniform textureBuffer w_t;
#else
uvec2 input_pair(PairsIn pairs, uint at) { return unpackUint2x32(pairs.v[at / 2u]); }
#endif

// This lane's share of the weights of one (ci, ky).
float wl[WL];
float wa[WL2], wb[WL2];

// Weight e (= tap * MR + channel) of the current (ci, ky), from the lane that loaded it (e is
// a constant once the loops unroll).
float weight(uint e) {
    if (WPAIRS == 1u) {
        uint h = e / 2u;
        return subgroupBroadcast(e % 2u == 0u ? wa[h / SG] : wb[h / SG], h % SG);
    }
    return subgroupBroadcast(wl[e / SG], e % SG);
}

void main() {
    uint segs = (pc.width + NP - 1u) / NP;
    uint s = gl_WorkGroupID.x * 64u + gl_LocalInvocationID.x;
    uint total = pc.batch * pc.height * segs;
    // Lanes past the end compute a clamped segment and store nothing: their subgroup's other
    // lanes need their share of the weights.
    bool live = s < total;
    // A subgroup with no live lane leaves as a whole (the broadcasts need only their own
    // subgroup's lanes): the deepest layers have fewer segments than a workgroup has lanes.
    if (subgroupAll(!live)) return;
    s = min(s, total - 1u);
    uint b = s / (pc.height * segs), r = s % (pc.height * segs);
    uint y = r / segs, x0 = (r % segs) * NP;
    uint m0 = gl_WorkGroupID.y * MR;
    uint plane = pc.height * pc.width;
    uint in_base = b * pc.cin * plane;

    vec4 acc[NP * MQ];
    [[unroll]] for (uint j = 0u; j < NP * MQ; j++) acc[j] = vec4(0.0);

    // The input columns this segment reads: x0 - PAD .. x0 - PAD + NV - 1 (with PAIRS, the
    // pairs from the even column at or before x0 - PAD), clamped for a safe address and
    // weighted 0 outside the image (with an even width a pair is all inside or all outside).
    const uint NC = PAIRS == 1u ? NPAIR : NV;
    uint cols[NC];
    float inside[NC];
    [[unroll]] for (uint p = 0u; p < NC; p++) {
        int ix = PAIRS == 1u ? int(x0) - int(PAD + ODD) + 2 * int(p) : int(x0 + p) - int(PAD);
        inside[p] = (ix >= 0 && ix < int(pc.width)) ? 1.0 : 0.0;
        cols[p] = uint(clamp(ix, 0, int(pc.width) - 1));
    }
    // The blocks of four columns (IVEC4), clamped and weighted the same way (a block is all
    // inside or all outside: the width is a multiple of 4).
    uint bcols[NB];
    float binside[NB];
    [[unroll]] for (uint q = 0u; q < NB; q++) {
        int bx = int(x0 / 4u) - int(LB) + int(q);
        binside[q] = (bx >= 0 && bx < int(pc.width / 4u)) ? 1.0 : 0.0;
        bcols[q] = uint(clamp(bx, 0, int(pc.width / 4u) - 1));
    }
    // Two floats per 64-bit load (`PairsIn`) halve the input's loads.
    PairsIn pairs = PairsIn(uint64_t(pc.input_));
    PairsIn wpairs = PairsIn(uint64_t(pc.weight));
    for (uint ci = 0u; ci < pc.cin; ci++) {
        for (uint ky = 0u; ky < KS; ky++) {
            int iy = int(y + ky) - int(PAD);
            float row_in = (iy >= 0 && iy < int(pc.height)) ? 1.0 : 0.0;
            uint row = in_base + ci * plane + uint(clamp(iy, 0, int(pc.height) - 1)) * pc.width;
            float v[NV];
#ifdef TEXELS
            if (IVEC4 == 1u) {
                // A texel fetch of a vec4 costs about what one of a float does on lavapipe.
                [[unroll]] for (uint q = 0u; q < NB; q++) {
                    vec4 t = texelFetch(input_t, int(pc.in_at + row / 4u + bcols[q])) * (binside[q] * row_in);
                    [[unroll]] for (uint c = 0u; c < 4u; c++) {
                        if (4u * q + c >= SKIP && 4u * q + c - SKIP < NV) v[4u * q + c - SKIP] = t[c];
                    }
                }
            } else
#endif
            if (PAIRS == 1u) {
                [[unroll]] for (uint p = 0u; p < NPAIR; p++) {
                    uvec2 u = input_pair(pairs, row + cols[p]);
                    float m = inside[p] * row_in;
                    if (2u * p >= ODD && 2u * p - ODD < NV) v[2u * p - ODD] = uintBitsToFloat(u.x) * m;
                    if (2u * p + 1u - ODD < NV) v[2u * p + 1u - ODD] = uintBitsToFloat(u.y) * m;
                }
            } else {
#ifdef TEXELS
                [[unroll]] for (uint p = 0u; p < NV; p++) v[p] = texelFetch(input_t, int(pc.in_at + row + cols[p])).x * (inside[p] * row_in);
#else
                [[unroll]] for (uint p = 0u; p < NV; p++) v[p] = pc.input_.v[row + cols[p]] * (inside[p] * row_in);
#endif
            }
            // The KS x MR weights of (ci, ky): each lane loads one in SG (weight e = tap * MR
            // + channel at lane e % SG of load e / SG; with WPAIRS, pair e / 2 at lane
            // (e / 2) % SG of load e / 2 / SG), so one load serves the subgroup, which shares
            // them by broadcasts at constant lanes. Channels past cout are read clamped and
            // never stored.
            uint wy = pc.flip != 0u ? KS - 1u - ky : ky;
#ifdef TEXELS
            if (WVEC4 == 1u) {
                // Each accumulator is loaded and stored once per (ci, ky), for its KS taps:
                // llvmpipe keeps the tile on the stack (512 floats), so a load and a store per
                // multiply-add would bound this loop by the stores.
                [[unroll]] for (uint q = 0u; q < MQ; q++) {
                    vec4 w[KS];
                    [[unroll]] for (uint kx = 0u; kx < KS; kx++) {
                        uint wx = pc.flip != 0u ? KS - 1u - kx : kx;
                        uint co = min(m0 + 4u * q, pc.cout - 4u);
                        uint at = (((ci * KS + wy) * KS + wx) * pc.cout + co) / 4u;
                        w[kx] = texelFetch(w_t, int(pc.w_at + at));
                    }
                    [[unroll]] for (uint p = 0u; p < NP; p++) {
                        vec4 a = acc[p * MQ + q];
                        [[unroll]] for (uint kx = 0u; kx < KS; kx++) a = fma(w[kx], vec4(v[p + kx]), a);
                        acc[p * MQ + q] = a;
                    }
                }
                continue;
            }
#endif
            if (WPAIRS == 1u) {
                [[unroll]] for (uint j = 0u; j < WL2; j++) {
                    uint e = 2u * min(j * SG + gl_SubgroupInvocationID, KS * MR / 2u - 1u);
                    uint kx = e / MR, wx = pc.flip != 0u ? KS - 1u - kx : kx;
                    uvec2 u = unpackUint2x32(wpairs.v[(((ci * KS + wy) * KS + wx) * pc.cout + m0 + e % MR) / 2u]);
                    wa[j] = uintBitsToFloat(u.x);
                    wb[j] = uintBitsToFloat(u.y);
                }
            } else {
                [[unroll]] for (uint j = 0u; j < WL; j++) {
                    uint e = min(j * SG + gl_SubgroupInvocationID, KS * MR - 1u);
                    uint kx = e / MR, wx = pc.flip != 0u ? KS - 1u - kx : kx;
                    wl[j] = pc.weight.v[((ci * KS + wy) * KS + wx) * pc.cout + min(m0 + e % MR, pc.cout - 1u)];
                }
            }
            [[unroll]] for (uint kx = 0u; kx < KS; kx++) {
                [[unroll]] for (uint q = 0u; q < MQ; q++) {
                    uint e = kx * MR + 4u * q;
                    vec4 w = vec4(weight(e), weight(e + 1u), weight(e + 2u), weight(e + 3u));
                    [[unroll]] for (uint p = 0u; p < NP; p++) acc[p * MQ + q] = fma(w, vec4(v[p + kx]), acc[p * MQ + q]);
                }
            }
        }
    }

    if (!live) return;
    [[unroll]] for (uint q = 0u; q < MQ; q++) {
        [[unroll]] for (uint c = 0u; c < 4u; c++) {
            uint co = m0 + 4u * q + c;
            if (co >= pc.cout) break;
            float bias = 0.0;
            if (pc.bias_relu != 0u) bias = pc.bias.v[co];
            uint at = (b * pc.cout + co) * plane + y * pc.width + x0;
            [[unroll]] for (uint p = 0u; p < NP; p++) {
                if (x0 + p >= pc.width) break;
                float o = acc[p * MQ + q][c];
                if (pc.bias_relu != 0u) o = max(0.0, o + bias);
                if (pc.accumulate != 0u) o += pc.output_.v[at + p];
                if (pc.mask != 0u && !(pc.act.v[at + p] > 0.0)) o = 0.0;
                pc.output_.v[at + p] = o;
            }
        }
    }
}
