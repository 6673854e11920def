//! Contexts: the engine's device, its own or a host's, and what a host must enable.
use crate::error::{guard, invalid, Fail, PersonaResult};
use crate::{PFN_vkGetInstanceProcAddr, VkDevice, VkInstance, VkPhysicalDevice, VkQueue};
use ash::vk::{self, Handle};
use persona_engine::device::{missing_features, required_device_extensions, ExternalDevice};
use persona_engine::{Device, DeviceOptions};
use std::ffi::c_char;

/// An engine context: one Vulkan device and queue.
pub struct PersonaContext {
    pub(crate) dev: Device,
}

/// A host's Vulkan objects. The host created the device with the extensions
/// `persona_required_device_extension` lists and the features `persona_required_features` names,
/// keeps every handle alive until `persona_context_destroy`, and does not use `queue` from
/// another thread during a persona call.
#[repr(C)]
pub struct PersonaVulkanHost {
    /// The host's loader entry point (NULL: the system's libvulkan.so.1).
    pub get_instance_proc_addr: PFN_vkGetInstanceProcAddr,
    pub instance: VkInstance,
    pub physical_device: VkPhysicalDevice,
    pub device: VkDevice,
    pub queue_family: u32,
    pub queue: VkQueue,
    /// Non-zero when the host enabled VK_EXT_shader_atomic_float's
    /// `shaderBufferFloat32AtomicAdd` (faster gradients; rendering does not need it).
    pub float_atomics: u32,
    /// Non-zero when the host enabled Vulkan 1.2's `shaderFloat16`: on a GPU a trained avatar's
    /// deformation network then runs its hidden layers in half precision (`PERSONA_FP16=0`
    /// keeps f32). Zero: f32 throughout. (Added in ABI version 2.)
    pub float16: u32,
}

/// Device extensions a host must enable: index 0.. gives each name, then NULL.
#[no_mangle]
pub extern "C" fn persona_required_device_extension(index: u32) -> *const c_char {
    required_device_extensions().get(index as usize).map_or(std::ptr::null(), |e| e.as_ptr())
}

/// The device features a host must enable, as one readable line.
#[no_mangle]
pub extern "C" fn persona_required_features() -> *const c_char {
    c"Vulkan 1.2 with bufferDeviceAddress, scalarBlockLayout and timelineSemaphore; shaderInt64".as_ptr()
}

fn entry(gipa: PFN_vkGetInstanceProcAddr) -> Result<ash::Entry, Fail> {
    match gipa {
        Some(f) => {
            // SAFETY: a Vulkan loader's vkGetInstanceProcAddr has exactly this signature.
            let f: vk::PFN_vkGetInstanceProcAddr = unsafe { std::mem::transmute::<_, vk::PFN_vkGetInstanceProcAddr>(f) };
            // SAFETY: the host's entry point stays valid while its instance lives.
            Ok(unsafe { ash::Entry::from_static_fn(ash::StaticFn { get_instance_proc_addr: f }) })
        }
        // SAFETY: loading the system loader, as any Vulkan application does.
        None => unsafe { ash::Entry::load() }.map_err(|e| Fail(PersonaResult::Vulkan, format!("loading libvulkan.so.1: {e}"))),
    }
}

/// Checks that a host's physical device has what the engine needs (before creating the device);
/// the last error lists what is missing.
#[no_mangle]
pub extern "C" fn persona_check_physical_device(get_instance_proc_addr: PFN_vkGetInstanceProcAddr, instance: VkInstance, physical_device: VkPhysicalDevice) -> PersonaResult {
    guard("persona_check_physical_device", || {
        if instance.is_null() || physical_device.is_null() {
            return Err(invalid("instance and physical_device must not be NULL"));
        }
        let e = entry(get_instance_proc_addr)?;
        let missing = missing_features(&e, vk::Instance::from_raw(instance as u64), vk::PhysicalDevice::from_raw(physical_device as u64));
        if missing.is_empty() {
            Ok(())
        } else {
            Err(Fail(PersonaResult::Unsupported, format!("the device lacks {}", missing.join(", "))))
        }
    })
}

/// Creates a context on the engine's own device (the best one, or `PERSONA_DEVICE`). Such a
/// context renders into host memory (`persona_render_to_buffer`).
#[no_mangle]
pub extern "C" fn persona_context_create(out: *mut *mut PersonaContext) -> PersonaResult {
    guard("persona_context_create", || {
        if out.is_null() {
            return Err(invalid("out must not be NULL"));
        }
        let dev = Device::new(&DeviceOptions::default())?;
        // SAFETY: `out` is a valid pointer to write (checked non-null above).
        unsafe { *out = Box::into_raw(Box::new(PersonaContext { dev })) };
        Ok(())
    })
}

/// Creates a context on a host's device and queue; images and semaphores of that device can
/// then be rendered into and waited on.
#[no_mangle]
pub extern "C" fn persona_context_create_vulkan(host: *const PersonaVulkanHost, out: *mut *mut PersonaContext) -> PersonaResult {
    guard("persona_context_create_vulkan", || {
        if host.is_null() || out.is_null() {
            return Err(invalid("host and out must not be NULL"));
        }
        // SAFETY: the host passes a valid, initialised struct.
        let h = unsafe { &*host };
        if h.instance.is_null() || h.physical_device.is_null() || h.device.is_null() || h.queue.is_null() {
            return Err(invalid("instance, physical_device, device and queue must not be NULL"));
        }
        let ext = ExternalDevice {
            entry: entry(h.get_instance_proc_addr)?,
            instance: vk::Instance::from_raw(h.instance as u64),
            physical_device: vk::PhysicalDevice::from_raw(h.physical_device as u64),
            device: vk::Device::from_raw(h.device as u64),
            queue: vk::Queue::from_raw(h.queue as u64),
            queue_family: h.queue_family,
            float_atomics: h.float_atomics != 0,
            float16: h.float16 != 0,
        };
        let dev = Device::from_external(ext)?;
        // SAFETY: `out` is a valid pointer to write.
        unsafe { *out = Box::into_raw(Box::new(PersonaContext { dev })) };
        Ok(())
    })
}

/// Destroys a context (after its avatars). NULL is ignored.
#[no_mangle]
pub extern "C" fn persona_context_destroy(ctx: *mut PersonaContext) {
    if !ctx.is_null() {
        let _ = guard("persona_context_destroy", || {
            // SAFETY: `ctx` came from a persona_context_create* call and is destroyed once.
            drop(unsafe { Box::from_raw(ctx) });
            Ok(())
        });
    }
}
