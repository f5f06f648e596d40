//! Graphics pipelines from committed SPIR-V, for dynamic rendering.
//!
//! Inputs: a [`GraphicsPipelineDesc`]: SPIR-V of the vertex stage, optional tessellation
//! control + evaluation, geometry and fragment stages (`include_bytes!` of
//! `shaders/spirv/<pass>/<name>.<stage>.spv`), vertex input, primitive topology (patch lists
//! with tessellation), rasterisation state, push constants, descriptor set layouts, colour
//! attachment formats with optional blending (additive for beams) and an optional depth
//! attachment. Outputs: a named [`GraphicsPipeline`] built through the context's pipeline
//! cache, destroyed when dropped.
//!
//! Fixed choices: entry point `main` in every stage; viewport and scissor are dynamic (one
//! each, set by [`crate::Recorder::begin_rendering`]); one sample; filled polygons; push
//! constants are one range from offset 0 visible to every stage the pipeline has.

use std::sync::Arc;

use ash::vk;

use crate::context::{Context, Shared};
use crate::error::{GpuError, Result, VkContext};

/// The tessellation stages and the patch size they take.
#[derive(Clone, Copy, Debug)]
pub struct Tessellation<'a> {
    pub control: &'a [u8],
    pub evaluation: &'a [u8],
    /// Control points per patch, 1 to the device's `maxTessellationPatchSize` (32 or more).
    pub patch_control_points: u32,
}

/// How a colour attachment combines the fragment's output with what it holds.
#[derive(Clone, Copy, Debug)]
pub enum Blend {
    /// `dst + src` in every channel: accumulation of in-scattered light by the beams.
    Additive,
    /// `src * src.a + dst * (1 - src.a)`, alpha likewise: ordinary transparency.
    Alpha,
    /// Any other state; `blend_enable` and the write mask are taken as given.
    Custom(vk::PipelineColorBlendAttachmentState),
}

impl Blend {
    fn state(self) -> vk::PipelineColorBlendAttachmentState {
        use vk::BlendFactor as F;
        let base = vk::PipelineColorBlendAttachmentState::default()
            .blend_enable(true)
            .color_blend_op(vk::BlendOp::ADD)
            .alpha_blend_op(vk::BlendOp::ADD)
            .color_write_mask(vk::ColorComponentFlags::RGBA);
        match self {
            Blend::Additive => base
                .src_color_blend_factor(F::ONE)
                .dst_color_blend_factor(F::ONE)
                .src_alpha_blend_factor(F::ONE)
                .dst_alpha_blend_factor(F::ONE),
            Blend::Alpha => base
                .src_color_blend_factor(F::SRC_ALPHA)
                .dst_color_blend_factor(F::ONE_MINUS_SRC_ALPHA)
                .src_alpha_blend_factor(F::ONE)
                .dst_alpha_blend_factor(F::ONE_MINUS_SRC_ALPHA),
            Blend::Custom(state) => state,
        }
    }
}

/// One colour attachment the pipeline renders to.
#[derive(Clone, Copy, Debug)]
pub struct ColorAttachment {
    pub format: vk::Format,
    /// `None`: the fragment's output replaces the texel.
    pub blend: Option<Blend>,
}

/// The depth attachment and its test.
#[derive(Clone, Copy, Debug)]
pub struct DepthAttachment {
    /// A depth-only format, e.g. `D32_SFLOAT`.
    pub format: vk::Format,
    /// `Some(op)` tests fragments with `op` (`LESS` for depth growing away from the eye);
    /// `None` disables the test.
    pub compare: Option<vk::CompareOp>,
    /// Whether passing fragments write their depth.
    pub write: bool,
}

/// What a graphics pipeline is made from. `Default` gives a triangle list with culling off,
/// counter-clockwise front faces and no stage, attachment or push constant.
#[derive(Clone, Copy, Debug)]
pub struct GraphicsPipelineDesc<'a> {
    /// Debug name, a lowercase phrase ("caustics map").
    pub name: &'a str,
    /// SPIR-V of the vertex shader (required).
    pub vertex: &'a [u8],
    pub tessellation: Option<Tessellation<'a>>,
    pub geometry: Option<&'a [u8]>,
    /// `None` for depth-only pipelines.
    pub fragment: Option<&'a [u8]>,
    pub vertex_bindings: &'a [vk::VertexInputBindingDescription],
    pub vertex_attributes: &'a [vk::VertexInputAttributeDescription],
    /// `PATCH_LIST` exactly when `tessellation` is given.
    pub topology: vk::PrimitiveTopology,
    pub cull_mode: vk::CullModeFlags,
    pub front_face: vk::FrontFace,
    /// Bytes of push constants (0 for none), a multiple of 4, visible to every stage.
    pub push_constant_bytes: u32,
    /// Descriptor set layouts, set 0 first (empty for buffer-device-address shaders).
    pub set_layouts: &'a [vk::DescriptorSetLayout],
    /// Colour attachments, location 0 first.
    pub color_attachments: &'a [ColorAttachment],
    pub depth: Option<DepthAttachment>,
}

impl Default for GraphicsPipelineDesc<'_> {
    fn default() -> Self {
        Self {
            name: "",
            vertex: &[],
            tessellation: None,
            geometry: None,
            fragment: None,
            vertex_bindings: &[],
            vertex_attributes: &[],
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            cull_mode: vk::CullModeFlags::NONE,
            front_face: vk::FrontFace::COUNTER_CLOCKWISE,
            push_constant_bytes: 0,
            set_layouts: &[],
            color_attachments: &[],
            depth: None,
        }
    }
}

/// A graphics pipeline and its layout.
pub struct GraphicsPipeline {
    shared: Arc<Shared>,
    pipeline: vk::Pipeline,
    layout: vk::PipelineLayout,
    push_constant_bytes: u32,
    push_stages: vk::ShaderStageFlags,
    name: String,
}

impl GraphicsPipeline {
    pub fn raw(&self) -> vk::Pipeline {
        self.pipeline
    }

    pub fn layout(&self) -> vk::PipelineLayout {
        self.layout
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The stages the push constants are visible to (every stage of the pipeline).
    pub fn push_constant_stages(&self) -> vk::ShaderStageFlags {
        self.push_stages
    }

    /// Binds the pipeline.
    pub fn bind(&self, cmd: vk::CommandBuffer) {
        // SAFETY: `cmd` is recording on this device.
        unsafe {
            self.shared.device.cmd_bind_pipeline(
                cmd,
                vk::PipelineBindPoint::GRAPHICS,
                self.pipeline,
            )
        };
    }

    /// Pushes `push`, which must be exactly the declared push-constant size (else nothing is
    /// recorded and an error returned).
    pub fn push<P: bytemuck::Pod>(&self, cmd: vk::CommandBuffer, push: &P) -> Result<()> {
        let bytes = bytemuck::bytes_of(push);
        if bytes.len() as u32 != self.push_constant_bytes {
            return Err(GpuError::Invalid(format!(
                "pipeline `{}` takes {} bytes of push constants, got {}",
                self.name,
                self.push_constant_bytes,
                bytes.len()
            )));
        }
        self.shared.log_push(&self.name, bytes);
        if !bytes.is_empty() {
            // SAFETY: `cmd` is recording; the range matches the layout's.
            unsafe {
                self.shared
                    .device
                    .cmd_push_constants(cmd, self.layout, self.push_stages, 0, bytes)
            };
        }
        Ok(())
    }
}

impl Drop for GraphicsPipeline {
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

/// Shader modules destroyed when the builder is done with them, on every path.
struct Modules<'a> {
    device: &'a ash::Device,
    modules: Vec<vk::ShaderModule>,
}

impl Drop for Modules<'_> {
    fn drop(&mut self) {
        for m in self.modules.drain(..) {
            // SAFETY: modules are only needed while the pipeline is created.
            unsafe { self.device.destroy_shader_module(m, None) };
        }
    }
}

/// Whether `format`'s optimal-tiling features contain `want`.
fn format_has(ctx: &Context, format: vk::Format, want: vk::FormatFeatureFlags) -> bool {
    // SAFETY: a plain query on this instance's physical device.
    let props = unsafe {
        ctx.instance()
            .get_physical_device_format_properties(ctx.physical_device(), format)
    };
    props.optimal_tiling_features.contains(want)
}

impl Context {
    /// Builds a graphics pipeline for dynamic rendering; see the module header.
    pub fn create_graphics_pipeline(
        &self,
        desc: &GraphicsPipelineDesc<'_>,
    ) -> Result<GraphicsPipeline> {
        let name = desc.name;
        let f = self.features();
        let invalid = |msg: String| Err(GpuError::Invalid(format!("pipeline `{name}`: {msg}")));
        let unsupported = |what: &str, hint: &str| {
            Err(GpuError::Unsupported {
                what: format!("{what} (pipeline `{name}`)"),
                hint: hint.to_string(),
            })
        };
        if !f.dynamic_rendering {
            return unsupported(
                "dynamic rendering",
                "the device has neither Vulkan 1.3 nor VK_KHR_dynamic_rendering",
            );
        }
        if desc.vertex.is_empty() {
            return invalid("a vertex shader is required".to_string());
        }
        // SAFETY: a plain query on this instance's physical device.
        let limits = unsafe {
            self.instance()
                .get_physical_device_properties(self.physical_device())
        }
        .limits;
        let patches = desc.topology == vk::PrimitiveTopology::PATCH_LIST;
        if let Some(t) = &desc.tessellation {
            if !f.tessellation_shader {
                return unsupported(
                    "tessellation shaders",
                    "use a device with tessellationShader (lavapipe has it)",
                );
            }
            if !patches {
                return invalid(format!(
                    "tessellation needs topology PATCH_LIST, got {:?}",
                    desc.topology
                ));
            }
            let max = limits.max_tessellation_patch_size;
            if t.patch_control_points == 0 || t.patch_control_points > max {
                return invalid(format!(
                    "{} control points per patch; the device takes 1 to {max}",
                    t.patch_control_points
                ));
            }
        } else if patches {
            return invalid("topology PATCH_LIST needs tessellation stages".to_string());
        }
        if desc.geometry.is_some() && !f.geometry_shader {
            return unsupported(
                "geometry shaders",
                "use a device with geometryShader (lavapipe has it)",
            );
        }
        if !desc.push_constant_bytes.is_multiple_of(4)
            || desc.push_constant_bytes > limits.max_push_constants_size
        {
            return invalid(format!(
                "push constants must be a multiple of 4 bytes and at most {}, got {}",
                limits.max_push_constants_size, desc.push_constant_bytes
            ));
        }
        if desc.color_attachments.len() as u32 > limits.max_color_attachments {
            return invalid(format!(
                "{} colour attachments, the device allows {}",
                desc.color_attachments.len(),
                limits.max_color_attachments
            ));
        }
        for (i, c) in desc.color_attachments.iter().enumerate() {
            if !format_has(self, c.format, vk::FormatFeatureFlags::COLOR_ATTACHMENT) {
                return unsupported(
                    &format!("colour attachment {i} of format {:?}", c.format),
                    "pick a format the device renders to",
                );
            }
            if c.blend.is_some()
                && !format_has(
                    self,
                    c.format,
                    vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND,
                )
            {
                return unsupported(
                    &format!(
                        "blending into colour attachment {i} of format {:?}",
                        c.format
                    ),
                    "pick a format with COLOR_ATTACHMENT_BLEND (e.g. R16G16B16A16_SFLOAT)",
                );
            }
        }
        if let Some(depth) = &desc.depth
            && !format_has(
                self,
                depth.format,
                vk::FormatFeatureFlags::DEPTH_STENCIL_ATTACHMENT,
            )
        {
            return unsupported(
                &format!("depth attachment of format {:?}", depth.format),
                "use D32_SFLOAT or D16_UNORM",
            );
        }

        let d = self.device();
        let mut modules = Modules {
            device: d,
            modules: Vec::new(),
        };
        let mut stages = Vec::new();
        let mut stage_flags = vk::ShaderStageFlags::empty();
        let mut add = |stage: vk::ShaderStageFlags, spirv: &[u8], what: &str| -> Result<()> {
            let module = create_shader_module(self, &format!("{name} {what}"), spirv)?;
            modules.modules.push(module);
            stages.push(
                vk::PipelineShaderStageCreateInfo::default()
                    .stage(stage)
                    .module(module)
                    .name(c"main"),
            );
            stage_flags |= stage;
            Ok(())
        };
        add(vk::ShaderStageFlags::VERTEX, desc.vertex, "vertex shader")?;
        if let Some(t) = &desc.tessellation {
            add(
                vk::ShaderStageFlags::TESSELLATION_CONTROL,
                t.control,
                "tessellation control shader",
            )?;
            add(
                vk::ShaderStageFlags::TESSELLATION_EVALUATION,
                t.evaluation,
                "tessellation evaluation shader",
            )?;
        }
        if let Some(g) = desc.geometry {
            add(vk::ShaderStageFlags::GEOMETRY, g, "geometry shader")?;
        }
        if let Some(fs) = desc.fragment {
            add(vk::ShaderStageFlags::FRAGMENT, fs, "fragment shader")?;
        }

        let ranges = [vk::PushConstantRange::default()
            .stage_flags(stage_flags)
            .size(desc.push_constant_bytes)];
        let ranges: &[vk::PushConstantRange] = if desc.push_constant_bytes > 0 {
            &ranges
        } else {
            &[]
        };
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(desc.set_layouts)
            .push_constant_ranges(ranges);
        // SAFETY: a valid create info; destroyed on the error path below or by `Drop`.
        let layout = unsafe { d.create_pipeline_layout(&layout_info, None) }
            .what(format!("creating the pipeline layout of `{name}`"))?;
        self.set_name(layout, &format!("{name} layout"));

        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(desc.vertex_bindings)
            .vertex_attribute_descriptions(desc.vertex_attributes);
        let input_assembly =
            vk::PipelineInputAssemblyStateCreateInfo::default().topology(desc.topology);
        let tessellation = vk::PipelineTessellationStateCreateInfo::default().patch_control_points(
            desc.tessellation
                .map(|t| t.patch_control_points)
                .unwrap_or(0),
        );
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(desc.cull_mode)
            .front_face(desc.front_face)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let depth_state = match &desc.depth {
            Some(depth) => vk::PipelineDepthStencilStateCreateInfo::default()
                .depth_test_enable(depth.compare.is_some())
                .depth_compare_op(depth.compare.unwrap_or(vk::CompareOp::ALWAYS))
                .depth_write_enable(depth.write)
                .max_depth_bounds(1.0),
            None => vk::PipelineDepthStencilStateCreateInfo::default().max_depth_bounds(1.0),
        };
        let blends: Vec<vk::PipelineColorBlendAttachmentState> = desc
            .color_attachments
            .iter()
            .map(|c| match c.blend {
                Some(b) => b.state(),
                None => vk::PipelineColorBlendAttachmentState::default()
                    .color_write_mask(vk::ColorComponentFlags::RGBA),
            })
            .collect();
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&blends);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let color_formats: Vec<vk::Format> =
            desc.color_attachments.iter().map(|c| c.format).collect();
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(&color_formats)
            .depth_attachment_format(
                desc.depth
                    .map(|d| d.format)
                    .unwrap_or(vk::Format::UNDEFINED),
            );
        let mut info = vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&input_assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth_state)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout)
            .push_next(&mut rendering);
        if desc.tessellation.is_some() {
            info = info.tessellation_state(&tessellation);
        }
        // SAFETY: every pointer in `info` lives until the call returns; the modules are
        // destroyed after it by `modules`.
        let result = unsafe { d.create_graphics_pipelines(self.pipeline_cache(), &[info], None) };
        drop(modules);
        let pipeline = match result {
            Ok(p) => p[0],
            Err((_, result)) => {
                unsafe { d.destroy_pipeline_layout(layout, None) };
                return Err(GpuError::Vulkan {
                    what: format!("creating graphics pipeline `{name}`"),
                    result,
                });
            }
        };
        self.set_name(pipeline, name);
        Ok(GraphicsPipeline {
            shared: self.shared.clone(),
            pipeline,
            layout,
            push_constant_bytes: desc.push_constant_bytes,
            push_stages: stage_flags,
            name: name.to_string(),
        })
    }
}

/// A named shader module from SPIR-V bytes; a malformed module names the fix.
pub(crate) fn create_shader_module(
    ctx: &Context,
    name: &str,
    spirv: &[u8],
) -> Result<vk::ShaderModule> {
    let code = ash::util::read_spv(&mut std::io::Cursor::new(spirv)).map_err(|e| {
        GpuError::Invalid(format!(
            "the SPIR-V of `{name}` is malformed ({e}): rerun `cargo xtask shaders`"
        ))
    })?;
    if code.is_empty() {
        return Err(GpuError::Invalid(format!(
            "the SPIR-V of `{name}` is empty: rerun `cargo xtask shaders`"
        )));
    }
    // SAFETY: `code` is SPIR-V words; the caller destroys the module.
    let module = unsafe {
        ctx.device()
            .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None)
    }
    .what(format!("creating shader module `{name}`"))?;
    ctx.set_name(module, name);
    Ok(module)
}
