//! Device selection by index and name, the error for an unknown device, and running on a host
//! application's own Vulkan device without owning it.
use persona_engine::device::ash::{self, vk};
use persona_engine::device::{list_devices, ExternalDevice};
use persona_engine::synth::body_cloud;
use persona_engine::Camera;
use persona_engine::{Device, DeviceOptions, Error, GpuGaussians, RenderSettings, Renderer};
use persona_tests::assert_clean;
use std::sync::atomic::{AtomicUsize, Ordering};

#[test]
fn devices_are_listed_and_picked_by_index_or_name() {
    let list = list_devices().unwrap();
    assert!(!list.is_empty());
    let usable = list.iter().find(|d| d.missing.is_empty()).expect("a usable device");
    for wanted in [usable.index.to_string(), usable.info.name[..4].to_lowercase()] {
        let dev = Device::new(&DeviceOptions { device: Some(wanted.clone()), validation: true, ..Default::default() }).unwrap();
        assert_eq!(dev.info().name, usable.info.name, "picked by {wanted:?}");
        assert_clean(&dev);
    }
    let e = Device::new(&DeviceOptions { device: Some("no such gpu".into()), validation: true, ..Default::default() }).err().unwrap();
    assert!(matches!(e, Error::DeviceNotFound { .. }), "{e}");
    assert!(e.to_string().contains(&usable.info.name), "the error lists the devices: {e}");
}

static HOST_MESSAGES: AtomicUsize = AtomicUsize::new(0);

unsafe extern "system" fn host_callback(
    _: vk::DebugUtilsMessageSeverityFlagsEXT,
    _: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _: *mut std::ffi::c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes a valid struct with a NUL-terminated message.
    let msg = unsafe { std::ffi::CStr::from_ptr((*data).p_message) };
    eprintln!("[host validation] {}", msg.to_string_lossy());
    HOST_MESSAGES.fetch_add(1, Ordering::SeqCst);
    vk::FALSE
}

/// What a game engine does: its own instance (validation on), device and queue; the engine
/// renders on them and, when dropped, leaves them alive.
#[test]
fn runs_on_a_host_device_without_owning_it() {
    // SAFETY (whole test): plain Vulkan set-up and tear-down in the order the spec requires,
    // playing the host application.
    unsafe {
        let entry = ash::Entry::load().unwrap();
        let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_2);
        let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
        let exts = [ash::ext::debug_utils::NAME.as_ptr()];
        let instance = entry
            .create_instance(&vk::InstanceCreateInfo::default().application_info(&app).enabled_layer_names(&layers).enabled_extension_names(&exts), None)
            .unwrap();
        let du = ash::ext::debug_utils::Instance::new(&entry, &instance);
        let messenger = du
            .create_debug_utils_messenger(
                &vk::DebugUtilsMessengerCreateInfoEXT::default()
                    .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
                    .message_type(vk::DebugUtilsMessageTypeFlagsEXT::GENERAL | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE)
                    .pfn_user_callback(Some(host_callback)),
                None,
            )
            .unwrap();
        let pd = instance.enumerate_physical_devices().unwrap()[0];
        let family = instance
            .get_physical_device_queue_family_properties(pd)
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE))
            .unwrap() as u32;
        let prio = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&prio)];
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default().buffer_device_address(true).scalar_block_layout(true);
        let core = vk::PhysicalDeviceFeatures::default().shader_int64(true);
        let dev_exts = [ash::khr::push_descriptor::NAME.as_ptr()];
        let device = instance
            .create_device(pd, &vk::DeviceCreateInfo::default().queue_create_infos(&queues).enabled_features(&core).enabled_extension_names(&dev_exts).push_next(&mut v12), None)
            .unwrap();
        let queue = device.get_device_queue(family, 0);

        for _ in 0..2 {
            let dev = Device::from_external(ExternalDevice {
                entry: entry.clone(),
                instance: instance.handle(),
                physical_device: pd,
                device: device.handle(),
                queue,
                queue_family: family,
                float_atomics: false,
            })
            .unwrap();
            let g = GpuGaussians::upload(&dev, &body_cloud(5000, 2)).unwrap();
            let mut r = Renderer::new(&dev).unwrap();
            let fwd = r.render(&g, &Camera::framing(64, 64), &RenderSettings::persona(3), false).unwrap();
            assert!(fwd.images().unwrap().alpha.iter().any(|&a| a > 0.5));
        }
        // The engine is gone; the host's device still works.
        device.device_wait_idle().unwrap();
        let pool = device.create_command_pool(&vk::CommandPoolCreateInfo::default().queue_family_index(family), None).unwrap();
        device.destroy_command_pool(pool, None);
        device.destroy_device(None);
        du.destroy_debug_utils_messenger(messenger, None);
        instance.destroy_instance(None);
    }
    assert_eq!(HOST_MESSAGES.load(Ordering::SeqCst), 0, "validation messages on the host device");
}
