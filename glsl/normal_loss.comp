#version 460
//! normal_loss: one invocation takes one pixel of a rendered normal image (normals splatted on
//! a background of -1, in the release's camera axes with y and z negated): where both the
//! render and the target cover the pixel, |u - w| per channel plus (1 - u . w) (the raw dot of
//! the blended normals, as the release's NormalLoss), and the gradient added to the image's
//! cotangent. One invocation takes PIXELS pixels (a workgroup's lanes take neighbouring
//! pixels) and stores one sum of their terms for the reduction (as l1_loss does).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"
#include "common/image.glsl"

layout(local_size_x = 256) in;
const uint PIXELS = 4u;              // pixels an invocation
const uint ITEMS_PER_GROUP = 1024u;  // pixels

layout(push_constant, scalar) uniform Push {
    F32In  image;       // [H,W,stride] f32 rendered, 3 channels from view.offset, background -1
    F32In  target;      // [H,W,3] f32 in [0,1]: (normal + 1) / 2 * valid, 0 = no target
    F32Buf v_image;     // [H,W,stride] f32 cotangent, accumulated
    F32Buf terms;       // out [ceil(H*W / 1024) * 256] f32 per-invocation sums of the element losses
    ImageView view;
    float grad_scale;   // term weight / (3 H W)
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (where storage loads loop over the lanes): inputs as texels.
layout(set = 0, binding = 0) uniform textureBuffer image_t;    // [H,W,stride] f32
layout(set = 0, binding = 1) uniform textureBuffer target_t;   // [H,W,3] f32
float image_at(uint at) { return texelFetch(image_t, int(at)).x; }
float target_at(uint i) { return texelFetch(target_t, int(i)).x; }
#else
float image_at(uint at) { return pc.image.v[at]; }
float target_at(uint i) { return pc.target.v[i]; }
#endif

// Pixel p's terms summed over its channels, their gradients added to the cotangent.
float pixel(uint p) {
    uint at = p * pc.view.stride + pc.view.offset;
    vec3 u = vec3(image_at(at), image_at(at + 1u), image_at(at + 2u));
    vec3 t = vec3(target_at(3u * p), target_at(3u * p + 1u), target_at(3u * p + 2u));
    // An uncovered pixel renders exactly the background (-1, i.e. 0 once mapped to [0,1]).
    bool valid = any(notEqual(u, vec3(-1.0))) && any(notEqual(t, vec3(0.0)));
    if (!valid) return 0.0;
    vec3 w = 2.0 * t - 1.0;
    float cosine = 1.0 - dot(u, w);
    float term = 0.0;
    for (uint c = 0u; c < 3u; c++) {
        term += abs(u[c] - w[c]) + cosine;
        pc.v_image.v[at + c] += pc.grad_scale * (sign(u[c] - w[c]) - 3.0 * w[c]);
    }
    return term;
}

void main() {
    uint group = flat_workgroup();
    // Workgroups past the last pixel (a dispatch split over two dimensions) write nothing; the
    // last one's lanes past it write a zero sum.
    if (group * ITEMS_PER_GROUP >= pc.view.pixels) return;
    uint first = group * ITEMS_PER_GROUP + gl_LocalInvocationID.x;
    float sum = 0.0;
    [[unroll]] for (uint q = 0u; q < PIXELS; q++) {
        uint p = first + q * 256u;
        if (p < pc.view.pixels) sum += pixel(p);
    }
    pc.terms.v[group * 256u + gl_LocalInvocationID.x] = sum;
}
