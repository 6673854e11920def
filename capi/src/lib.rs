//! The C ABI of persona, for engines that embed avatars: a context on the engine's own Vulkan
//! device or on a host's (`persona_context_create_vulkan`), avatars (the built-in one or an
//! avatar file), a pose or a built-in motion's frame, a camera, and rendering into a host's
//! storage image synchronised by timeline semaphores (never a device-wide wait) or into host
//! memory. Every call returns a `PersonaResult`; `persona_last_error` gives the message of this
//! thread's last failure. A panic never crosses the ABI: it becomes `PERSONA_RESULT_INTERNAL`.
//!
//! Raw pointers from C are the only `unsafe` here; each block says what the caller guarantees.
mod avatar;
mod context;
mod error;

pub use avatar::*;
pub use context::*;
pub use error::*;

/// The ABI version this library implements; bumped on any incompatible change.
pub const PERSONA_ABI_VERSION: u32 = 2;

/// The ABI version of the loaded library (compare with `PERSONA_ABI_VERSION` of the header).
#[no_mangle]
pub extern "C" fn persona_abi_version() -> u32 {
    PERSONA_ABI_VERSION
}

/// Dispatchable Vulkan handles, as `vulkan.h` declares them (pointers).
pub type VkInstance = *mut std::ffi::c_void;
pub type VkPhysicalDevice = *mut std::ffi::c_void;
pub type VkDevice = *mut std::ffi::c_void;
pub type VkQueue = *mut std::ffi::c_void;
/// Non-dispatchable handles (64-bit everywhere this library builds).
pub type VkImage = u64;
pub type VkImageView = u64;
pub type VkSemaphore = u64;
#[allow(non_camel_case_types)]
pub type PFN_vkGetInstanceProcAddr = Option<unsafe extern "system" fn(VkInstance, *const std::ffi::c_char) -> Option<unsafe extern "system" fn()>>;
