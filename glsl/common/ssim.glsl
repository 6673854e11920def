// SSIM's pieces shared by its kernels (3DGS's SSIM: 11x11 Gaussian window, sigma 1.5,
// normalised, zero padded; C1 = 0.01^2, C2 = 0.03^2). CPU twin: cpu::loss::ssim_weighted.

// The separable half of the window.
const float SSIM_WINDOW[11] = float[](1.028380084e-03, 7.598758135e-03, 3.600077213e-02, 1.093606895e-01,
    2.130055377e-01, 2.660117249e-01, 2.130055377e-01, 1.093606895e-01, 3.600077213e-02,
    7.598758135e-03, 1.028380084e-03);
const float SSIM_C1 = 0.0001;
const float SSIM_C2 = 0.0009;

// One element's map value and the map's partial derivatives with respect to the blurred x
// (total), x^2 and x y, from its blurred statistics; with a weight w (the photo's seams) the
// map is 1 - w (1 - SSIM) and the partials are scaled by w.
struct SsimOut {
    float map, partial[3];
};

SsimOut ssim_element(float ux, float uy, float exx, float eyy, float exy, float w, bool weighted) {
    float sxx = exx - ux * ux;
    float syy = eyy - uy * uy;
    float sxy = exy - ux * uy;
    float A = 2.0 * ux * uy + SSIM_C1, B = 2.0 * sxy + SSIM_C2;
    float Cd = ux * ux + uy * uy + SSIM_C1, D = sxx + syy + SSIM_C2;
    float m = A * B / (Cd * D);
    float dm_dux = 2.0 * uy * B / (Cd * D) - m * 2.0 * ux / Cd;
    float dm_dsxx = -m / D;
    float dm_dsxy = 2.0 * A / (Cd * D);
    SsimOut r;
    r.map = weighted ? 1.0 - w + w * m : m;
    r.partial[0] = w * (dm_dux - 2.0 * ux * dm_dsxx - uy * dm_dsxy);
    r.partial[1] = w * dm_dsxx;
    r.partial[2] = w * dm_dsxy;
    return r;
}

// What invocation i of ssim_map_y or ssim_grad_y takes: a run of `run` rows of channel k in
// c.cols neighbouring columns from col: four with `quad` (the kernels' QUAD, W a multiple of
// 4), else two where W is even (every pixel pair's index is then even), else one; col1 is
// col + 1, or col again for one column; r is the run's index. False past the last invocation.
// Neighbouring invocations take neighbouring columns (the same rows of memory).
struct SsimColumns {
    uint k, col, col1, cols, r;
};

bool ssim_columns(uint i, uint W, uint H, uint K, uint run, bool quad, out SsimColumns c) {
    c.cols = quad ? 4u : ((W & 1u) == 0u ? 2u : 1u);
    uint lines = W / c.cols, runs = (H + run - 1u) / run;
    uint rest = i % (lines * runs);
    c.k = i / (lines * runs);
    c.col = (rest % lines) * c.cols;
    c.col1 = min(c.col + 1u, W - 1u);
    c.r = rest / lines;
    return i < K * lines * runs;
}

// Row `first + t` of the y window into v[q][t][0] and v[q][t][1]: planes q < PLANES of the
// [PLANES,H,W] block at `base` (plane stride P), columns c.col and c.col1, read by LOAD,
// zero outside the image.
#define SSIM_LOAD_ROW(v, t, PLANES, LOAD, base, first, c, W, H, P) { \
        int at_ = (first) + int(t); \
        bool in_ = at_ >= 0 && at_ < int(H); \
        uint row_ = (base) + uint(clamp(at_, 0, int(H) - 1)) * (W); \
        [[unroll]] for (uint q_ = 0u; q_ < (PLANES); q_++) { \
            float a_ = LOAD(row_ + q_ * (P) + (c).col), b_ = LOAD(row_ + q_ * (P) + (c).col1); \
            v[q_][t][0] = in_ ? a_ : 0.0; \
            v[q_][t][1] = in_ ? b_ : 0.0; \
        } \
    }

// SSIM_LOAD_ROW for four columns c.col .. c.col + 3, one vec4 by LOAD4 (the columns' texel:
// every row and plane starts on a multiple of 4 where W is one), into v[q][t][j] for j < N
// (the includer's columns an invocation, so that the macro compiles where a spec constant
// leaves it unused).
#define SSIM_LOAD_ROW4(v, t, PLANES, LOAD4, base, first, c, W, H, P, N) { \
        int at_ = (first) + int(t); \
        bool in_ = at_ >= 0 && at_ < int(H); \
        uint row_ = (base) + uint(clamp(at_, 0, int(H) - 1)) * (W); \
        [[unroll]] for (uint q_ = 0u; q_ < (PLANES); q_++) { \
            vec4 a_ = LOAD4(row_ + q_ * (P) + (c).col); \
            [[unroll]] for (uint j_ = 0u; j_ < (N); j_++) v[q_][t][j_] = in_ ? a_[j_] : 0.0; \
        } \
    }
