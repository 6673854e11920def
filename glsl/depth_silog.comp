#version 460
//! depth_silog: the release's DepthLoss of a rendered depth image (camera z splatted on 0, not
//! divided by alpha) against its target: over the pixels valid in both, each min-max
//! normalised, the scale-invariant log error sqrt(mean g^2 - 0.5 mean(g)^2) of
//! g = log target - log render (pixels normalised to 0 drop out); it writes the value and adds
//! the gradient, through the minimum and maximum too, to the cotangent. Four dispatches of this
//! kernel (STAGE), the first three over `groups` workgroups, each workgroup a contiguous chunk
//! of the pixels walked in strides of 32 (one workgroup of 256 walking the whole image three
//! times left the other cores idle: 40-67 ms in the avatar step on lavapipe 22.3, 22 ms now;
//! workgroups of 256 made each of the many trees' barriers cost 32 coroutine switches there:
//! 77-81 ms, of 64 26 ms):
//!   0: the chunk's minimum and maximum of both (the render's with the first index on ties)
//!      into its record of `partials`;
//!   1: the records' minimum and maximum, then the chunk's moments of g into its record;
//!   2: the moments summed, the loss (written by workgroup 0), each pixel's own gradient added,
//!      and the chunk's shares through the minimum and maximum into its record;
//!   3: one workgroup sums those shares and adds them at the minimum's and maximum's pixels.
//! Every reduction runs over the records in one fixed tree: the same bits every run.
//! TEXELS (`depth_silog_texels`, a CPU device's layout) reads the render and the target as
//! texels in the three walks.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 32) in;
const uint LOCAL = 32u;
const uint ITEMS_PER_GROUP = 1u; // one workgroup per chunk (stage 3: one in all)
// Floats per workgroup's record of `partials`: minimum and maximum of the render and the
// target, the render's indices of its minimum and maximum (as bits), the moments (sum of g,
// of g^2, count), the shares through the minimum and maximum, one unused.
const uint RECORD = 12u;
// Most workgroups a loss takes (one record an invocation in the reductions).
const uint MAX_GROUPS = LOCAL;

layout(constant_id = 0) const uint STAGE = 0u;

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered depth at view.offset
    F32In  target;      // [H,W] f32 target depth, 0 = invalid
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf value;       // out [1] f32 the loss (unweighted)
    F32Buf partials;    // scratch [groups, RECORD] f32 each workgroup's record
    ImageView view;
    float weight;       // the term's weight (on the gradient only)
    uint groups;        // workgroups of stages 0-2 (1..MAX_GROUPS)
} pc;

shared float s_a[LOCAL];
shared float s_b[LOCAL];
shared float s_c[LOCAL];
shared float s_d[LOCAL];
shared uint s_i[LOCAL];
shared uint s_j[LOCAL];

#ifdef TEXELS
// The inputs as texels (one gather for eight lanes on lavapipe 22.3, where a storage load is a
// loop over the lanes: the walks' loads were most of this kernel's time). The cotangent stays
// a storage read-modify-write.
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W] f32
float depth(uint p) { return texelFetch(image_t, int(p * pc.view.stride + pc.view.offset)).x; }
float target_depth(uint p) { return texelFetch(target_t, int(p)).x; }
#else
float depth(uint p) { return pc.image.v[p * pc.view.stride + pc.view.offset]; }
float target_depth(uint p) { return pc.target.v[p]; }
#endif
float field(uint w, uint k) { return pc.partials.v[w * RECORD + k]; }

// Minima and maxima of every invocation's values (o and its index, target) in a fixed tree;
// every invocation gets the result.
void minmax_tree(uint t, inout float omin, inout float omax, inout float tmin, inout float tmax, inout uint imin, inout uint imax) {
    s_a[t] = omin; s_b[t] = omax; s_c[t] = tmin; s_d[t] = tmax; s_i[t] = imin; s_j[t] = imax;
    barrier();
    for (uint s = LOCAL / 2u; s > 0u; s >>= 1u) {
        if (t < s) {
            uint q = t + s;
            if (s_a[q] < s_a[t] || (s_a[q] == s_a[t] && s_i[q] < s_i[t])) { s_a[t] = s_a[q]; s_i[t] = s_i[q]; }
            if (s_b[q] > s_b[t] || (s_b[q] == s_b[t] && s_j[q] < s_j[t])) { s_b[t] = s_b[q]; s_j[t] = s_j[q]; }
            s_c[t] = min(s_c[t], s_c[q]);
            s_d[t] = max(s_d[t], s_d[q]);
        }
        barrier();
    }
    omin = s_a[0]; omax = s_b[0]; tmin = s_c[0]; tmax = s_d[0]; imin = s_i[0]; imax = s_j[0];
    barrier();
}

// Sums of every invocation's three values in a fixed tree; every invocation gets them.
vec3 sum_tree(uint t, vec3 v) {
    s_a[t] = v.x; s_b[t] = v.y; s_c[t] = v.z;
    barrier();
    for (uint s = LOCAL / 2u; s > 0u; s >>= 1u) {
        if (t < s) { s_a[t] += s_a[t + s]; s_b[t] += s_b[t + s]; s_c[t] += s_c[t + s]; }
        barrier();
    }
    vec3 r = vec3(s_a[0], s_b[0], s_c[0]);
    barrier();
    return r;
}

void main() {
    uint t = gl_LocalInvocationID.x;
    uint w = gl_WorkGroupID.x;
    uint px = pc.view.pixels;
    uint chunk = (px + pc.groups - 1u) / pc.groups;
    uint lo = min(px, w * chunk), hi = min(px, lo + chunk);

    // The minimum and maximum of both over S1: this chunk's (stage 0), else the records'.
    float omin = 3.0e38, omax = -3.0e38, tmin = 3.0e38, tmax = -3.0e38;
    uint imin = 0xffffffffu, imax = 0xffffffffu;
    if (STAGE == 0u) {
        for (uint p = lo + t; p < hi; p += LOCAL) {
            float o = depth(p), g = target_depth(p);
            if (o > 0.0 && g > 0.0) {
                if (o < omin) { omin = o; imin = p; }
                if (o > omax) { omax = o; imax = p; }
                tmin = min(tmin, g);
                tmax = max(tmax, g);
            }
        }
    } else if (t < pc.groups) {
        omin = field(t, 0u); omax = field(t, 1u); tmin = field(t, 2u); tmax = field(t, 3u);
        imin = floatBitsToUint(field(t, 4u)); imax = floatBitsToUint(field(t, 5u));
    }
    minmax_tree(t, omin, omax, tmin, tmax, imin, imax);
    if (STAGE == 0u) {
        if (t == 0u) {
            uint r = w * RECORD;
            pc.partials.v[r] = omin; pc.partials.v[r + 1u] = omax; pc.partials.v[r + 2u] = tmin; pc.partials.v[r + 3u] = tmax;
            pc.partials.v[r + 4u] = uintBitsToFloat(imin); pc.partials.v[r + 5u] = uintBitsToFloat(imax);
        }
        return;
    }
    if (imin == 0xffffffffu) {
        // No pixel valid in both: the loss is 0 and has no gradient.
        if (STAGE == 2u && w == 0u && t == 0u) pc.value.v[0] = 0.0;
        return;
    }
    float dout = omax - omin + 1e-4, dtgt = tmax - tmin + 1e-4;
    if (STAGE == 1u) {
        // The chunk's moments of g over S2.
        vec3 m = vec3(0.0);
        for (uint p = lo + t; p < hi; p += LOCAL) {
            float o = depth(p), g = target_depth(p);
            if (o > 0.0 && g > 0.0) {
                float no = (o - omin) / dout, nt = (g - tmin) / dtgt;
                if (no > 0.0 && nt > 0.0) {
                    float d = log(nt) - log(no);
                    m += vec3(d, d * d, 1.0);
                }
            }
        }
        m = sum_tree(t, m);
        if (t == 0u) { pc.partials.v[w * RECORD + 6u] = m.x; pc.partials.v[w * RECORD + 7u] = m.y; pc.partials.v[w * RECORD + 8u] = m.z; }
        return;
    }
    // Stages 2 and 3: the loss from the records' moments.
    vec3 m = sum_tree(t, t < pc.groups ? vec3(field(t, 6u), field(t, 7u), field(t, 8u)) : vec3(0.0));
    float n2 = m.z;
    float mean_g = n2 > 0.0 ? m.x / n2 : 0.0;
    float loss = n2 > 0.0 ? sqrt(max(m.y / n2 - 0.5 * mean_g * mean_g, 0.0)) : 0.0;
    if (STAGE == 2u && w == 0u && t == 0u) pc.value.v[0] = loss;
    if (loss <= 1e-12) return;
    if (STAGE == 2u) {
        // Each pixel's own gradient, and the chunk's shares through the minimum and maximum.
        float to_min = 0.0, to_max = 0.0;
        for (uint p = lo + t; p < hi; p += LOCAL) {
            float o = depth(p), g = target_depth(p);
            if (o > 0.0 && g > 0.0) {
                float no = (o - omin) / dout, nt = (g - tmin) / dtgt;
                if (no > 0.0 && nt > 0.0) {
                    float d = log(nt) - log(no);
                    float gno = -((d - 0.5 * mean_g) / (loss * n2)) / no; // d loss / d no
                    pc.v_image.v[p * pc.view.stride + pc.view.offset] += pc.weight * gno / dout;
                    to_min += gno * (no - 1.0) / dout;
                    to_max -= gno * no / dout;
                }
            }
        }
        vec3 s = sum_tree(t, vec3(to_min, to_max, 0.0));
        if (t == 0u) { pc.partials.v[w * RECORD + 9u] = s.x; pc.partials.v[w * RECORD + 10u] = s.y; }
        return;
    }
    // Stage 3: the shares summed, added at the minimum's and maximum's pixels.
    vec3 s = sum_tree(t, t < pc.groups ? vec3(field(t, 9u), field(t, 10u), 0.0) : vec3(0.0));
    if (t == 0u) {
        pc.v_image.v[imin * pc.view.stride + pc.view.offset] += pc.weight * s.x;
        pc.v_image.v[imax * pc.view.stride + pc.view.offset] += pc.weight * s.y;
    }
}
