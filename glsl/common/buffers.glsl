// Buffer references shared by every kernel. Kernels take buffers as device addresses in their
// push constants rather than descriptor bindings: one binding may cover at most 128 MiB on
// lavapipe, and the sort must reach hundreds of MiB of keys.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference2 : require
#extension GL_EXT_scalar_block_layout : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, scalar, buffer_reference_align = 4) buffer F32Buf { float v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 4) buffer U32Buf { uint v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 16) buffer Vec4Buf { vec4 v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 16) buffer UVec4Buf { uvec4 v[]; };
// The same, read-only: a kernel's inputs. build.rs finds which members a kernel writes in its
// SPIR-V (glslang does not refuse a store through a readonly reference), requires the others
// to be declared with these types, and the host puts barriers only where a later dispatch
// touches what an earlier one wrote.
layout(buffer_reference, scalar, buffer_reference_align = 4) readonly buffer F32In { float v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 4) readonly buffer U32In { uint v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 16) readonly buffer Vec4In { vec4 v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 16) readonly buffer UVec4In { uvec4 v[]; };
// An f32 input read two floats at a time (a kernel casts an F32In's address; the index and the
// base must be even): lavapipe loads per lane and component, so one 64-bit load brings two.
layout(buffer_reference, scalar, buffer_reference_align = 8) readonly buffer PairsIn { uint64_t v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 8) buffer PairsBuf { uint64_t v[]; };

// Floats at and after an even index `at` of the f32 array at address `a` (an F32In's or F32Buf's
// `uint64_t(...)`) as one 64-bit load or store.
vec2 load_pair(uint64_t a, uint at) { return uintBitsToFloat(unpackUint2x32(PairsIn(a).v[at >> 1u])); }
void store_pair(uint64_t a, uint at, vec2 v) { PairsBuf(a).v[at >> 1u] = packUint2x32(floatBitsToUint(v)); }

// Workgroups of a 1D launch may be spread over y when x would pass 65,535 (see `dispatch_1d`).
uint flat_workgroup() {
    return gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x;
}
