#version 460
//! deform_dense: one invocation computes a dense layer for MR items: out[o, i] = sum_k W[o, k]
//! x[k, i] + b[o] for every output o. Its MR items' inputs are loaded once and stay in
//! registers (the item and input loops unroll, so they are constant-indexed; a CPU device keeps
//! what does not fit on its own stack, which is far cheaper than the device memory a shader
//! reads); each weight load then serves MR multiply-adds. On lavapipe every shader-level load
//! costs about as much as twenty multiply-adds, so this reuse is what sets the speed. W (as
//! `deform_pack` lays it out: row o's K weights from vec4 o K4) and the biases are uniform
//! buffers read at the same address by every invocation. With NORM, x is a hidden layer's
//! pre-norm value and goes through its GroupNorm and ReLU first (`deform_norm`'s forward, with
//! FIRST the pose half of the item's dominant joint added before), so a frame's forward needs no
//! pass of its own per layer. x and out are feature-major (feature f of item i at f * count + i).
//! FP16 (`deform_dense_fp16`, a frame's hidden layers where the device has `shaderFloat16` and
//! the network was asked for half precision): the weights come rounded to halves
//! (`deform_pack_half`), the inputs are rounded after their GroupNorm and ReLU, and the products
//! are summed in half precision eight to a partial sum (two half-vec4 multiply-adds per eight
//! weights, the rate a GPU doubles), the partial sums in f32.
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require
#ifdef FP16
#extension GL_EXT_shader_explicit_arithmetic_types_float16 : require
#endif
#include "common/buffers.glsl"
#include "common/deform.glsl"

layout(local_size_x = 64) in;

layout(constant_id = 0) const uint K = 128u;        // inputs, 1..MAX_HIDDEN
layout(constant_id = 1) const uint MR = 8u;         // items per invocation
layout(constant_id = 2) const uint NORM = 0u;       // 1: GroupNorm and ReLU of layer LAYER first (K = its width)
layout(constant_id = 3) const uint LAYER = 0u;
layout(constant_id = 4) const uint FIRST = 0u;      // 1 (with NORM): x plus h_pose[dominant]
// TEXELS: 0, or the subgroup's size where broadcasts gather (Mesa 25): then each lane fetches
// a different weight vec4 of a row and the multiply-adds take them by broadcasts from constant
// lanes (used only when gl_SubgroupSize matches).
layout(constant_id = 5) const uint BCAST = 0u;
// 1: out is item-major ([count, rows]: the triplane features' gradient for the deterministic
// gather, which reads an item's features together); 0: feature-major.
layout(constant_id = 6) const uint ITEM_MAJOR = 0u;
// TEXELS: 1: x_t is a vec4 view (count, x_at and MR multiples of 4): four items' feature in one
// fetch, which costs about what a float's does on lavapipe.
layout(constant_id = 7) const uint XVEC4 = 0u;
const uint K4 = (K + 3u) / 4u;
const uint PER = K4 / 4u;                           // vec4s per GroupNorm group (4 groups)

#ifdef FP16
// [rows, K8] uvec4, eight halves each (zero past K; `deform_pack_half`).
const uint K8 = (K + 7u) / 8u;
layout(set = 0, binding = 0, std140) uniform Weights { uvec4 v[DENSE_W_VEC4 / 2u]; } w;
#else
// [rows, K4] vec4 (zero past K); the biases [rows] as vec4s (zero without).
layout(set = 0, binding = 0, std140) uniform Weights { vec4 v[DENSE_W_VEC4]; } w;
#endif
layout(set = 0, binding = 1, std140) uniform Bias { vec4 v[MAX_HIDDEN / 4u]; } bias;
// `deform_norm`'s parameters (NORM).
layout(set = 0, binding = 2, std140) uniform Misc { vec4 v[MISC_VEC4]; } misc;

layout(push_constant, scalar) uniform Push {
    F32In  x;          // [K, count] f32 feature-major
    F32In  h_pose;     // [22, K] f32 the first layer's pose half (FIRST)
    U32In  dominant;   // [count] u32 (FIRST)
    F32Buf out_;       // out [rows, count] f32 feature-major ([count, rows] with ITEM_MAJOR)
    uint count;        // items
    uint rows;         // outputs, at most MAX_HIDDEN
    uint x_at;         // TEXELS: x's offset in the texel buffer, in floats (vec4s with XVEC4)
    uint w_at;         // TEXELS: the layer's W in w_t, in vec4s
} pc;

#ifdef TEXELS
// x's buffer as texels (`deform_dense_texels`, a CPU device's layout): on lavapipe 22.3 a texel
// fetch of eight lanes is one gather, a storage load a loop over the lanes; the items' inputs
// were half of this kernel's time.
layout(set = 0, binding = 3) uniform textureBuffer x_t;
float load_x(uint at) { return texelFetch(x_t, int(pc.x_at + at)).x; }
// The packed weights again, as vec4 texels (`w_at` = the layer's first): lavapipe 22.3 reads a
// uniform buffer once for all lanes only at a constant offset; at one built from the row
// counter it loads and inserts every lane's copy (about twenty instructions a weight, most of
// this kernel's time), where a vec4 texel is eight 16-byte loads and a transpose for four.
layout(set = 0, binding = 4) uniform textureBuffer w_t;
// The first layer's pose half as vec4 texels too (FIRST; a storage load is a lane loop).
layout(set = 0, binding = 5) uniform textureBuffer h_pose_t;   // [22, K / 4] vec4
vec4 h_pose4(uint a) { return texelFetch(h_pose_t, int(a / 4u)); }
#else
float load_x(uint at) { return pc.x.v[at]; }
vec4 h_pose4(uint a) { return vec4(pc.h_pose.v[a], pc.h_pose.v[a + 1u], pc.h_pose.v[a + 2u], pc.h_pose.v[a + 3u]); }
#endif

float sum4(vec4 v) { return v.x + v.y + v.z + v.w; }

// The MR items' inputs, private to the invocation (indexed by unrolled loops only).
vec4 x[MR][K4];

// acc[m] += W[o, 4k .. 4k + 3] . x[m][k] for the MR items (wk: those weights).
void madd(inout float acc[MR], vec4 wk, uint k) {
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        acc[m] = fma(wk.x, x[m][k].x, acc[m]);
        acc[m] = fma(wk.y, x[m][k].y, acc[m]);
        acc[m] = fma(wk.z, x[m][k].z, acc[m]);
        acc[m] = fma(wk.w, x[m][k].w, acc[m]);
    }
}

// Row o of the output for the items that exist: the sums plus the bias.
void store_row(uint o, float acc[MR], uint i0, uint n) {
    float b = bias.v[o / 4u][o % 4u];
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        if (i0 + m < n) pc.out_.v[ITEM_MAJOR == 1u ? (i0 + m) * pc.rows + o : o * n + i0 + m] = acc[m] + b;
    }
}

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    uint n = pc.count, i0 = t * MR;
    // With BCAST every lane of a subgroup takes part in the broadcasts: lanes past the end
    // compute on the last item and store nothing.
    if (i0 >= n && BCAST == 0u) return;
#ifdef TEXELS
    if (XVEC4 == 1u) {
        // Blocks of four items (a block is all inside or all past the end: n is a multiple
        // of 4), transposed into each item's vec4s of four features.
        uint nb = n / 4u;
        [[unroll]] for (uint mb = 0u; mb < MR / 4u; mb++) {
            uint ib = min(i0 / 4u + mb, nb - 1u);
            [[unroll]] for (uint k = 0u; k < K4; k++) {
                vec4 t[4];
                [[unroll]] for (uint j = 0u; j < 4u; j++) t[j] = 4u * k + j < K ? texelFetch(x_t, int(pc.x_at + (4u * k + j) * nb + ib)) : vec4(0.0);
                [[unroll]] for (uint j = 0u; j < 4u; j++) x[4u * mb + j][k] = vec4(t[0][j], t[1][j], t[2][j], t[3][j]);
            }
        }
    } else
#endif
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        uint i = min(i0 + m, n - 1u);
        [[unroll]] for (uint k = 0u; k < K4; k++) {
            uint f = 4u * k;
            x[m][k] = vec4(load_x(f * n + i), f + 1u < K ? load_x((f + 1u) * n + i) : 0.0,
                           f + 2u < K ? load_x((f + 2u) * n + i) : 0.0, f + 3u < K ? load_x((f + 3u) * n + i) : 0.0);
        }
    }
    if (NORM == 1u) {
        uint gb = 2u * K4 * LAYER;
        [[unroll]] for (uint m = 0u; m < MR; m++) {
            if (FIRST == 1u) {
                uint d = pc.dominant.v[min(i0 + m, n - 1u)] * K;
                [[unroll]] for (uint k = 0u; k < K4; k++) {
                    uint a = d + 4u * k;
                    x[m][k] += h_pose4(a);
                }
            }
            [[unroll]] for (uint g = 0u; g < 4u; g++) {
                vec4 s = vec4(0.0);
                [[unroll]] for (uint k = 0u; k < PER; k++) s += x[m][g * PER + k];
                float mean = sum4(s) / float(4u * PER);
                vec4 q = vec4(0.0);
                [[unroll]] for (uint k = 0u; k < PER; k++) { vec4 e = x[m][g * PER + k] - mean; q += e * e; }
                float sig = sqrt(sum4(q) / float(4u * PER) + 1e-5);
                [[unroll]] for (uint k = 0u; k < PER; k++) {
                    uint o = g * PER + k;
                    x[m][o] = max(vec4(0.0), (x[m][o] - mean) / sig * misc.v[gb + o] + misc.v[gb + K4 + o]);
                }
            }
        }
    }
    // One float accumulator per item, not a vec4: on a CPU device every float of a lane is a
    // vector register, and MR vec4s (32) would not fit AVX2's sixteen, so each multiply-add
    // would load and store its accumulator on the stack.
    uint rows = pc.rows;
#ifdef FP16
    // The inputs in half precision, two half-vec4s per uvec4 of weights (zero past K4).
    f16vec4 xh[MR][2u * K8];
    [[unroll]] for (uint m = 0u; m < MR; m++) {
        [[unroll]] for (uint k = 0u; k < 2u * K8; k++) {
            xh[m][k] = f16vec4(0.0);
            if (k < K4) xh[m][k] = f16vec4(x[m][k]);
        }
    }
    // Four uvec4s (32 weights) a half-precision partial sum: eight products in each of its
    // components, summed in f32 after.
    const uint CHUNK = 4u;
    for (uint o = 0u; o < rows; o++) {
        float acc[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] = 0.0;
        [[unroll]] for (uint c0 = 0u; c0 < K8; c0 += CHUNK) {
            f16vec4 part[MR];
            [[unroll]] for (uint m = 0u; m < MR; m++) part[m] = f16vec4(0.0);
            [[unroll]] for (uint c = c0; c < min(c0 + CHUNK, K8); c++) {
                uvec4 u = w.v[o * K8 + c];
                f16vec4 w0 = f16vec4(unpackFloat2x16(u.x), unpackFloat2x16(u.y));
                f16vec4 w1 = f16vec4(unpackFloat2x16(u.z), unpackFloat2x16(u.w));
                [[unroll]] for (uint m = 0u; m < MR; m++) part[m] = fma(w1, xh[m][2u * c + 1u], fma(w0, xh[m][2u * c], part[m]));
            }
            [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] += (float(part[m].x) + float(part[m].y)) + (float(part[m].z) + float(part[m].w));
        }
        store_row(o, acc, i0, n);
    }
    return;
#endif
#ifdef TEXELS
    // Every lane fetched the same weights (the fetch helper ran once per vec4 for all lanes, a
    // third of this kernel's time on lavapipe); with BCAST one fetch serves BCAST vec4s.
    if (BCAST > 0u && gl_SubgroupSize == BCAST) {
        for (uint o = 0u; o < rows; o++) {
            float acc[MR];
            [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] = 0.0;
            [[unroll]] for (uint kb = 0u; kb < K4; kb += BCAST) {
                vec4 wl = texelFetch(w_t, int(pc.w_at + o * K4 + min(kb + gl_SubgroupInvocationID, K4 - 1u)));
                [[unroll]] for (uint c = 0u; c < BCAST; c++) {
                    if (kb + c < K4) madd(acc, subgroupBroadcast(wl, c), kb + c);
                }
            }
            store_row(o, acc, i0, n);
        }
        return;
    }
#endif
    for (uint o = 0u; o < rows; o++) {
        float acc[MR];
        [[unroll]] for (uint m = 0u; m < MR; m++) acc[m] = 0.0;
        [[unroll]] for (uint k = 0u; k < K4; k++) {
#ifdef TEXELS
            madd(acc, texelFetch(w_t, int(pc.w_at + o * K4 + k)), k);
#else
            madd(acc, w.v[o * K4 + k], k);
#endif
        }
        store_row(o, acc, i0, n);
    }
}
