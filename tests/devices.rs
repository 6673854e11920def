//! Device selection by index and name, the error for an unknown device, and running on a host
//! application's own Vulkan device without owning it.
use persona_engine::device::ash::vk;
use persona_engine::device::list_devices;
use persona_engine::synth::body_cloud;
use persona_engine::Camera;
use persona_engine::{Device, DeviceOptions, Error, GpuGaussians, RenderSettings, Renderer};
use persona_tests::assert_clean;
use persona_tests::host::HostVulkan;

#[test]
fn devices_are_listed_and_picked_by_index_or_name() {
    persona_tests::vulkan_turn();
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

/// What a game engine does: its own instance (validation on), device and queue; the engine
/// renders on them and, when dropped, leaves them alive.
#[test]
fn runs_on_a_host_device_without_owning_it() {
    let host = HostVulkan::new();
    for _ in 0..2 {
        let dev = Device::from_external(host.external()).unwrap();
        let g = GpuGaussians::upload(&dev, &body_cloud(5000, 2)).unwrap();
        let mut r = Renderer::new(&dev).unwrap();
        let fwd = r.render(&g, &Camera::framing(64, 64), &RenderSettings::persona(3), false).unwrap();
        assert!(fwd.images().unwrap().alpha.iter().any(|&a| a > 0.5));
    }
    // The engine is gone; the host's device still works.
    // SAFETY: plain Vulkan calls on the host's live device.
    unsafe {
        host.device.device_wait_idle().unwrap();
        let pool = host.device.create_command_pool(&vk::CommandPoolCreateInfo::default().queue_family_index(host.family), None).unwrap();
        host.device.destroy_command_pool(pool, None);
    }
    assert_eq!(host.destroy(), 0, "validation messages on the host device");
}
