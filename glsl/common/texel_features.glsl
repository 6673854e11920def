// One Gaussian's features from the texel view `feat_t` (the rasterizers' CPU layouts): vec4
// texels where CHANNELS is a multiple of four (a quarter of the fetches, each a gather and, on
// Mesa 25, a call), else floats. The including kernel declares `feat_t` and CHANNELS.
void fetch_features(uint g, out float feat[CHANNELS]) {
    if (CHANNELS % 4u == 0u) {
        [[unroll]] for (uint q = 0u; q < CHANNELS / 4u; q++) {
            vec4 v = texelFetch(feat_t, int(g * (CHANNELS / 4u) + q));
            [[unroll]] for (uint k = 0u; k < 4u; k++) feat[4u * q + k] = v[k];
        }
    } else {
        [[unroll]] for (uint c = 0u; c < CHANNELS; c++) feat[c] = texelFetch(feat_t, int(g * CHANNELS + c)).x;
    }
}
