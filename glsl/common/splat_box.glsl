// Whether a splat can reach a box of pixel centres (the CPU rasterizers' culling, forward and
// backward alike, so that the backward walks every entry the forward blended).

// The bounding box of the pixel centres of this invocation's subgroup, each invocation
// holding the column of `rows` pixels from (px, py0): the same for every lane whatever lanes
// the driver groups.
void subgroup_box(uint px, uint py0, uint rows, out vec2 lo, out vec2 hi) {
    lo = subgroupMin(vec2(float(px), float(py0))) + 0.5;
    hi = subgroupMax(vec2(float(px), float(py0 + rows - 1u))) + 0.5;
}

// The conic's quadratic form q = A dx^2 + 2 B dx dy + C dy^2 at its smallest on one edge of the
// box, the edge where dx is fixed and dy runs over [dy_lo, dy_hi] (swap the roles for the
// other edges), less a bound on its rounding error so that the test stays conservative.
float edge_q(float dx, float dy_lo, float dy_hi, float A, float B, float C) {
    float dy = clamp(-B * dx / C, dy_lo, dy_hi);
    float ax = A * dx * dx, bxy = 2.0 * B * dx * dy, cy = C * dy * dy;
    return ax + bxy + cy - 1e-5 * (ax + abs(bxy) + cy);
}

// Splat (a, b) as project_fwd writes it: a = (u, v, conic_xx, conic_xy), b = (conic_yy,
// opacity, z, cull_q). A pixel blends it when o exp(-q / 2) >= 1/255, that is q <= 2 ln(255 o)
// = cull_q.
// q is convex: over the box it is smallest at its point nearest in q, which lies on the
// segment through the box at x = clamp(u) or on the one at y = clamp(v) (on an edge facing the
// centre, or through the centre when it is inside; each segment lies in the box, so neither
// undercuts the box's minimum). Exact where the square around the tight box (the splat's
// extent, what it culled by before) also counted the box's corners: 7% more evaluations.
bool splat_reaches_box(vec4 a, vec4 b, vec2 lo, vec2 hi) {
    float A = a.z, B = a.w, C = b.x;
    vec2 dlo = lo - a.xy, dhi = hi - a.xy;
    vec2 dn = clamp(vec2(0.0), dlo, dhi);   // the nearest edge (or the centre) on each axis
    float q = min(edge_q(dn.x, dlo.y, dhi.y, A, B, C), edge_q(dn.y, dlo.x, dhi.x, C, B, A));
    // A small absolute slack on top: the pixels' own test rounds too.
    return b.y > 0.0 && q <= b.w + 1e-3;
}
