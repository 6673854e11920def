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
