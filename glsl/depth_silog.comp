#version 460
//! depth_silog: one workgroup takes a whole rendered depth image (camera z splatted on 0, not
//! divided by alpha) and the release's DepthLoss against its target: over the pixels valid in
//! both, each min-max normalised, the scale-invariant log error sqrt(mean g^2 - 0.5 mean(g)^2)
//! of g = log target - log render (pixels normalised to 0 drop out); it writes the value and
//! adds the gradient, through the minimum and maximum too, to the cotangent. Three strided
//! passes over the pixels with shared-memory reductions in between (a few thousand
//! iterations per invocation at 1024 x 1024).
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 1u; // one workgroup in all

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered depth at view.offset
    F32In  target;      // [H,W] f32 target depth, 0 = invalid
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf value;       // out [1] f32 the loss (unweighted)
    ImageView view;
    float weight;       // the term's weight (on the gradient only)
    uint _pad;
} pc;

shared float s_a[256];
shared float s_b[256];
shared float s_c[256];
shared float s_d[256];
shared uint s_i[256];
shared uint s_j[256];

float depth(uint p) { return pc.image.v[p * pc.view.stride + pc.view.offset]; }

void main() {
    uint t = gl_LocalInvocationID.x;
    uint px = pc.view.pixels;
    // Pass 1: minimum and maximum of both over S1 (the render's with the first index on ties).
    float omin = 3.0e38, omax = -3.0e38, tmin = 3.0e38, tmax = -3.0e38;
    uint imin = 0xffffffffu, imax = 0xffffffffu;
    for (uint p = t; p < px; p += 256u) {
        float o = depth(p), g = pc.target.v[p];
        if (o > 0.0 && g > 0.0) {
            if (o < omin) { omin = o; imin = p; }
            if (o > omax) { omax = o; imax = p; }
            tmin = min(tmin, g);
            tmax = max(tmax, g);
        }
    }
    s_a[t] = omin; s_b[t] = omax; s_c[t] = tmin; s_d[t] = tmax; s_i[t] = imin; s_j[t] = imax;
    barrier();
    for (uint s = 128u; s > 0u; s >>= 1u) {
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
    if (imin == 0xffffffffu) {
        if (t == 0u) pc.value.v[0] = 0.0;
        return;
    }
    float dout = omax - omin + 1e-4, dtgt = tmax - tmin + 1e-4;
    // Pass 2: the moments of g over S2.
    float sg = 0.0, sg2 = 0.0, cnt = 0.0;
    for (uint p = t; p < px; p += 256u) {
        float o = depth(p), g = pc.target.v[p];
        if (o > 0.0 && g > 0.0) {
            float no = (o - omin) / dout, nt = (g - tmin) / dtgt;
            if (no > 0.0 && nt > 0.0) {
                float d = log(nt) - log(no);
                sg += d; sg2 += d * d; cnt += 1.0;
            }
        }
    }
    s_a[t] = sg; s_b[t] = sg2; s_c[t] = cnt;
    barrier();
    for (uint s = 128u; s > 0u; s >>= 1u) {
        if (t < s) { s_a[t] += s_a[t + s]; s_b[t] += s_b[t + s]; s_c[t] += s_c[t + s]; }
        barrier();
    }
    float n2 = s_c[0];
    float mean_g = n2 > 0.0 ? s_a[0] / n2 : 0.0;
    float loss = n2 > 0.0 ? sqrt(max(s_b[0] / n2 - 0.5 * mean_g * mean_g, 0.0)) : 0.0;
    barrier();
    if (t == 0u) pc.value.v[0] = loss;
    if (loss <= 1e-12) return;
    // Pass 3: the gradient, each pixel's own and its share through the minimum and maximum.
    float to_min = 0.0, to_max = 0.0;
    for (uint p = t; p < px; p += 256u) {
        float o = depth(p), g = pc.target.v[p];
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
    s_a[t] = to_min; s_b[t] = to_max;
    memoryBarrierBuffer();
    barrier();
    for (uint s = 128u; s > 0u; s >>= 1u) {
        if (t < s) { s_a[t] += s_a[t + s]; s_b[t] += s_b[t + s]; }
        barrier();
    }
    if (t == 0u) {
        pc.v_image.v[imin * pc.view.stride + pc.view.offset] += pc.weight * s_a[0];
        pc.v_image.v[imax * pc.view.stride + pc.view.offset] += pc.weight * s_b[0];
    }
}
