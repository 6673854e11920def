// One pixel's part of a list entry's gradient, walking back to front (rasterize_bwd and
// rasterize_bwd_blocks). The includer defines PIX (pixels an invocation holds), CHANNELS,
// GEOMETRY_CHANNELS, COTANGENT_CHANNELS and DEPTH_COTANGENT; PIXEL_GRAD_ATOMICS where the sums go to `pc.v_splat` by float atomics
// (add_parts); and PIXEL_GRAD_SKIP where a pixel that did not blend the entry should leave by
// a branch (a GPU) instead of through selects (a CPU device: llvmpipe runs a divergent branch
// with its lanes masked, every assignment in it a load, blend and store of spilled state).

// Included after the push constants (pixel_state reads the forward's images and the
// cotangents from them).

// Floats per splat gradient: uv (2), conic (3), opacity, z, one unused, then the features, the
// row padded to a multiple of 4 with zeros (`splat_grad_stride`, which sizes `v_splat`).
const uint GRAD = (11u + CHANNELS) / 4u * 4u;

// Per pixel of this invocation: its state, indexed only by unrolled loops so that it stays in
// registers (indexed by a loop variable it would live in scratch memory).
// `behind_g` is what lies behind the walk's position, weighted by the pixel's cotangents and
// summed over the geometry channels: sum_c g_c behind_c. The alpha gradient needs the
// channels' behind values only in that sum, and each cotangent is fixed for the pixel, so one
// float carries what PIX * GEOMETRY_CHANNELS did (the CPU twin keeps them per channel).
// `g_alpha_t` is the alpha image's cotangent times the final transmittance (the alpha term
// needs only their product: one float fewer a pixel of state that spills on a CPU device).
float T[PIX], g_alpha_t[PIX], g_depth[PIX], behind_z[PIX], behind_g[PIX];
float g_feat[PIX * CHANNELS];
uint my_last[PIX];
// One entry's gradient summed over this invocation's pixels.
float part[8];          // uv, conic, opacity, z, unused
float part_f[CHANNELS];

// The terms of list entry `pos` (splat `a`, `b`, features `feat`) at this invocation's pixel
// k, whose centre is `centre`, added to `part` and `part_f`; the pixel's transmittance and
// what lies behind the entry are stepped past it.
void pixel_grad(uint k, vec2 centre, uint pos, vec4 a, vec4 b, float feat[CHANNELS]) {
#ifdef PIXEL_GRAD_SKIP
    if (pos >= my_last[k]) return;
#endif
    vec2 d = a.xy - centre;
    float power = -0.5 * (a.z * d.x * d.x + b.x * d.y * d.y) - a.w * d.x * d.y;
    // Clamped: no pixel below e^-12 is blended (alpha < 1/255 for any opacity), and lanes
    // masked off still compute, so an underflowing exp() would make denormals (microcode
    // assists on x86 CPUs where the driver keeps them; benches/README, session 8).
    float G = exp(clamp(power, -12.0, 0.0));
    float raw = b.y * G;
    float alpha = min(0.99, raw);
    bool use = pos < my_last[k] && power <= 0.0 && alpha >= 1.0 / 255.0;
#ifdef PIXEL_GRAD_SKIP
    if (!use) return;
#endif
    float ra = use ? 1.0 / (1.0 - alpha) : 1.0;
    T[k] = use ? T[k] * ra : T[k];
    float w = alpha * T[k];
    // sum_c g_c f_c over the geometry channels. (An `if`, not a `continue`: Mesa 25 left a
    // loop with a `continue` rolled, the per-pixel state then in scratch memory, 2.6x slower.)
    float g_dot_f = 0.0;
    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) {
        if (c < COTANGENT_CHANNELS) {
            float gc = g_feat[k * CHANNELS + c];
            part_f[c] = use ? part_f[c] + w * gc : part_f[c];
            if (c < GEOMETRY_CHANNELS) g_dot_f += gc * feat[c];
        }
    }
    float v_alpha = T[k] * g_dot_f - behind_g[k] * ra;
    behind_g[k] = use ? behind_g[k] + w * g_dot_f : behind_g[k];
    v_alpha += g_alpha_t[k] * ra;
    if (DEPTH_COTANGENT) {
        v_alpha += g_depth[k] * (T[k] * b.z - behind_z[k] * ra);
        part[6] = use ? part[6] + w * g_depth[k] : part[6];
        behind_z[k] = use ? behind_z[k] + w * b.z : behind_z[k];
    }
    bool geo = use && raw < 0.99;
    float v_power = v_alpha * b.y * G;
    part[5] = geo ? part[5] + v_alpha * G : part[5];
    part[2] = geo ? part[2] + v_power * -0.5 * d.x * d.x : part[2];
    part[3] = geo ? part[3] + v_power * -d.x * d.y : part[3];
    part[4] = geo ? part[4] + v_power * -0.5 * d.y * d.y : part[4];
    part[0] = geo ? part[0] + v_power * -(a.z * d.x + a.w * d.y) : part[0];
    part[1] = geo ? part[1] + v_power * -(b.x * d.y + a.w * d.x) : part[1];
}

// The state of this invocation's pixel k at image index p (`inside` the image or not) before
// the walk: the forward's final transmittance, its count of entries, the cotangents, and what
// lies behind every splat: the background seen through them all.
void pixel_state(uint k, uint p, bool inside, Frame f) {
    float t_final = inside ? pc.transmittance.v[p] : 1.0;
    T[k] = t_final;
    my_last[k] = inside ? pc.last.v[p] : 0u;
    g_alpha_t[k] = (inside ? pc.v_out_alpha.v[p] : 0.0) * t_final;
    g_depth[k] = DEPTH_COTANGENT && inside ? pc.v_out_depth.v[p] : 0.0;
    behind_z[k] = 0.0;
    float g_dot_bg = 0.0;
    [[unroll]] for (uint c = 0u; c < CHANNELS; c++) {
        g_feat[k * CHANNELS + c] = inside && c < COTANGENT_CHANNELS ? pc.v_out_features.v[p * CHANNELS + c] : 0.0;
        if (c < GEOMETRY_CHANNELS) {
            float bg = inside && uint64_t(pc.background) != 0ul ? pc.background.v[p * CHANNELS + c] : f.background[c];
            g_dot_bg += g_feat[k * CHANNELS + c] * bg;
        }
    }
    behind_g[k] = t_final * g_dot_bg;
}

#ifdef PIXEL_GRAD_ATOMICS
// The subgroup's sums of one entry's gradient (splat `g`) added to `pc.v_splat` by `leader`,
// one float atomic per value. Summed four values at a time (vec4 subgroupAdd).
void add_parts(uint g, bool leader) {
    const uint NV = 8u + COTANGENT_CHANNELS;
    const uint NQ = (NV + 3u) / 4u;
    [[unroll]] for (uint q = 0u; q < NQ; q++) {
        vec4 v;
        [[unroll]] for (uint e = 0u; e < 4u; e++) {
            uint k = 4u * q + e;
            v[e] = k < 8u ? part[min(k, 7u)] : (k < NV ? part_f[min(k - 8u, CHANNELS - 1u)] : 0.0);
        }
        vec4 s = subgroupAdd(v);
        [[unroll]] for (uint e = 0u; e < 4u; e++) {
            uint k = 4u * q + e;
            if (k != 7u && k < NV && leader && s[e] != 0.0) atomic_add_f32(pc.v_splat, g * GRAD + k, s[e]);
        }
    }
}

#endif
