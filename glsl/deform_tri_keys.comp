#version 460
//! deform_tri_keys: one invocation keys one (Gaussian, plane) of the triplane by the cell its
//! bilinear taps start from, for the deterministic triplane gradient (`deform_bwd_triplane_gather`
//! sums each texel's Gaussians from the cells sorted by this key). The cell of taps c0 .. c0 + 1
//! in plane k is (k (R + 1) + c0.y + 1) (R + 1) + c0.x + 1 (c0 from -1 to R - 1 on each axis); a
//! Gaussian that adds nothing (dominant joint 0, or no tap inside the plane) gets the key past
//! every cell (`skip`). The value is the entry's own index, and `frs` keeps its tap fractions.
#include "common/buffers.glsl"

layout(local_size_x = 64) in;

layout(push_constant, scalar) uniform Push {
    F32In  points;      // [N,3] f32 normalised
    U32In  dominant;    // [N] u32
    U32Buf keys;        // out [3N] u32 the cell (or skip)
    U32Buf vals;        // out [3N] u32 3 i + k
    F32Buf frs;         // out [3N,2] f32 the taps' fractions
    uint n;
    uint res;
    uint skip;          // 3 (R + 1)^2
    uint _pad;
} pc;

void main() {
    uint t = flat_workgroup() * 64u + gl_LocalInvocationID.x;
    if (t >= 3u * pc.n) return;
    uint i = t / 3u, k = t % 3u, R = pc.res;
    vec3 p = vec3(pc.points.v[3u * i], pc.points.v[3u * i + 1u], pc.points.v[3u * i + 2u]);
    // The same taps as deform_bwd_triplane (and deform_sample).
    vec2 uv = k == 0u ? p.xy : (k == 1u ? p.xz : p.yz);
    vec2 ij = ((uv + 1.0) * float(R) - 1.0) * 0.5;
    vec2 f0 = floor(ij), fr = ij - f0;
    // Compared as floats first: a point far outside (or not a number) never becomes an int.
    bool inside = all(greaterThanEqual(f0, vec2(-1.0))) && all(lessThanEqual(f0, vec2(float(R) - 1.0)));
    uint key = pc.skip;
    if (inside && pc.dominant.v[i] != 0u) {
        ivec2 c0 = ivec2(f0);
        key = (k * (R + 1u) + uint(c0.y + 1)) * (R + 1u) + uint(c0.x + 1);
    }
    pc.keys.v[t] = key;
    pc.vals.v[t] = t;
    pc.frs.v[2u * t] = fr.x;
    pc.frs.v[2u * t + 1u] = fr.y;
}
