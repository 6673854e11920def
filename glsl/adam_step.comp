#version 460
//! adam_step: one invocation updates two neighbouring parameters with Adam (bias-corrected
//! moments), their values stored in pairs where both move; with QUADS (n a multiple of 4) four,
//! each input one vec4 texel in the `_texels` variant (a texel fetch costs about the same
//! whatever its width on lavapipe 22.3: a quarter of the fetches). A
//! non-finite gradient leaves its parameter and moments untouched and is counted, so NaN never
//! spreads into the parameters and the host can name the tensor after the step. With a guard,
//! nothing moves when the guard's flag is set (a frame whose intersections overflowed: the
//! step is redone with grown buffers, from the same parameters); a step over several renders
//! folds their flags into one guard first (`guard_or`).
#extension GL_EXT_control_flow_attributes : require
#extension GL_EXT_samplerless_texture_functions : require
#include "common/buffers.glsl"

layout(local_size_x = 256) in;
const uint ITEMS_PER_GROUP = 512u;   // parameters, two an invocation (pairs of them with QUADS)
layout(constant_id = 0) const uint QUADS = 0u;

layout(push_constant, scalar) uniform Push {
    F32Buf param;     // [n] f32, updated in place
    F32In  grad;      // [n] f32
    F32Buf m;         // [n] f32 first moment
    F32Buf v;         // [n] f32 second moment
    U32Buf bad;       // [1] u32 count of non-finite gradients, accumulated
    U32In  guard;     // [8] u32 a sort's state (overflowed at 6), or 0 for none
    uint n;
    float lr;
    float beta1;
    float beta2;
    float eps;
    float bias1;      // 1 - beta1^t
    float bias2;      // 1 - beta2^t
    uint _pad;
} pc;

#ifdef TEXELS
// The `_texels` variant (a CPU device's layout on a driver that loops over the lanes for
// storage loads): the four inputs read as texels, one gather each for eight lanes. Each
// invocation reads its own parameter and moments before it writes them, and no other
// invocation touches them, so reading through the texel views is ordered by the data.
layout(set = 0, binding = 0) uniform textureBuffer param_t;  // [n] f32
layout(set = 0, binding = 1) uniform textureBuffer grad_t;   // [n] f32
layout(set = 0, binding = 2) uniform textureBuffer m_t;      // [n] f32
layout(set = 0, binding = 3) uniform textureBuffer v_t;      // [n] f32
float param_at(uint i) { return texelFetch(param_t, int(i)).x; }
float grad_at(uint i) { return texelFetch(grad_t, int(i)).x; }
float m_at(uint i) { return texelFetch(m_t, int(i)).x; }
float v_at(uint i) { return texelFetch(v_t, int(i)).x; }
// With QUADS the views hold vec4s: parameters i .. i + 3 (i a multiple of 4).
vec4 param4_at(uint i) { return texelFetch(param_t, int(i / 4u)); }
vec4 grad4_at(uint i) { return texelFetch(grad_t, int(i / 4u)); }
vec4 m4_at(uint i) { return texelFetch(m_t, int(i / 4u)); }
vec4 v4_at(uint i) { return texelFetch(v_t, int(i / 4u)); }
#else
float param_at(uint i) { return pc.param.v[i]; }
float grad_at(uint i) { return pc.grad.v[i]; }
float m_at(uint i) { return pc.m.v[i]; }
float v_at(uint i) { return pc.v.v[i]; }
vec4 param4_at(uint i) { return vec4(param_at(i), param_at(i + 1u), param_at(i + 2u), param_at(i + 3u)); }
vec4 grad4_at(uint i) { return vec4(grad_at(i), grad_at(i + 1u), grad_at(i + 2u), grad_at(i + 3u)); }
vec4 m4_at(uint i) { return vec4(m_at(i), m_at(i + 1u), m_at(i + 2u), m_at(i + 3u)); }
vec4 v4_at(uint i) { return vec4(v_at(i), v_at(i + 1u), v_at(i + 2u), v_at(i + 3u)); }
#endif

// The new moments and value of a parameter of gradient g, moments m0, v0 and value p0, or
// false where its gradient is not finite (then counted, and nothing of it moves).
bool update_from(float g, float m0, float v0, float p0, out float m, out float v, out float p) {
    if (isnan(g) || isinf(g)) {
        atomicAdd(pc.bad.v[0], 1u);
        return false;
    }
    m = pc.beta1 * m0 + (1.0 - pc.beta1) * g;
    v = pc.beta2 * v0 + (1.0 - pc.beta2) * g * g;
    p = p0 - pc.lr * (m / pc.bias1) / (sqrt(v / pc.bias2) + pc.eps);
    return true;
}

// update_from for parameter i.
bool update(uint i, out float m, out float v, out float p) {
    return update_from(grad_at(i), m_at(i), v_at(i), param_at(i), m, v, p);
}

void store(uint i, float m, float v, float p) {
    pc.m.v[i] = m;
    pc.v.v[i] = v;
    pc.param.v[i] = p;
}

// Two neighbouring parameters' new values (component 0 parameter i, 1 parameter i + 1), each
// stored where it moved: in pairs where both did (each buffer's two values one 64-bit store;
// llvmpipe 22.3 stores per lane and component).
void store_two(uint i, bool ok0, bool ok1, vec2 m, vec2 v, vec2 p) {
    if (ok0 && ok1) {
        store_pair(uint64_t(pc.m), i, m);
        store_pair(uint64_t(pc.v), i, v);
        store_pair(uint64_t(pc.param), i, p);
        return;
    }
    if (ok0) store(i, m.x, v.x, p.x);
    if (ok1) store(i + 1u, m.y, v.y, p.y);
}

// Parameters i .. i + 3 (QUADS).
void main_quads(uint i) {
    vec4 g = grad4_at(i), m0 = m4_at(i), v0 = v4_at(i), p0 = param4_at(i);
    vec4 m, v, p;
    bool ok[4];
    [[unroll]] for (uint e = 0u; e < 4u; e++) ok[e] = update_from(g[e], m0[e], v0[e], p0[e], m[e], v[e], p[e]);
    store_two(i, ok[0], ok[1], m.xy, v.xy, p.xy);
    store_two(i + 2u, ok[2], ok[3], m.zw, v.zw, p.zw);
}

void main() {
    uint per = QUADS == 1u ? 4u : 2u;
    uint i = per * (flat_workgroup() * 256u + gl_LocalInvocationID.x);
    if (i >= pc.n) return;
    if (uint64_t(pc.guard) != 0ul && pc.guard.v[6] != 0u) return;
    if (QUADS == 1u) {
        main_quads(i);
        return;
    }
    float m0, v0, p0, m1 = 0.0, v1 = 0.0, p1 = 0.0;
    bool ok0 = update(i, m0, v0, p0);
    bool ok1 = i + 1u < pc.n && update(i + 1u, m1, v1, p1);
    store_two(i, ok0, ok1, vec2(m0, m1), vec2(v0, v1), vec2(p0, p1));
}
