//! Embedding as a game engine would, through the library API (the C ABI's test is
//! `ci/c-example.sh`): the host's device, storage images and timeline semaphore; two frames in
//! flight rendered into two images; the images equal what the engine renders into its buffers.
use persona_engine::device::ash::vk;
use persona_engine::animation::builtin::builtin;
use persona_engine::animation::player::{ImageTarget, Player};
use persona_engine::avatar::Avatar;
use persona_engine::body::procedural::procedural_body;
use persona_engine::{Camera, Device};
use persona_tests::host::HostVulkan;

#[test]
fn two_frames_in_flight_render_into_host_images_with_a_timeline_semaphore() {
    let (w, h) = (96u32, 80u32);
    let host = HostVulkan::new();
    // SAFETY (whole test): plain Vulkan set-up, use and tear-down in the order the spec
    // requires, playing the host application.
    unsafe {
        let (device, queue, family) = (&host.device, host.queue, host.family);
        // Two storage images (RGBA8 and RGBA16F), a readback buffer, a timeline semaphore.
        let formats = [(vk::Format::R8G8B8A8_UNORM, 4u64), (vk::Format::R16G16B16A16_SFLOAT, 8)];
        let mut images = Vec::new();
        for (format, _) in formats {
            let image = device
                .create_image(
                    &vk::ImageCreateInfo::default()
                        .image_type(vk::ImageType::TYPE_2D)
                        .format(format)
                        .extent(vk::Extent3D { width: w, height: h, depth: 1 })
                        .mip_levels(1)
                        .array_layers(1)
                        .samples(vk::SampleCountFlags::TYPE_1)
                        .tiling(vk::ImageTiling::OPTIMAL)
                        .usage(vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC),
                    None,
                )
                .unwrap();
            let req = device.get_image_memory_requirements(image);
            let mem = device.allocate_memory(&vk::MemoryAllocateInfo::default().allocation_size(req.size).memory_type_index(host.memory_type(req.memory_type_bits, vk::MemoryPropertyFlags::DEVICE_LOCAL)), None).unwrap();
            device.bind_image_memory(image, mem, 0).unwrap();
            let range = vk::ImageSubresourceRange { aspect_mask: vk::ImageAspectFlags::COLOR, base_mip_level: 0, level_count: 1, base_array_layer: 0, layer_count: 1 };
            let view = device.create_image_view(&vk::ImageViewCreateInfo::default().image(image).view_type(vk::ImageViewType::TYPE_2D).format(format).subresource_range(range), None).unwrap();
            images.push((image, mem, view));
        }
        let px = (w * h) as u64;
        let offsets = [0, px * formats[0].1];
        let readback = device.create_buffer(&vk::BufferCreateInfo::default().size(px * (formats[0].1 + formats[1].1)).usage(vk::BufferUsageFlags::TRANSFER_DST), None).unwrap();
        let req = device.get_buffer_memory_requirements(readback);
        let visible = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let readback_mem = device.allocate_memory(&vk::MemoryAllocateInfo::default().allocation_size(req.size).memory_type_index(host.memory_type(req.memory_type_bits, visible)), None).unwrap();
        device.bind_buffer_memory(readback, readback_mem, 0).unwrap();
        let mut ty = vk::SemaphoreTypeCreateInfo::default().semaphore_type(vk::SemaphoreType::TIMELINE);
        let timeline = device.create_semaphore(&vk::SemaphoreCreateInfo::default().push_next(&mut ty), None).unwrap();

        let want: Vec<Vec<f32>>;
        {
            let dev = Device::from_external(host.external()).unwrap();
            let body = procedural_body();
            let mut player = Player::new(&dev, Avatar::build(&body.model, &body.parts, &[]).unwrap(), [1.0, 1.0, 1.0]).unwrap();
            player.set_frames_in_flight(2);
            let motion = builtin("dance", 8).unwrap();
            let cam = Camera::orbit(w, h, 0.4);
            // What the frames are, rendered into the engine's buffers (this also sizes them).
            want = [2usize, 6].iter().map(|&i| player.render(&motion.frames[i], &cam, false).unwrap().0.images().unwrap().features).collect();
            // Both frames submitted before either is waited for: frame 2 waits on frame 1's value.
            let mut pending = Vec::new();
            for (k, &i) in [2usize, 6].iter().enumerate() {
                let (image, _, view) = images[k];
                let target = ImageTarget { image, view, format: formats[k].0, layout: vk::ImageLayout::UNDEFINED, final_layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL, width: w, height: h };
                let waits: Vec<(vk::Semaphore, u64)> = if k == 0 { vec![] } else { vec![(timeline, k as u64)] };
                pending.push(player.submit_to(&motion.frames[i], &cam, false, Some(&target), &waits, &[(timeline, k as u64 + 1)]).unwrap());
            }
            // The host waits on the semaphore, never on the device.
            let values = [2u64];
            device.wait_semaphores(&vk::SemaphoreWaitInfo::default().semaphores(&[timeline]).values(&values), u64::MAX).unwrap();
            for p in pending {
                let (_, complete) = p.finish(&mut player).unwrap();
                assert!(complete, "a sized frame does not overflow");
            }
            assert!(dev.validation_messages().is_empty());
        }

        // The host copies both images out after value 2.
        let pool = device.create_command_pool(&vk::CommandPoolCreateInfo::default().queue_family_index(family), None).unwrap();
        let cmd = device.allocate_command_buffers(&vk::CommandBufferAllocateInfo::default().command_pool(pool).command_buffer_count(1)).unwrap()[0];
        device.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default()).unwrap();
        for (k, (image, _, _)) in images.iter().enumerate() {
            let region = vk::BufferImageCopy::default()
                .buffer_offset(offsets[k])
                .image_subresource(vk::ImageSubresourceLayers { aspect_mask: vk::ImageAspectFlags::COLOR, mip_level: 0, base_array_layer: 0, layer_count: 1 })
                .image_extent(vk::Extent3D { width: w, height: h, depth: 1 });
            device.cmd_copy_image_to_buffer(cmd, *image, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, readback, &[region]);
        }
        device.end_command_buffer(cmd).unwrap();
        let (wait, signal) = ([2u64], [3u64]);
        let mut tsi = vk::TimelineSemaphoreSubmitInfo::default().wait_semaphore_values(&wait).signal_semaphore_values(&signal);
        let cmds = [cmd];
        let sems = [timeline];
        let stages = [vk::PipelineStageFlags::TRANSFER];
        let si = vk::SubmitInfo::default().wait_semaphores(&sems).wait_dst_stage_mask(&stages).command_buffers(&cmds).signal_semaphores(&sems).push_next(&mut tsi);
        device.queue_submit(queue, &[si], vk::Fence::null()).unwrap();
        device.wait_semaphores(&vk::SemaphoreWaitInfo::default().semaphores(&sems).values(&signal), u64::MAX).unwrap();
        let ptr = device.map_memory(readback_mem, 0, vk::WHOLE_SIZE, vk::MemoryMapFlags::empty()).unwrap() as *const u8;
        let got = std::slice::from_raw_parts(ptr, (px * (formats[0].1 + formats[1].1)) as usize).to_vec();
        device.unmap_memory(readback_mem);
        let half = |b: &[u8]| {
            let h = u16::from_le_bytes([b[0], b[1]]) as u32;
            let (e, m) = ((h >> 10) & 31, h & 1023);
            let v = if e == 0 { m as f32 / 1024.0 * 2f32.powi(-14) } else { (1.0 + m as f32 / 1024.0) * 2f32.powi(e as i32 - 15) };
            if h & 0x8000 != 0 { -v } else { v }
        };
        let (mut worst8, mut worst16) = (0i32, 0f32);
        for p in 0..px as usize {
            for c in 0..3 {
                let e = want[0][3 * p + c].clamp(0.0, 1.0);
                worst8 = worst8.max((got[4 * p + c] as i32 - (e * 255.0).round() as i32).abs());
                let e = want[1][3 * p + c].clamp(0.0, 1.0);
                worst16 = worst16.max((half(&got[offsets[1] as usize + 8 * p + 2 * c..]) - e).abs());
            }
        }
        assert!(worst8 <= 1, "RGBA8 frame differs from the engine's render by {worst8}/255");
        assert!(worst16 <= 1e-3, "RGBA16F frame differs from the engine's render by {worst16}");
        assert!(want[0] != want[1], "the two frames show different poses");

        device.destroy_command_pool(pool, None);
        device.destroy_semaphore(timeline, None);
        device.destroy_buffer(readback, None);
        device.free_memory(readback_mem, None);
        for (image, mem, view) in images {
            device.destroy_image_view(view, None);
            device.destroy_image(image, None);
            device.free_memory(mem, None);
        }
    }
    assert_eq!(host.destroy(), 0, "validation messages on the host device");
}
