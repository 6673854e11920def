//! A host application's Vulkan objects, as a game engine makes them: its own instance with the
//! validation layer and a messenger that counts messages, one device and queue with what the
//! engine needs enabled. Tests of embedding build on it.
use persona_engine::device::ash::{self, vk};
use persona_engine::device::ExternalDevice;
use std::sync::atomic::{AtomicUsize, Ordering};

pub struct HostVulkan {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug_utils: ash::ext::debug_utils::Instance,
    messenger: vk::DebugUtilsMessengerEXT,
    /// Validation messages on the host's objects (the messenger's user data).
    messages: Box<AtomicUsize>,
    pub physical_device: vk::PhysicalDevice,
    pub family: u32,
    pub device: ash::Device,
    pub queue: vk::Queue,
}

unsafe extern "system" fn count_message(
    _: vk::DebugUtilsMessageSeverityFlagsEXT,
    _: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut std::ffi::c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes a valid struct with a NUL-terminated message, and `user` is the
    // counter `HostVulkan` keeps alive as long as the messenger.
    unsafe {
        eprintln!("[host validation] {}", std::ffi::CStr::from_ptr((*data).p_message).to_string_lossy());
        (*(user as *const AtomicUsize)).fetch_add(1, Ordering::SeqCst);
    }
    vk::FALSE
}

impl HostVulkan {
    pub fn new() -> HostVulkan {
        super::vulkan_turn();
        let messages = Box::new(AtomicUsize::new(0));
        // SAFETY: plain Vulkan set-up in the order the spec requires, as a host does.
        unsafe {
            let entry = ash::Entry::load().unwrap();
            let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_2);
            let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
            let exts = [ash::ext::debug_utils::NAME.as_ptr()];
            let instance = entry.create_instance(&vk::InstanceCreateInfo::default().application_info(&app).enabled_layer_names(&layers).enabled_extension_names(&exts), None).unwrap();
            let debug_utils = ash::ext::debug_utils::Instance::new(&entry, &instance);
            let messenger = debug_utils
                .create_debug_utils_messenger(
                    &vk::DebugUtilsMessengerCreateInfoEXT::default()
                        .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
                        .message_type(vk::DebugUtilsMessageTypeFlagsEXT::GENERAL | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE)
                        .pfn_user_callback(Some(count_message))
                        .user_data(&*messages as *const AtomicUsize as *mut std::ffi::c_void),
                    None,
                )
                .unwrap();
            let physical_device = instance.enumerate_physical_devices().unwrap()[0];
            let family = instance.get_physical_device_queue_family_properties(physical_device).iter().position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE)).unwrap() as u32;
            let prio = [1.0];
            let queues = [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&prio)];
            let mut v12 = vk::PhysicalDeviceVulkan12Features::default().buffer_device_address(true).scalar_block_layout(true).timeline_semaphore(true);
            let core = vk::PhysicalDeviceFeatures::default().shader_int64(true);
            let dev_exts: Vec<*const std::ffi::c_char> = persona_engine::device::required_device_extensions().iter().map(|e| e.as_ptr()).collect();
            let device = instance
                .create_device(physical_device, &vk::DeviceCreateInfo::default().queue_create_infos(&queues).enabled_features(&core).enabled_extension_names(&dev_exts).push_next(&mut v12), None)
                .unwrap();
            let queue = device.get_device_queue(family, 0);
            HostVulkan { entry, instance, debug_utils, messenger, messages, physical_device, family, device, queue }
        }
    }

    /// The host's objects for `Device::from_external`.
    pub fn external(&self) -> ExternalDevice {
        ExternalDevice {
            entry: self.entry.clone(),
            instance: self.instance.handle(),
            physical_device: self.physical_device,
            device: self.device.handle(),
            queue: self.queue,
            queue_family: self.family,
            float_atomics: false,
            float16: false,
        }
    }

    /// Validation messages on the host's objects so far.
    pub fn messages(&self) -> usize {
        self.messages.load(Ordering::SeqCst)
    }

    /// A memory type with `want` among `bits`.
    pub fn memory_type(&self, bits: u32, want: vk::MemoryPropertyFlags) -> u32 {
        // SAFETY: plain query.
        let mp = unsafe { self.instance.get_physical_device_memory_properties(self.physical_device) };
        (0..mp.memory_type_count).find(|&i| bits & (1 << i) != 0 && mp.memory_types[i as usize].property_flags.contains(want)).unwrap()
    }

    /// Tears everything down (the host's objects must be idle and its own children destroyed).
    pub fn destroy(self) -> usize {
        // SAFETY: in the reverse order of creation; nothing uses them any more.
        unsafe {
            self.device.destroy_device(None);
            self.debug_utils.destroy_debug_utils_messenger(self.messenger, None);
            self.instance.destroy_instance(None);
        }
        self.messages.load(Ordering::SeqCst)
    }
}
