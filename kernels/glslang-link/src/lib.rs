//! Nothing to call: depending on this crate makes its build script link glslang statically
//! into whatever binary also links shaderc (the `persona-kernels` build script).
