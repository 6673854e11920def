#version 460
//! write_image: one invocation writes one pixel of a rendered frame into a host's storage image:
//! RGB from the first three feature channels (one channel: grey) and alpha (1 - transmittance).
//! The default build writes rgba8 (unorm, clamped); the `write_image_rgba16f` variant rgba16f.
#include "common/buffers.glsl"

layout(local_size_x = 16, local_size_y = 16) in;

#ifdef RGBA16F
layout(set = 0, binding = 0, rgba16f) uniform writeonly image2D target;
#else
layout(set = 0, binding = 0, rgba8) uniform writeonly image2D target;
#endif

layout(push_constant, scalar) uniform Push {
    F32In  features;   // [H,W,C] f32 rendered
    F32In  alpha;      // [H,W] f32
    uint width;
    uint height;
    uint channels;
    uint _pad;
} pc;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) return;
    uint i = p.y * pc.width + p.x;
    uint c = pc.channels;
    float r = pc.features.v[i * c];
    vec3 rgb = c >= 3u ? vec3(r, pc.features.v[i * c + 1u], pc.features.v[i * c + 2u]) : vec3(r);
    imageStore(target, ivec2(p), vec4(clamp(rgb, 0.0, 1.0), clamp(pc.alpha.v[i], 0.0, 1.0)));
}
