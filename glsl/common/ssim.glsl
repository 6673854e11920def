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
