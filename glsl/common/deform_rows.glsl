// The feature-major rows of deform_norm and deform_norm_bwd: feature f of an invocation's MR
// adjacent items (item m in component m) of an f32 array [H, count] at address a, loaded and
// stored as one float (MR 1), one 64-bit pair (PAIRS) or, with QUADS (count a multiple of 4),
// two pairs, or in the `_texels` variant one vec4 texel fetch (a texel fetch costs about the
// same whatever its width on lavapipe 22.3, so four Gaussians' feature for one: deform_norm_bwd
// 0.3-0.4 of its time). The includer declares PAIRS, QUADS, MR and a push block `pc` with
// `texels`, `count` and `h_pose`, and defines TEXELS for its `_texels` variant.
#ifdef TEXELS
// The arrays the kernel reads are inside one buffer, bound as texels (the `_texels` variant, a
// CPU device's layout): on lavapipe 22.3 a texel fetch of eight lanes is one gather, a storage
// load a loop over the lanes.
layout(set = 0, binding = 1) uniform textureBuffer rows_t;
// The first layer's pose half as vec4 texels too (FIRST: a storage load per lane and float
// cost 15 ms of each of deform_norm and deform_norm_bwd in the 152k backward on 22.3.6).
layout(set = 0, binding = 2) uniform textureBuffer h_pose_t;   // [22, H / 4] vec4
vec4 h_pose4(uint a) { return texelFetch(h_pose_t, int(a / 4u)); }
vec4 load_f(uint64_t a, uint f, uint b) {
    uint at = uint(a - pc.texels) / 4u + f * pc.count + b;
    if (QUADS == 1u) return texelFetch(rows_t, int(at / 4u));
    return vec4(texelFetch(rows_t, int(at)).x, PAIRS == 1u ? texelFetch(rows_t, int(at) + 1).x : 0.0, 0.0, 0.0);
}
#else
vec4 h_pose4(uint a) { return vec4(pc.h_pose.v[a], pc.h_pose.v[a + 1u], pc.h_pose.v[a + 2u], pc.h_pose.v[a + 3u]); }
vec4 load_f(uint64_t a, uint f, uint b) {
    uint at = f * pc.count + b;
    if (QUADS == 1u) return vec4(load_pair(a, at), load_pair(a, at + 2u));
    return PAIRS == 1u ? vec4(load_pair(a, at), 0.0, 0.0) : vec4(F32In(a).v[at], 0.0, 0.0, 0.0);
}
#endif
void store_f(uint64_t a, uint f, uint b, vec4 v) {
    uint at = f * pc.count + b;
    if (QUADS == 1u) {
        store_pair(a, at, v.xy);
        store_pair(a, at + 2u, v.zw);
    } else if (PAIRS == 1u) {
        store_pair(a, at, v.xy);
    } else {
        F32Buf(a).v[at] = v.x;
    }
}
// Component m of `v` for item m (the items' values of one feature, as load_f gives them).
vec4 items4(float v[MR]) {
    vec4 r = vec4(0.0);
    [[unroll]] for (uint m = 0u; m < MR; m++) r[m] = v[m];
    return r;
}
