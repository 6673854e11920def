// Projection of one isotropic Gaussian (conventions.md, "Projection" and "Extent and tiles").
// `persona_kernels::cpu::project` is its f64 twin, line for line.

struct Splat {
    bool visible;
    vec2 uv;        // pixel coordinates of the centre
    vec3 conic;     // inverse of the filtered 2D covariance: xx, xy, yy
    float opacity;  // opacity after the 3D filter and 2D compensation
    float z;        // camera depth
    float cull_q;   // 2 ln(255 o): the conic's quadratic form within which a pixel blends it
    uvec4 rect;     // tile box, end exclusive
};

Splat project_splat(Frame f, vec3 mean, float sigma, float opacity) {
    Splat s;
    s.visible = false;
    s.uv = vec2(0.0); s.conic = vec3(0.0); s.opacity = 0.0; s.z = 0.0; s.cull_q = 0.0; s.rect = uvec4(0u);

    vec3 p = vec3(
        f.rot[0] * mean.x + f.rot[1] * mean.y + f.rot[2] * mean.z + f.trans[0],
        f.rot[3] * mean.x + f.rot[4] * mean.y + f.rot[5] * mean.z + f.trans[1],
        f.rot[6] * mean.x + f.rot[7] * mean.y + f.rot[8] * mean.z + f.trans[2]);
    if (!(p.z > f.near)) return s;

    // 3D filter: variance added in world space, opacity scaled to keep the integral.
    float var = sigma * sigma;
    float o = opacity;
    if (f.filter3d > 0.0) {
        float v3 = var + f.filter3d;
        o *= pow(var / v3, 1.5);
        var = v3;
    }

    // The Jacobian is evaluated at a centre clamped to 1.3x the field of view (3DGS).
    float W = float(f.width), H = float(f.height);
    float lim_xn = f.cx / f.fx + 0.3 * W / (2.0 * f.fx);
    float lim_xp = (W - f.cx) / f.fx + 0.3 * W / (2.0 * f.fx);
    float lim_yn = f.cy / f.fy + 0.3 * H / (2.0 * f.fy);
    float lim_yp = (H - f.cy) / f.fy + 0.3 * H / (2.0 * f.fy);
    float rz = 1.0 / p.z;
    float tx = p.z * clamp(p.x * rz, -lim_xn, lim_xp);
    float ty = p.z * clamp(p.y * rz, -lim_yn, lim_yp);
    float j00 = f.fx * rz, j02 = -f.fx * tx * rz * rz;
    float j11 = f.fy * rz, j12 = -f.fy * ty * rz * rz;

    // S = J (var I) J^T: isotropic, so the camera rotation drops out.
    float sxx = var * (j00 * j00 + j02 * j02);
    float sxy = var * (j02 * j12);
    float syy = var * (j11 * j11 + j12 * j12);
    float det = sxx * syy - sxy * sxy;
    float fxx = sxx + f.filter2d, fyy = syy + f.filter2d;
    float det_f = fxx * fyy - sxy * sxy;
    if (!(det_f > 0.0)) return s;
    if (f.compensation != 0u) o *= sqrt(max(0.0, det / det_f));
    if (!(o * 255.0 > 1.0)) return s;

    // Tight box of the alpha >= 1/255 ellipse; a pixel counts when its centre is inside.
    float k = sqrt(2.0 * log(255.0 * o));
    float ex = k * sqrt(fxx), ey = k * sqrt(fyy);
    vec2 uv = vec2(f.fx * p.x * rz + f.cx, f.fy * p.y * rz + f.cy);
    // A hundredth of a pixel of slack: float rounding must never drop a contributing pixel.
    const float slack = 0.01;
    float x0 = ceil(uv.x - ex - 0.5 - slack), x1 = floor(uv.x + ex - 0.5 + slack);
    float y0 = ceil(uv.y - ey - 0.5 - slack), y1 = floor(uv.y + ey - 0.5 + slack);
    x0 = max(x0, 0.0); y0 = max(y0, 0.0);
    x1 = min(x1, W - 1.0); y1 = min(y1, H - 1.0);
    if (!(x0 <= x1) || !(y0 <= y1)) return s;

    s.visible = true;
    s.uv = uv;
    s.conic = vec3(fyy, -sxy, fxx) / det_f;
    s.opacity = o;
    s.z = p.z;
    // What the CPU rasterizers cull by (common/splat_box.glsl): the ellipse's bound, so that
    // their tests need no logarithm per entry.
    s.cull_q = k * k;
    s.rect = uvec4(uint(x0) / TILE, uint(y0) / TILE, uint(x1) / TILE + 1u, uint(y1) / TILE + 1u);
    return s;
}
