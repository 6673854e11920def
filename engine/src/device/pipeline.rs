//! Compute pipelines, built on first use per (kernel, specialization constants) and cached.
use crate::Result;
use ash::vk;
use persona_kernels::Kernel;
use std::collections::HashMap;

#[derive(Clone, Copy)]
pub(crate) struct Pipeline {
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    /// Set 0 of uniform buffers, pushed at record time (null when the kernel has none).
    pub set_layout: vk::DescriptorSetLayout,
}

#[derive(Default)]
pub(crate) struct Cache {
    map: HashMap<(&'static str, Vec<(u32, u32)>), (Pipeline, vk::ShaderModule)>,
}

impl Cache {
    pub fn get(&mut self, device: &ash::Device, kernel: &Kernel, spec: &[(u32, u32)]) -> Result<Pipeline> {
        let key = (kernel.name(), spec.to_vec());
        if let Some((p, _)) = self.map.get(&key) {
            return Ok(*p);
        }
        let words = ash::util::read_spv(&mut std::io::Cursor::new(kernel.spirv)).expect("SPIR-V from build.rs");
        // SAFETY: valid SPIR-V produced by shaderc at build time.
        let module = unsafe { device.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&words), None)? };
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .offset(0)
            .size(kernel.push_size)];
        let ubos = kernel.uniform_buffers + kernel.storage_images + kernel.texel_buffers;
        let mut set_layout = vk::DescriptorSetLayout::null();
        if ubos > 0 {
            let bindings: Vec<vk::DescriptorSetLayoutBinding> = (0..ubos)
                .map(|b| {
                    let ty = if b < kernel.uniform_buffers {
                        vk::DescriptorType::UNIFORM_BUFFER
                    } else if b < kernel.uniform_buffers + kernel.storage_images {
                        vk::DescriptorType::STORAGE_IMAGE
                    } else {
                        vk::DescriptorType::UNIFORM_TEXEL_BUFFER
                    };
                    vk::DescriptorSetLayoutBinding::default()
                        .binding(b)
                        .descriptor_type(ty)
                        .descriptor_count(1)
                        .stage_flags(vk::ShaderStageFlags::COMPUTE)
                })
                .collect();
            let ci = vk::DescriptorSetLayoutCreateInfo::default()
                .flags(vk::DescriptorSetLayoutCreateFlags::PUSH_DESCRIPTOR_KHR)
                .bindings(&bindings);
            // SAFETY: valid create info; VK_KHR_push_descriptor is enabled on the device.
            set_layout = unsafe { device.create_descriptor_set_layout(&ci, None)? };
        }
        let set_layouts = [set_layout];
        let li = vk::PipelineLayoutCreateInfo::default()
            .push_constant_ranges(if kernel.push_size > 0 { &ranges } else { &[] })
            .set_layouts(if ubos > 0 { &set_layouts } else { &[] });
        // SAFETY: valid create info.
        let layout = unsafe { device.create_pipeline_layout(&li, None)? };
        let entries: Vec<vk::SpecializationMapEntry> = (0..spec.len() as u32)
            .map(|i| vk::SpecializationMapEntry { constant_id: spec[i as usize].0, offset: i * 4, size: 4 })
            .collect();
        let values: Vec<u32> = spec.iter().map(|s| s.1).collect();
        let spec_bytes: &[u8] = bytemuck::cast_slice(&values);
        let spec_info = vk::SpecializationInfo::default().map_entries(&entries).data(spec_bytes);
        let mut stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main");
        if !spec.is_empty() {
            stage = stage.specialization_info(&spec_info);
        }
        let ci = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(layout)];
        // SAFETY: valid create info; module and layout are live.
        let pipeline = unsafe { device.create_compute_pipelines(vk::PipelineCache::null(), &ci, None) }
            .map_err(|(_, e)| e)?[0];
        let p = Pipeline { pipeline, layout, set_layout };
        self.map.insert(key, (p, module));
        Ok(p)
    }

    /// # Safety
    /// No pipeline may be in use by the GPU.
    pub unsafe fn destroy(&mut self, device: &ash::Device) {
        for (_, (p, m)) in self.map.drain() {
            // SAFETY: per the caller's guarantee.
            unsafe {
                device.destroy_pipeline(p.pipeline, None);
                device.destroy_pipeline_layout(p.layout, None);
                if p.set_layout != vk::DescriptorSetLayout::null() {
                    device.destroy_descriptor_set_layout(p.set_layout, None);
                }
                device.destroy_shader_module(m, None);
            }
        }
    }
}
