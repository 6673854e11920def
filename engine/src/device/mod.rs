//! The device layer: Vulkan instance and device (owned, or borrowed from a host application),
//! memory, pipelines, command recording. The only home of `unsafe` in the engine.
mod buffer;
mod pipeline;
mod recorder;
mod select;

pub use buffer::{Buffer, TexelFormat, Texels};
pub use recorder::{InFlight, Items, Recorder, StageTimes};

pub use select::{list_devices, DeviceReport};
/// The Vulkan bindings the engine is built on, for hosts that hand it their own device.
pub use ash;

use crate::{Error, Result};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::ffi::{c_void, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex};

/// How to open a device.
#[derive(Clone, Debug, Default)]
pub struct DeviceOptions {
    /// Index or case-insensitive name substring; `None` reads `PERSONA_DEVICE`, else the best.
    pub device: Option<String>,
    /// Turn the Khronos validation layer on (also with `PERSONA_VALIDATION=1`). Layers before
    /// 1.4.304 (Debian 12 ships 1.3.239) change their global state unlocked when an instance or
    /// device is created or destroyed: a process that opens or drops validated devices on one
    /// thread while another thread uses one can crash inside the layer. Open them on one thread,
    /// or take turns (the tests do, see `tests/common`).
    pub validation: bool,
    /// Do not use VK_EXT_shader_atomic_float even where present (the compare-and-swap
    /// fallback runs instead; also with `PERSONA_NO_FLOAT_ATOMICS=1`).
    pub no_float_atomics: bool,
    /// With validation, also the layer's synchronisation validation (also with
    /// `PERSONA_VALIDATION=sync`).
    pub sync_validation: bool,
    /// Use the GPU layouts of kernels even on a CPU device (to test them on lavapipe; also
    /// with `PERSONA_GPU_LAYOUTS=1`).
    pub gpu_layouts: bool,
    /// Do not enable 16-bit float arithmetic (`shaderFloat16`) even where present (the
    /// network's half-precision forward is then unavailable; also with `PERSONA_NO_FP16=1`).
    pub no_float16: bool,
}

/// Vulkan handles of a host application the engine runs inside, without owning them.
/// The host must have created the device with Vulkan 1.2's `bufferDeviceAddress`,
/// `scalarBlockLayout` and `timelineSemaphore`, core `shaderInt64` and the
/// VK_KHR_push_descriptor extension enabled (`persona devices` lists them).
pub struct ExternalDevice {
    pub entry: ash::Entry,
    pub instance: vk::Instance,
    pub physical_device: vk::PhysicalDevice,
    pub device: vk::Device,
    pub queue: vk::Queue,
    pub queue_family: u32,
    /// Whether the host enabled VK_EXT_shader_atomic_float's `shaderBufferFloat32AtomicAdd`.
    pub float_atomics: bool,
    /// Whether the host enabled Vulkan 1.2's `shaderFloat16` (the network's half-precision
    /// forward, `DeviceInfo::float16`).
    pub float16: bool,
}

/// What the engine knows of the device it runs on.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    pub name: String,
    pub kind: String,
    pub api_version: String,
    /// The driver and its version as it reports them (VkPhysicalDeviceDriverProperties:
    /// "llvmpipe Mesa 22.3.6"), so that a figure names the Mesa it was measured on.
    pub driver: String,
    pub timestamp_period_ns: f64,
    pub timestamps: bool,
    pub max_workgroups: [u32; 3],
    pub max_shared_memory: u32,
    pub max_allocation: u64,
    pub subgroup_size: u32,
    /// `maxTexelBufferElements`: the largest buffer (in floats) a kernel may read as a texel
    /// buffer (`BufferInner::texel_view`).
    pub max_texel_elements: u32,
    /// Subgroup broadcasts and votes (ballot and vote operations) in compute shaders.
    pub subgroup_broadcast: bool,
    /// Float atomic add on buffers is enabled (VK_EXT_shader_atomic_float).
    pub float_atomics: bool,
    /// 16-bit float arithmetic in shaders (Vulkan 1.2's `shaderFloat16`): present on the
    /// device (`persona devices`), and enabled on an opened one. The deformation network's
    /// half-precision forward (`GpuDeformNet::with_half_precision`) needs it.
    pub float16: bool,
    /// Uniform texel buffers of R32G32B32_SFLOAT (optional in Vulkan): three-channel features
    /// read as one vec3 texel (`Texels::features`).
    pub texel_vec3: bool,
    /// Kernels that have one take their layout for CPU devices (software Vulkan: invocations
    /// are SIMD lanes, so more pixels per invocation pay off; `rasterize_bwd_wide`): true on a
    /// CPU device unless `DeviceOptions::gpu_layouts` or `PERSONA_GPU_LAYOUTS=1`.
    pub cpu_layouts: bool,
    /// The driver runs a load at an address it cannot prove uniform, and a subgroup broadcast,
    /// as a loop over the lanes: lavapipe before Mesa 25 (measured on 22.3.6; 25.0.7 gathers).
    /// Kernels whose texel path pays only there (`conv_rows`' vec4 weights, the texel variants
    /// behind `Recorder::lane_texels`; `deform_dense`'s measured no worse on Mesa 25) follow
    /// it; `PERSONA_LANE_LOOPS=0` or `1` overrides it.
    pub lane_loops: bool,
}

/// Work counters of a device.
#[derive(Default)]
pub struct Counters {
    pub submits: std::sync::atomic::AtomicU64,
    pub barriers: std::sync::atomic::AtomicU64,
    /// Dispatches, fills, copies and updates submitted (each had its own full barrier before
    /// barriers came from declared access).
    pub commands: std::sync::atomic::AtomicU64,
    /// Submissions not waited for yet.
    pub in_flight: std::sync::atomic::AtomicU64,
}

/// Device memory at one moment (`Device::memory`): what a soak test watches for growth.
#[derive(Clone, Copy, Debug, Default)]
pub struct MemoryUse {
    /// Buffers alive and the bytes they hold.
    pub buffers: u64,
    pub buffer_bytes: u64,
    /// Bytes of device memory blocks reserved by the allocator (allocated and free).
    pub reserved_bytes: u64,
}

/// Counters of a device at one moment (`Device::counts`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Counts {
    /// Fence waits (submissions the host waited on).
    pub submits: u64,
    pub barriers: u64,
    pub commands: u64,
}

pub(crate) struct Shared {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    pub device: ash::Device,
    pub queue: vk::Queue,
    pub allocator: ManuallyDrop<Mutex<Allocator>>,
    pub debug_utils: Option<ash::ext::debug_utils::Device>,
    /// Live buffers by device address: start -> (end, buffer).
    pub buffers: Mutex<std::collections::BTreeMap<u64, (u64, std::sync::Weak<buffer::BufferInner>)>>,
    /// Fence waits and barriers recorded since the device opened (benchmarks report them).
    pub counters: Counters,
    /// VK_KHR_push_descriptor's entry points, loaded once.
    pub push_descriptor: ash::khr::push_descriptor::Device,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT, *mut Messages)>,
    pub pipelines: Mutex<pipeline::Cache>,
    pub command_pool: Mutex<vk::CommandPool>,
    pub info: DeviceInfo,
    /// `PERSONA_KERNEL_STAGES=1`: every dispatch is its own timed stage, named after its
    /// stage and kernel (`loss.ssim_map_y`), so a benchmark splits a stage by kernel.
    pub kernel_stages: bool,
    /// `PERSONA_KERNEL_STAGES=each`: as `kernel_stages`, the names led by the stage's number in
    /// the recording (`048.rasterize_fwd.rasterize_fwd_texels`), so each dispatch is timed
    /// apart (two renders' backwards are two stages).
    pub each_dispatch: bool,
    owned: bool,
}

// SAFETY: the raw messenger pointer is only touched at creation and drop; Vulkan handles are
// plain values and every mutable piece is behind a Mutex.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

type Messages = Mutex<Vec<String>>;

/// An open Vulkan device, cheap to clone. Dropping the last clone frees everything the engine
/// created (and, when the engine created them, the device and instance).
#[derive(Clone)]
pub struct Device {
    pub(crate) shared: Arc<Shared>,
}

pub(crate) const REQUIRED_EXTENSIONS: &[&CStr] = &[ash::khr::push_descriptor::NAME];

/// Device extensions a host must enable for `Device::from_external`.
pub fn required_device_extensions() -> &'static [&'static CStr] {
    REQUIRED_EXTENSIONS
}

/// What a host's physical device lacks for the engine (empty: nothing). `instance` is the
/// host's live instance, created from `entry`.
pub fn missing_features(entry: &ash::Entry, instance: vk::Instance, physical: vk::PhysicalDevice) -> Vec<String> {
    // SAFETY: the caller passes a live instance made from this entry's loader.
    let instance = unsafe { ash::Instance::load(entry.static_fn(), instance) };
    select::check(&instance, physical).err().unwrap_or_default()
}

impl Device {
    /// Opens the best device, or the one `options`/`PERSONA_DEVICE` names.
    pub fn new(options: &DeviceOptions) -> Result<Device> {
        let validation = options.validation
            || env_flag("PERSONA_VALIDATION");
        let entry = load_entry()?;
        // PERSONA_VALIDATION=sync adds the layer's synchronisation validation (hazards between
        // recorded passes that the declared-access barriers would have missed).
        let sync = validation && (options.sync_validation || std::env::var("PERSONA_VALIDATION").is_ok_and(|v| v == "sync"));
        let instance = create_instance(&entry, validation, sync)?;
        let (messenger, messages) = if validation {
            match create_messenger(&entry, &instance) {
                Ok(m) => (Some(m.0), m.1),
                Err(e) => {
                    // SAFETY: nothing else was created from the instance yet.
                    unsafe { instance.destroy_instance(None) };
                    return Err(e);
                }
            }
        } else {
            (None, std::ptr::null_mut())
        };
        let wanted = options.device.clone().or_else(|| std::env::var("PERSONA_DEVICE").ok());
        let no_float_atomics = options.no_float_atomics
            || env_flag("PERSONA_NO_FLOAT_ATOMICS");
        let no_float16 = options.no_float16 || env_flag("PERSONA_NO_FP16");
        let opened = select::pick(&instance, wanted.as_deref()).and_then(|physical| {
            let family = select::compute_queue_family(&instance, physical).ok_or(Error::NoDevice)?;
            let atomics = !no_float_atomics && select::has_float_atomics(&instance, physical);
            let float16 = !no_float16 && select::has_float16(&instance, physical);
            Ok((physical, family, create_device(&instance, physical, family, atomics, float16)?, atomics, float16))
        });
        let (physical, family, device, float_atomics, float16) = match opened {
            Ok(x) => x,
            Err(e) => {
                destroy_messenger_and_instance(&instance, messenger.map(|m| (m.0, m.1, messages)));
                return Err(e);
            }
        };
        // SAFETY: the queue family was requested with one queue at device creation.
        let queue = unsafe { device.get_device_queue(family, 0) };
        let mut shared = Shared::build(entry, instance, physical, device, queue, family, validation, true)?;
        shared.info.float_atomics = float_atomics;
        shared.info.float16 = float16;
        if options.gpu_layouts || env_flag("PERSONA_GPU_LAYOUTS") {
            shared.info.cpu_layouts = false;
        }
        // PERSONA_LANE_LOOPS=0 or 1 overrides the driver check (to time both paths on one
        // driver).
        if let Ok(v) = std::env::var("PERSONA_LANE_LOOPS") {
            shared.info.lane_loops = v != "0" && !v.is_empty();
        }
        shared.messenger = messenger.map(|(loader, m)| (loader, m, messages));
        Ok(Device { shared: Arc::new(shared) })
    }

    /// Runs on a host application's instance, device and queue. The engine never destroys them;
    /// it only frees its own memory, pipelines and command pool when dropped.
    pub fn from_external(ext: ExternalDevice) -> Result<Device> {
        // SAFETY: the host guarantees the handles are valid and outlive this Device.
        let instance = unsafe { ash::Instance::load(ext.entry.static_fn(), ext.instance) };
        if let Err(missing) = select::check(&instance, ext.physical_device) {
            let name = select::device_name(&instance, ext.physical_device);
            return Err(Error::MissingFeatures { device: name, missing });
        }
        // SAFETY: as above.
        let device = unsafe { ash::Device::load(instance.fp_v1_0(), ext.device) };
        let mut shared = Shared::build(ext.entry, instance, ext.physical_device, device, ext.queue, ext.queue_family, false, false)?;
        shared.info.float_atomics = ext.float_atomics;
        shared.info.float16 = ext.float16 && select::has_float16(&shared.instance, ext.physical_device);
        Ok(Device { shared: Arc::new(shared) })
    }

    /// Fence waits, barriers and commands since the device opened.
    pub fn counts(&self) -> Counts {
        use std::sync::atomic::Ordering::Relaxed;
        let c = &self.shared.counters;
        Counts { submits: c.submits.load(Relaxed), barriers: c.barriers.load(Relaxed), commands: c.commands.load(Relaxed) }
    }

    /// Live buffers and the allocator's reserved device memory.
    pub fn memory(&self) -> MemoryUse {
        let report = self.shared.allocator.lock().unwrap().generate_report();
        let buffers = self.shared.buffers.lock().unwrap().values().filter(|(_, w)| w.strong_count() > 0).count() as u64;
        MemoryUse { buffers, buffer_bytes: report.total_allocated_bytes, reserved_bytes: report.total_capacity_bytes }
    }

    pub fn info(&self) -> &DeviceInfo {
        &self.shared.info
    }

    /// Validation warnings and errors reported so far (empty without validation).
    pub fn validation_messages(&self) -> Vec<String> {
        match &self.shared.messenger {
            // SAFETY: the pointer is a leaked Box kept alive until Shared drops.
            Some((_, _, m)) => unsafe { &**m }.lock().unwrap().clone(),
            None => Vec::new(),
        }
    }

    pub fn validation_enabled(&self) -> bool {
        self.shared.messenger.is_some()
    }

    /// Waits until the device is idle.
    pub fn wait_idle(&self) -> Result<()> {
        // SAFETY: the device is valid; no other thread submits to our queue concurrently
        // (submissions hold the command-pool lock).
        let _guard = self.shared.command_pool.lock().unwrap();
        unsafe { self.shared.device.device_wait_idle()? };
        Ok(())
    }
}

impl Shared {
    #[allow(clippy::too_many_arguments)]
    fn build(
        entry: ash::Entry,
        instance: ash::Instance,
        physical: vk::PhysicalDevice,
        device: ash::Device,
        queue: vk::Queue,
        queue_family: u32,
        debug: bool,
        owned: bool,
    ) -> Result<Shared> {
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: true,
            allocation_sizes: Default::default(),
        })?;
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: valid device and create info.
        let command_pool = unsafe { device.create_command_pool(&pool_info, None)? };
        let info = select::device_info(&instance, physical);
        let debug_utils = debug.then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let push_descriptor = ash::khr::push_descriptor::Device::new(&instance, &device);
        Ok(Shared {
            buffers: Mutex::new(Default::default()),
            counters: Counters::default(),
            push_descriptor,
            entry,
            instance,
            device,
            queue,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            debug_utils,
            messenger: None,
            pipelines: Mutex::new(pipeline::Cache::default()),
            command_pool: Mutex::new(command_pool),
            info,
            kernel_stages: env_flag("PERSONA_KERNEL_STAGES"),
            each_dispatch: std::env::var("PERSONA_KERNEL_STAGES").is_ok_and(|v| v == "each"),
            owned,
        })
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: every Buffer and Recorder holds an Arc<Shared>, so none is alive now; waiting
        // for idle makes sure the GPU no longer uses what we destroy.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.pipelines.get_mut().unwrap().destroy(&self.device);
            self.device.destroy_command_pool(*self.command_pool.get_mut().unwrap(), None);
            ManuallyDrop::drop(&mut self.allocator);
            if self.owned {
                self.device.destroy_device(None);
                destroy_messenger_and_instance(&self.instance, self.messenger.take());
            }
        }
        let _ = &self.entry;
    }
}

fn load_entry() -> Result<ash::Entry> {
    // SAFETY: loading the system Vulkan loader runs its initialisers, as any Vulkan app does.
    unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))
}

/// An on/off environment setting: on when set to anything but "" or "0".
fn env_flag(name: &str) -> bool {
    std::env::var(name).is_ok_and(|v| v != "0" && !v.is_empty())
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

fn create_instance(entry: &ash::Entry, validation: bool, sync: bool) -> Result<ash::Instance> {
    let app = vk::ApplicationInfo::default()
        .application_name(c"persona")
        .engine_name(c"persona")
        .api_version(vk::API_VERSION_1_2);
    let mut layers = Vec::new();
    let mut exts = Vec::new();
    if validation {
        // SAFETY: plain query.
        let available = unsafe { entry.enumerate_instance_layer_properties()? };
        let found = available.iter().any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
        if !found {
            return Err(Error::NoValidationLayer);
        }
        layers.push(VALIDATION_LAYER.as_ptr());
        exts.push(ash::ext::debug_utils::NAME.as_ptr());
    }
    let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
    let mut info = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layers)
        .enabled_extension_names(&exts);
    if sync {
        info = info.push_next(&mut features);
    }
    // SAFETY: the create info points at live locals.
    match unsafe { entry.create_instance(&info, None) } {
        Ok(i) => Ok(i),
        Err(vk::Result::ERROR_INCOMPATIBLE_DRIVER) => Err(Error::NoDriver(match std::env::var("VK_ICD_FILENAMES").or_else(|_| std::env::var("VK_DRIVER_FILES")) {
            Ok(files) => format!("the loader found none it could use in VK_ICD_FILENAMES / VK_DRIVER_FILES = {files}"),
            Err(_) => "the Vulkan loader found no installed driver".into(),
        })),
        // The loader reports an unreadable or malformed driver manifest as out of host memory.
        Err(vk::Result::ERROR_OUT_OF_HOST_MEMORY | vk::Result::ERROR_INITIALIZATION_FAILED) if std::env::var_os("VK_ICD_FILENAMES").is_some() || std::env::var_os("VK_DRIVER_FILES").is_some() => Err(Error::NoDriver(format!(
            "creating the instance failed; check the driver manifest(s) in VK_ICD_FILENAMES / VK_DRIVER_FILES = {}",
            std::env::var("VK_ICD_FILENAMES").or_else(|_| std::env::var("VK_DRIVER_FILES")).unwrap_or_default()
        ))),
        Err(e) => Err(e.into()),
    }
}

/// Validation messages reported in this process, over every device (what a command line that
/// must stay clean checks before it exits; `Device::validation_messages` has one device's).
pub fn validation_message_count() -> usize {
    MESSAGES_SEEN.load(std::sync::atomic::Ordering::Relaxed)
}

static MESSAGES_SEEN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes a valid callback struct; `user` is our leaked Messages box.
    let text = unsafe {
        let d = &*data;
        if d.p_message.is_null() { String::new() } else { CStr::from_ptr(d.p_message).to_string_lossy().into_owned() }
    };
    let level = if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) { "error" } else { "warning" };
    eprintln!("[vulkan validation {level}] {text}");
    MESSAGES_SEEN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    // SAFETY: see above.
    if let Ok(mut m) = unsafe { &*(user as *const Messages) }.lock() {
        m.push(format!("{level}: {text}"));
    }
    vk::FALSE
}

type Messenger = (ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT);

fn create_messenger(entry: &ash::Entry, instance: &ash::Instance) -> Result<(Messenger, *mut Messages)> {
    let messages: *mut Messages = Box::into_raw(Box::new(Mutex::new(Vec::new())));
    let loader = ash::ext::debug_utils::Instance::new(entry, instance);
    let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(on_message))
        .user_data(messages as *mut c_void);
    // SAFETY: `messages` lives until the messenger is destroyed.
    match unsafe { loader.create_debug_utils_messenger(&info, None) } {
        Ok(m) => Ok(((loader, m), messages)),
        Err(e) => {
            // SAFETY: the box was never shared.
            drop(unsafe { Box::from_raw(messages) });
            Err(e.into())
        }
    }
}

fn destroy_messenger_and_instance(
    instance: &ash::Instance,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT, *mut Messages)>,
) {
    // SAFETY: called once, after everything made from the instance is gone.
    unsafe {
        if let Some((loader, m, messages)) = messenger {
            loader.destroy_debug_utils_messenger(m, None);
            drop(Box::from_raw(messages));
        }
        instance.destroy_instance(None);
    }
}

fn create_device(instance: &ash::Instance, physical: vk::PhysicalDevice, family: u32, float_atomics: bool, float16: bool) -> Result<ash::Device> {
    let priorities = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default().queue_family_index(family).queue_priorities(&priorities)];
    let mut v12 = vk::PhysicalDeviceVulkan12Features::default()
        .buffer_device_address(true)
        .scalar_block_layout(true)
        .shader_float16(float16)
        // Core in Vulkan 1.2 and required there: hosts synchronise with the engine through it.
        .timeline_semaphore(true);
    let core = vk::PhysicalDeviceFeatures::default().shader_int64(true);
    let mut exts: Vec<*const i8> = REQUIRED_EXTENSIONS.iter().map(|e| e.as_ptr()).collect();
    let mut atomic = vk::PhysicalDeviceShaderAtomicFloatFeaturesEXT::default().shader_buffer_float32_atomic_add(true);
    let mut info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queues)
        .enabled_features(&core)
        .push_next(&mut v12);
    if float_atomics {
        exts.push(ash::ext::shader_atomic_float::NAME.as_ptr());
        info = info.push_next(&mut atomic);
    }
    let info = info.enabled_extension_names(&exts);
    // SAFETY: the physical device passed `select::check`, so these features exist.
    Ok(unsafe { instance.create_device(physical, &info, None)? })
}

/// A C string for debug names.
pub(crate) fn c_name(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap()
}
