// One Gaussian's features from the texel view `feat_t` (the rasterizers' CPU layouts), as the
// host bound it (`Texels::features`, FEAT_TEXEL floats a texel): vec4 texels where CHANNELS is
// a multiple of four, one vec3 texel for three channels where the device has them (a quarter
// or a third of the fetches; a float texel fetch is a gather, slow on some CPUs), else floats.
// The including kernel declares `feat_t`, CHANNELS and the specialisation constant FEAT_TEXEL.
void fetch_features(uint g, out float feat[CHANNELS]) {
    if (FEAT_TEXEL == 4u) {
        [[unroll]] for (uint q = 0u; q < CHANNELS / 4u; q++) {
            vec4 v = texelFetch(feat_t, int(g * (CHANNELS / 4u) + q));
            [[unroll]] for (uint k = 0u; k < 4u; k++) feat[4u * q + k] = v[k];
        }
    } else if (FEAT_TEXEL == 3u) {
        vec4 v = texelFetch(feat_t, int(g));
        [[unroll]] for (uint k = 0u; k < min(CHANNELS, 3u); k++) feat[k] = v[k];
    } else {
        [[unroll]] for (uint c = 0u; c < CHANNELS; c++) feat[c] = texelFetch(feat_t, int(g * CHANNELS + c)).x;
    }
}

// The first float of Gaussian g's features: a load that brings the cache line of its first
// features (all of them at three channels, and at sixteen in a 64-byte-aligned buffer) in
// ahead of fetch_features. Hand the value to keep_loaded.
float feature_line(uint g) {
    uint texels = FEAT_TEXEL == 3u ? 1u : CHANNELS / FEAT_TEXEL;
    return texelFetch(feat_t, int(g * texels)).x;
}

// `m`, with `loaded` kept alive: a load whose value goes nowhere is removed by the compiler,
// and a load the kernel waits for at once gains nothing, so the value is ORed into a mask
// after a z workgroup index that is always 0 (the rasterizers' dispatches are two-dimensional):
// the same mask, for one AND and one OR.
uint keep_loaded(uint m, float loaded) {
    return m | (floatBitsToUint(loaded) & gl_WorkGroupID.z);
}
