// Twice the signed area of (a, b, p): positive when p lies left of a -> b (mesh_mask_setup,
// mesh_mask).
float edge(vec2 a, vec2 b, vec2 p) {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
}
