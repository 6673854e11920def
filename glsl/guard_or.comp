#version 460
//! guard_or: one invocation folds one render's overflow flag into a step's guard: when the
//! render's intersections overflowed (its sort state's word 6), the guard's word 6 is set, so
//! Adam leaves every parameter alone for a step with any incomplete render.
#include "common/buffers.glsl"

layout(local_size_x = 1) in;

layout(push_constant, scalar) uniform Push {
    U32In  state;        // [8] u32 a render's sort state
    U32Buf guard;        // [8] u32 the step's guard (word 6), set only
} pc;

void main() {
    if (pc.state.v[6] != 0u) pc.guard.v[6] = 1u;
}
