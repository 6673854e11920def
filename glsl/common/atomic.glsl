// Float atomic add on a device address: VK_EXT_shader_atomic_float where the device has it,
// else a compare-and-swap loop on the bits (the `_cas` variants of a kernel are compiled with
// NO_FLOAT_ATOMICS, so their SPIR-V does not declare the capability).
#ifndef NO_FLOAT_ATOMICS
#extension GL_EXT_shader_atomic_float : require
void atomic_add_f32(F32Buf buf, uint i, float v) { atomicAdd(buf.v[i], v); }
#else
void atomic_add_f32(F32Buf buf, uint i, float v) {
    U32Buf bits = U32Buf(uint64_t(buf));
    uint old = bits.v[i];
    for (;;) {
        uint seen = atomicCompSwap(bits.v[i], old, floatBitsToUint(uintBitsToFloat(old) + v));
        if (seen == old) break;
        old = seen;
    }
}
#endif
