#version 460
//! pack_features: one invocation writes one Gaussian's sixteen splatted features for the
//! training render: its colour (sigmoid of the colour logits), its camera-space surface normal
//! with y and z negated (the release's normal maps), its segmentation colour (sigmoid of the
//! segmentation logits), its camera-space depth z, its auxiliary colour (sigmoid of the
//! `rgb_aux` logits) and its canonical position as a colour (the release's seam map:
//! ((x - centre) / half_extent + 1) / 2 per axis, x the template point plus its offset).
//! The sixteen are stored as eight 64-bit pairs (llvmpipe 22.3 stores per lane and
//! component); the `_texels` variant reads the inputs as texels.
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;

layout(push_constant, scalar) uniform Push {
    F32In  color_logits;  // [N,3] f32
    F32In  seg_logits;    // [N,3] f32
    F32In  aux_logits;    // [N,3] f32
    F32In  normals;       // [N,3] f32 unit normals, camera space
    F32In  means;         // [N,3] f32 posed means, camera space
    F32In  canonical;     // [N,3] f32 template points
    F32In  offsets;       // [N,3] f32 their canonical offsets
    F32Buf features;      // out [N,16] f32
    float centre[3];      // the seam map's origin (the template's mean)
    float inv_half_extent;
    uint n;
    uint _pad;
} pc;

// TEXELS: floats per texel of the [N,3] inputs, 3 (one R32G32B32 texel a Gaussian, where the
// device has them) or 1.
layout(constant_id = 0) const uint IN_TEXEL = 1u;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): the [N,3] inputs as texels.
layout(set = 0, binding = 0) uniform textureBuffer color_t;      // [N,3] f32
layout(set = 0, binding = 1) uniform textureBuffer seg_t;        // [N,3] f32
layout(set = 0, binding = 2) uniform textureBuffer aux_t;        // [N,3] f32
layout(set = 0, binding = 3) uniform textureBuffer normals_t;    // [N,3] f32
layout(set = 0, binding = 4) uniform textureBuffer means_t;      // [N,3] f32
layout(set = 0, binding = 5) uniform textureBuffer canonical_t;  // [N,3] f32
layout(set = 0, binding = 6) uniform textureBuffer offsets_t;    // [N,3] f32
#define FETCH3(t, i) (IN_TEXEL == 3u ? texelFetch(t, int(i)).xyz : vec3(texelFetch(t, int(3u * (i))).x, texelFetch(t, int(3u * (i) + 1u)).x, texelFetch(t, int(3u * (i) + 2u)).x))
vec3 color_logits(uint i) { return FETCH3(color_t, i); }
vec3 seg_logits(uint i) { return FETCH3(seg_t, i); }
vec3 aux_logits(uint i) { return FETCH3(aux_t, i); }
vec3 normal(uint i) { return FETCH3(normals_t, i); }
float mean_z(uint i) { return IN_TEXEL == 3u ? texelFetch(means_t, int(i)).z : texelFetch(means_t, int(3u * i + 2u)).x; }
vec3 canonical(uint i) { return FETCH3(canonical_t, i); }
vec3 offset(uint i) { return FETCH3(offsets_t, i); }
#else
vec3 load3(F32In b, uint i) { return vec3(b.v[3u * i], b.v[3u * i + 1u], b.v[3u * i + 2u]); }
vec3 color_logits(uint i) { return load3(pc.color_logits, i); }
vec3 seg_logits(uint i) { return load3(pc.seg_logits, i); }
vec3 aux_logits(uint i) { return load3(pc.aux_logits, i); }
vec3 normal(uint i) { return load3(pc.normals, i); }
float mean_z(uint i) { return pc.means.v[3u * i + 2u]; }
vec3 canonical(uint i) { return load3(pc.canonical, i); }
vec3 offset(uint i) { return load3(pc.offsets, i); }
#endif

vec3 sigmoid(vec3 x) { return 1.0 / (1.0 + exp(-x)); }

void main() {
    uint i = flat_workgroup() * 256u + gl_LocalInvocationID.x;
    if (i >= pc.n) return;
    vec3 col = sigmoid(color_logits(i));
    vec3 nrm = normal(i) * vec3(1.0, -1.0, -1.0);
    vec3 seg = sigmoid(seg_logits(i));
    vec3 aux = sigmoid(aux_logits(i));
    vec3 centre = vec3(pc.centre[0], pc.centre[1], pc.centre[2]);
    vec3 seam = ((canonical(i) + offset(i) - centre) * pc.inv_half_extent + 1.0) * 0.5;
    float z = mean_z(i);
    // Channels 0-2 colour, 3-5 normal, 6-8 segmentation, 9 depth, 10-12 auxiliary colour,
    // 13-15 seam map; 16 i is even.
    uint64_t a = uint64_t(pc.features);
    uint f = 16u * i;
    store_pair(a, f, col.xy);
    store_pair(a, f + 2u, vec2(col.z, nrm.x));
    store_pair(a, f + 4u, nrm.yz);
    store_pair(a, f + 6u, seg.xy);
    store_pair(a, f + 8u, vec2(seg.z, z));
    store_pair(a, f + 10u, aux.xy);
    store_pair(a, f + 12u, vec2(aux.z, seam.x));
    store_pair(a, f + 14u, seam.yz);
}
