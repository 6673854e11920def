//! Choosing a physical device: discrete > integrated > virtual > CPU, or the one named by index
//! or name substring; and the report `persona devices` prints.
use super::DeviceInfo;
use crate::{Error, Result};
use ash::vk;

/// One physical device and whether the engine can run on it.
#[derive(Clone, Debug)]
pub struct DeviceReport {
    pub index: usize,
    pub info: DeviceInfo,
    /// Empty when usable.
    pub missing: Vec<String>,
}

fn kind_rank(t: vk::PhysicalDeviceType) -> u32 {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => 4,
        vk::PhysicalDeviceType::INTEGRATED_GPU => 3,
        vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
        vk::PhysicalDeviceType::CPU => 1,
        _ => 0,
    }
}

fn kind_name(t: vk::PhysicalDeviceType) -> &'static str {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => "discrete GPU",
        vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated GPU",
        vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual GPU",
        vk::PhysicalDeviceType::CPU => "CPU",
        _ => "other",
    }
}

pub(crate) fn device_name(instance: &ash::Instance, pd: vk::PhysicalDevice) -> String {
    // SAFETY: plain query on a valid handle.
    let props = unsafe { instance.get_physical_device_properties(pd) };
    props.device_name_as_c_str().map(|c| c.to_string_lossy().into_owned()).unwrap_or_default()
}

pub(crate) fn device_info(instance: &ash::Instance, pd: vk::PhysicalDevice) -> DeviceInfo {
    let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
    let mut maint3 = vk::PhysicalDeviceMaintenance3Properties::default();
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut subgroup).push_next(&mut maint3).push_next(&mut driver);
    // SAFETY: plain query; the chained structs outlive the call.
    unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
    let p = props2.properties;
    let v = p.api_version;
    let family = compute_queue_family(instance, pd);
    // SAFETY: plain query.
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    let ts_bits = family.map(|f| families[f as usize].timestamp_valid_bits).unwrap_or(0);
    // SAFETY: plain query.
    let rgb32f = unsafe { instance.get_physical_device_format_properties(pd, vk::Format::R32G32B32_SFLOAT) };
    DeviceInfo {
        name: device_name(instance, pd),
        kind: kind_name(p.device_type).into(),
        api_version: format!("{}.{}.{}", vk::api_version_major(v), vk::api_version_minor(v), vk::api_version_patch(v)),
        driver: {
            let name = driver.driver_name_as_c_str().map(|c| c.to_string_lossy().into_owned()).unwrap_or_default();
            let info = driver.driver_info_as_c_str().map(|c| c.to_string_lossy().into_owned()).unwrap_or_default();
            format!("{name} {info}").trim().to_string()
        },
        timestamp_period_ns: p.limits.timestamp_period as f64,
        timestamps: ts_bits > 0 && p.limits.timestamp_compute_and_graphics == vk::TRUE,
        max_workgroups: p.limits.max_compute_work_group_count,
        max_shared_memory: p.limits.max_compute_shared_memory_size,
        max_allocation: maint3.max_memory_allocation_size,
        subgroup_size: subgroup.subgroup_size,
        max_texel_elements: p.limits.max_texel_buffer_elements,
        subgroup_broadcast: subgroup.supported_stages.contains(vk::ShaderStageFlags::COMPUTE)
            && subgroup.supported_operations.contains(vk::SubgroupFeatureFlags::BALLOT | vk::SubgroupFeatureFlags::VOTE),
        float_atomics: false,
        float16: has_float16(instance, pd),
        texel_vec3: rgb32f.buffer_features.contains(vk::FormatFeatureFlags::UNIFORM_TEXEL_BUFFER),
        cpu_layouts: p.device_type == vk::PhysicalDeviceType::CPU,
        lane_loops: driver.driver_id == vk::DriverId::MESA_LLVMPIPE && driver.driver_info_as_c_str().is_ok_and(|c| mesa_major(&c.to_string_lossy()).is_some_and(|m| m < 25)),
    }
}

/// The major version in a Mesa driver's info string ("Mesa 22.3.6", "Mesa 25.0.7-2~bpo12+1
/// (LLVM 15.0.6)").
fn mesa_major(info: &str) -> Option<u32> {
    let rest = &info[info.find("Mesa ")? + 5..];
    rest.split('.').next()?.parse().ok()
}

pub(crate) fn compute_queue_family(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Option<u32> {
    // SAFETY: plain query.
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    families.iter().position(|f| f.queue_flags.contains(vk::QueueFlags::COMPUTE)).map(|i| i as u32)
}

/// Whether the device offers float atomic add on storage buffers.
pub(crate) fn has_float_atomics(instance: &ash::Instance, pd: vk::PhysicalDevice) -> bool {
    // SAFETY: plain queries; the chained struct outlives the call.
    let exts = unsafe { instance.enumerate_device_extension_properties(pd) }.unwrap_or_default();
    if !exts.iter().any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == ash::ext::shader_atomic_float::NAME)) {
        return false;
    }
    let mut af = vk::PhysicalDeviceShaderAtomicFloatFeaturesEXT::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut af);
    unsafe { instance.get_physical_device_features2(pd, &mut f2) };
    af.shader_buffer_float32_atomic_add == vk::TRUE
}

/// Whether the device offers 16-bit float arithmetic in shaders (`shaderFloat16`).
pub(crate) fn has_float16(instance: &ash::Instance, pd: vk::PhysicalDevice) -> bool {
    let mut v12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut v12);
    // SAFETY: plain query; the chained struct outlives the call.
    unsafe { instance.get_physical_device_features2(pd, &mut f2) };
    v12.shader_float16 == vk::TRUE
}

/// Shared memory the largest kernel needs (rasterize_fwd with 16 channels).
pub(crate) const SHARED_MEMORY_NEEDED: u32 = 256 * 16 * 2 + 256 * 16 * 4 + 4;

/// What the engine needs that the device lacks.
pub(crate) fn check(instance: &ash::Instance, pd: vk::PhysicalDevice) -> Result<(), Vec<String>> {
    let mut v12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut v12);
    // SAFETY: plain query; the chained struct outlives the call.
    unsafe { instance.get_physical_device_features2(pd, &mut f2) };
    let core = f2.features;
    // SAFETY: plain query.
    let p = unsafe { instance.get_physical_device_properties(pd) };
    let mut missing = Vec::new();
    if p.api_version < vk::API_VERSION_1_2 {
        missing.push("Vulkan 1.2".to_string());
    }
    if v12.buffer_device_address != vk::TRUE {
        missing.push("bufferDeviceAddress".into());
    }
    if v12.scalar_block_layout != vk::TRUE {
        missing.push("scalarBlockLayout".into());
    }
    if core.shader_int64 != vk::TRUE {
        missing.push("shaderInt64".into());
    }
    let mut sg = vk::PhysicalDeviceSubgroupProperties::default();
    let mut p2 = vk::PhysicalDeviceProperties2::default().push_next(&mut sg);
    // SAFETY: plain query; the chained struct outlives the call.
    unsafe { instance.get_physical_device_properties2(pd, &mut p2) };
    let ops = vk::SubgroupFeatureFlags::BASIC | vk::SubgroupFeatureFlags::ARITHMETIC;
    if !sg.supported_operations.contains(ops) || !sg.supported_stages.contains(vk::ShaderStageFlags::COMPUTE) {
        missing.push("subgroup basic and arithmetic operations in compute shaders".into());
    }
    // SAFETY: plain query.
    let exts = unsafe { instance.enumerate_device_extension_properties(pd) }.unwrap_or_default();
    for want in super::REQUIRED_EXTENSIONS {
        if !exts.iter().any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == *want)) {
            missing.push(want.to_string_lossy().into_owned());
        }
    }
    if compute_queue_family(instance, pd).is_none() {
        missing.push("a compute queue".into());
    }
    if p.limits.max_compute_work_group_invocations < 256 {
        missing.push(format!("256 invocations per workgroup (has {})", p.limits.max_compute_work_group_invocations));
    }
    if p.limits.max_compute_shared_memory_size < SHARED_MEMORY_NEEDED {
        missing.push(format!(
            "{SHARED_MEMORY_NEEDED} bytes of workgroup memory (has {})",
            p.limits.max_compute_shared_memory_size
        ));
    }
    if missing.is_empty() { Ok(()) } else { Err(missing) }
}

fn reports(instance: &ash::Instance) -> Result<Vec<(vk::PhysicalDevice, DeviceReport)>> {
    // SAFETY: plain query.
    let pds = unsafe { instance.enumerate_physical_devices()? };
    Ok(pds
        .into_iter()
        .enumerate()
        .map(|(index, pd)| {
            let missing = check(instance, pd).err().unwrap_or_default();
            (pd, DeviceReport { index, info: device_info(instance, pd), missing })
        })
        .collect())
}

pub(crate) fn pick(instance: &ash::Instance, wanted: Option<&str>) -> Result<vk::PhysicalDevice> {
    let all = reports(instance)?;
    if all.is_empty() {
        return Err(Error::NoDevice);
    }
    let chosen = match wanted.map(str::trim).filter(|w| !w.is_empty()) {
        Some(w) => {
            let found = match w.parse::<usize>() {
                Ok(i) => all.iter().find(|(_, r)| r.index == i),
                Err(_) => {
                    let lw = w.to_lowercase();
                    all.iter().find(|(_, r)| r.info.name.to_lowercase().contains(&lw))
                }
            };
            found.ok_or_else(|| Error::DeviceNotFound {
                wanted: w.into(),
                available: all.iter().map(|(_, r)| format!("{}: {}", r.index, r.info.name)).collect::<Vec<_>>().join("; "),
            })?
        }
        None => {
            let usable: Vec<_> = all.iter().filter(|(_, r)| r.missing.is_empty()).collect();
            let best = usable.iter().max_by_key(|(pd, r)| {
                // SAFETY: plain query.
                let t = unsafe { instance.get_physical_device_properties(*pd) }.device_type;
                (kind_rank(t), std::cmp::Reverse(r.index))
            });
            match best {
                Some(b) => b,
                None => &all[0],
            }
        }
    };
    if !chosen.1.missing.is_empty() {
        return Err(Error::MissingFeatures { device: chosen.1.info.name.clone(), missing: chosen.1.missing.clone() });
    }
    Ok(chosen.0)
}

/// Every Vulkan device on this machine with what the engine would miss on it.
pub fn list_devices() -> Result<Vec<DeviceReport>> {
    let entry = super::load_entry()?;
    let instance = super::create_instance(&entry, false, false)?;
    let r = reports(&instance);
    // SAFETY: nothing else was created from this instance.
    unsafe { instance.destroy_instance(None) };
    Ok(r?.into_iter().map(|(_, r)| r).collect())
}

#[cfg(test)]
mod tests {
    use super::mesa_major;

    #[test]
    fn mesa_major_reads_the_driver_info() {
        assert_eq!(mesa_major("Mesa 22.3.6 (LLVM 15.0.6)"), Some(22));
        assert_eq!(mesa_major("Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)"), Some(25));
        assert_eq!(mesa_major("535.104.05"), None);
    }
}
