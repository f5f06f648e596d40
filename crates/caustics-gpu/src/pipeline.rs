//! Compute pipelines from committed SPIR-V.
//!
//! Inputs: SPIR-V bytes (`include_bytes!` of `shaders/spirv/<pass>/<name>.comp.spv`), a push
//! constant size and descriptor set layouts. Outputs: a named [`ComputePipeline`] built
//! through the context's pipeline cache, destroyed when dropped.

use std::sync::Arc;

use ash::vk;

use crate::context::{Context, Shared};
use crate::error::{GpuError, Result, VkContext};

/// What a compute pipeline is made from.
#[derive(Clone, Copy, Debug)]
pub struct ComputePipelineDesc<'a> {
    /// Debug name, a lowercase phrase ("fill squares").
    pub name: &'a str,
    /// SPIR-V bytes as compiled by `cargo xtask shaders`.
    pub spirv: &'a [u8],
    /// Bytes of push constants the shader reads (0 for none), visible to the compute stage.
    pub push_constant_bytes: u32,
    /// Descriptor set layouts, set 0 first (empty for buffer-device-address shaders).
    pub set_layouts: &'a [vk::DescriptorSetLayout],
}

/// A compute pipeline and its layout.
pub struct ComputePipeline {
    shared: Arc<Shared>,
    pipeline: vk::Pipeline,
    layout: vk::PipelineLayout,
    push_constant_bytes: u32,
    name: String,
}

impl ComputePipeline {
    pub fn raw(&self) -> vk::Pipeline {
        self.pipeline
    }

    pub fn layout(&self) -> vk::PipelineLayout {
        self.layout
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Binds the pipeline, pushes `push` (which must be exactly the declared push-constant
    /// size, else nothing is recorded and an error returned) and dispatches `groups`.
    pub fn dispatch<P: bytemuck::Pod>(
        &self,
        cmd: vk::CommandBuffer,
        push: &P,
        groups: [u32; 3],
    ) -> Result<()> {
        let bytes = bytemuck::bytes_of(push);
        if bytes.len() as u32 != self.push_constant_bytes {
            return Err(GpuError::Invalid(format!(
                "pipeline `{}` takes {} bytes of push constants, got {}",
                self.name,
                self.push_constant_bytes,
                bytes.len()
            )));
        }
        let d = &self.shared.device;
        self.shared.log_push(&self.name, bytes);
        // SAFETY: `cmd` is recording on this device.
        unsafe {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.pipeline);
            if !bytes.is_empty() {
                d.cmd_push_constants(cmd, self.layout, vk::ShaderStageFlags::COMPUTE, 0, bytes);
            }
            d.cmd_dispatch(cmd, groups[0], groups[1], groups[2]);
        }
        Ok(())
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        // SAFETY: every submission through the context is waited for, so it is unused.
        unsafe {
            self.shared.device.destroy_pipeline(self.pipeline, None);
            self.shared
                .device
                .destroy_pipeline_layout(self.layout, None);
        }
    }
}

impl Context {
    /// Builds a compute pipeline with entry point `main`.
    pub fn create_compute_pipeline(
        &self,
        desc: &ComputePipelineDesc<'_>,
    ) -> Result<ComputePipeline> {
        let name = desc.name;
        let code = ash::util::read_spv(&mut std::io::Cursor::new(desc.spirv)).map_err(|e| {
            GpuError::Invalid(format!(
                "the SPIR-V of `{name}` is malformed ({e}): rerun `cargo xtask shaders`"
            ))
        })?;
        if !desc.push_constant_bytes.is_multiple_of(4) {
            return Err(GpuError::Invalid(format!(
                "pipeline `{name}`: push constants must be a multiple of 4 bytes, got {}",
                desc.push_constant_bytes
            )));
        }
        let d = self.device();
        // SAFETY: `code` is SPIR-V words; the module is destroyed once the pipeline exists.
        let module = unsafe {
            d.create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None)
        }
        .what(format!("creating the shader module of `{name}`"))?;
        self.set_name(module, &format!("{name} shader"));
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::COMPUTE)
            .size(desc.push_constant_bytes)];
        let ranges: &[vk::PushConstantRange] = if desc.push_constant_bytes > 0 {
            &ranges
        } else {
            &[]
        };
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(desc.set_layouts)
            .push_constant_ranges(ranges);
        let layout = match unsafe { d.create_pipeline_layout(&layout_info, None) } {
            Ok(l) => l,
            Err(result) => {
                unsafe { d.destroy_shader_module(module, None) };
                return Err(GpuError::Vulkan {
                    what: format!("creating the pipeline layout of `{name}`"),
                    result,
                });
            }
        };
        self.set_name(layout, &format!("{name} layout"));
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main");
        let info = vk::ComputePipelineCreateInfo::default()
            .stage(stage)
            .layout(layout);
        let result = unsafe { d.create_compute_pipelines(self.pipeline_cache(), &[info], None) };
        unsafe { d.destroy_shader_module(module, None) };
        let pipeline = match result {
            Ok(p) => p[0],
            Err((_, result)) => {
                unsafe { d.destroy_pipeline_layout(layout, None) };
                return Err(GpuError::Vulkan {
                    what: format!("creating compute pipeline `{name}`"),
                    result,
                });
            }
        };
        self.set_name(pipeline, name);
        Ok(ComputePipeline {
            shared: self.shared.clone(),
            pipeline,
            layout,
            push_constant_bytes: desc.push_constant_bytes,
            name: name.to_string(),
        })
    }
}
