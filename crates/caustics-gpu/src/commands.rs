//! Recording helpers: the [`Recorder`] handle, access kinds and barriers, dynamic rendering,
//! image-to-buffer copies and debug labels.
//!
//! Inputs: a command buffer in the recording state and the images and buffers it touches.
//! Outputs: commands recorded into that buffer; nothing is submitted here.
//!
//! Synchronisation is described by [`Access`], one value per way a resource is used (after
//! vk-sync, which kajiya uses): a barrier goes from the access of the last use to that of the
//! next, and the stages, access masks and image layouts follow from the two. Barriers use
//! `vkCmdPipelineBarrier` (no synchronization2), so they work on Vulkan 1.2 as well.

use std::sync::Arc;

use ash::vk;

use crate::buffer::Buffer;
use crate::context::{Context, DynamicRendering, Shared};
use crate::error::{GpuError, Result};
use crate::image::Image;

/// One way a buffer or image is used; see the module header.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Access {
    /// Not used yet (a new image, layout `UNDEFINED`): as a source, nothing to wait for.
    Nothing,
    /// Colour attachment of a rendering, read (blending) and written.
    ColorAttachment,
    /// Depth attachment of a rendering, tested and written.
    DepthAttachment,
    /// Source of a copy.
    TransferRead,
    /// Destination of a copy or clear.
    TransferWrite,
    /// Read by shaders of any stage, any pipeline (sampled image, storage buffer loads);
    /// images in `SHADER_READ_ONLY_OPTIMAL`.
    ShaderRead,
    /// Read and written by shaders of any stage (storage images and buffers); images in
    /// `GENERAL`.
    ShaderReadWrite,
    /// Buffers only: vertex attributes and indices of draws.
    VertexInput,
    /// Read by the host through a mapping.
    HostRead,
    /// Written by the host through a mapping.
    HostWrite,
}

impl Access {
    /// The pipeline stages of this access.
    pub fn stages(self) -> vk::PipelineStageFlags {
        use vk::PipelineStageFlags as S;
        match self {
            Access::Nothing => S::TOP_OF_PIPE,
            Access::ColorAttachment => S::COLOR_ATTACHMENT_OUTPUT,
            Access::DepthAttachment => S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            Access::TransferRead | Access::TransferWrite => S::TRANSFER,
            // Any later shader may read: graphics, compute or ray tracing. ALL_COMMANDS names
            // them all without requiring the tessellation, geometry or ray-tracing features.
            Access::ShaderRead | Access::ShaderReadWrite => S::ALL_COMMANDS,
            Access::VertexInput => S::VERTEX_INPUT,
            Access::HostRead | Access::HostWrite => S::HOST,
        }
    }

    /// The memory accesses of this use.
    pub fn access(self) -> vk::AccessFlags {
        use vk::AccessFlags as A;
        match self {
            Access::Nothing => A::empty(),
            Access::ColorAttachment => A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
            Access::DepthAttachment => {
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE
            }
            Access::TransferRead => A::TRANSFER_READ,
            Access::TransferWrite => A::TRANSFER_WRITE,
            Access::ShaderRead => A::SHADER_READ,
            Access::ShaderReadWrite => A::SHADER_READ | A::SHADER_WRITE,
            Access::VertexInput => A::VERTEX_ATTRIBUTE_READ | A::INDEX_READ,
            Access::HostRead => A::HOST_READ,
            Access::HostWrite => A::HOST_WRITE,
        }
    }

    /// The writes among [`Access::access`]: only writes need to be made available.
    fn writes(self) -> vk::AccessFlags {
        use vk::AccessFlags as A;
        self.access()
            & (A::COLOR_ATTACHMENT_WRITE
                | A::DEPTH_STENCIL_ATTACHMENT_WRITE
                | A::TRANSFER_WRITE
                | A::SHADER_WRITE
                | A::HOST_WRITE)
    }

    /// The image layout of this access, `None` for buffer-only accesses.
    pub fn layout(self) -> Option<vk::ImageLayout> {
        use vk::ImageLayout as L;
        Some(match self {
            Access::Nothing => L::UNDEFINED,
            Access::ColorAttachment => L::COLOR_ATTACHMENT_OPTIMAL,
            // The combined layout is valid for depth-only formats without the
            // separateDepthStencilLayouts feature.
            Access::DepthAttachment => L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
            Access::TransferRead => L::TRANSFER_SRC_OPTIMAL,
            Access::TransferWrite => L::TRANSFER_DST_OPTIMAL,
            Access::ShaderRead => L::SHADER_READ_ONLY_OPTIMAL,
            Access::ShaderReadWrite | Access::HostRead | Access::HostWrite => L::GENERAL,
            Access::VertexInput => return None,
        })
    }
}

/// An image moving from one use to the next.
#[derive(Clone, Copy)]
pub struct ImageBarrier<'a> {
    pub image: &'a Image,
    pub from: Access,
    pub to: Access,
    /// Throw the contents away (old layout `UNDEFINED`) while still waiting for the previous
    /// use, e.g. a render target that is cleared next but was read by the previous frame.
    pub discard: bool,
}

impl<'a> ImageBarrier<'a> {
    /// A barrier that keeps the contents.
    pub fn new(image: &'a Image, from: Access, to: Access) -> Self {
        Self {
            image,
            from,
            to,
            discard: false,
        }
    }

    /// A barrier that discards the contents; see [`ImageBarrier::discard`].
    pub fn discard(image: &'a Image, from: Access, to: Access) -> Self {
        Self {
            image,
            from,
            to,
            discard: true,
        }
    }
}

/// A buffer moving from one use to the next (the whole buffer).
#[derive(Clone, Copy)]
pub struct BufferBarrier<'a> {
    pub buffer: &'a Buffer,
    pub from: Access,
    pub to: Access,
}

impl<'a> BufferBarrier<'a> {
    pub fn new(buffer: &'a Buffer, from: Access, to: Access) -> Self {
        Self { buffer, from, to }
    }
}

/// A colour attachment of a rendering: cleared to `clear` (float channels) or, with `None`,
/// loaded. It is always stored.
#[derive(Clone, Copy)]
pub struct ColorTarget<'a> {
    pub image: &'a Image,
    pub clear: Option<[f32; 4]>,
}

/// The depth attachment of a rendering: cleared to `clear` or, with `None`, loaded. It is
/// always stored.
#[derive(Clone, Copy)]
pub struct DepthTarget<'a> {
    pub image: &'a Image,
    pub clear: Option<f32>,
}

/// The attachments of one dynamic rendering, all of the same extent, which becomes the
/// render area, viewport and scissor.
#[derive(Clone, Copy)]
pub struct Rendering<'a> {
    /// Lowercase phrase used in error messages ("caustics map").
    pub name: &'a str,
    pub colors: &'a [ColorTarget<'a>],
    pub depth: Option<DepthTarget<'a>>,
}

/// A cheap, cloneable handle that records commands on the context's device. Passes keep one
/// so that `record` needs only the command buffer; like every object made by the context it
/// keeps the device alive.
#[derive(Clone)]
pub struct Recorder {
    shared: Arc<Shared>,
}

impl Context {
    /// A recording handle for this context's device.
    pub fn recorder(&self) -> Recorder {
        Recorder {
            shared: self.shared.clone(),
        }
    }
}

impl Recorder {
    /// The ash device, for commands this handle has no helper for (draws, binds).
    pub fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    /// Opens a debug label (a no-op without VK_EXT_debug_utils).
    pub fn begin_label(&self, cmd: vk::CommandBuffer, name: &str) {
        self.shared.begin_label(cmd, name);
    }

    /// Closes the innermost debug label.
    pub fn end_label(&self, cmd: vk::CommandBuffer) {
        self.shared.end_label(cmd);
    }

    /// Records one pipeline barrier for every image and buffer given. Fails, recording
    /// nothing, when an image is given a buffer-only access or a discarding barrier to
    /// [`Access::Nothing`].
    pub fn barrier(
        &self,
        cmd: vk::CommandBuffer,
        images: &[ImageBarrier<'_>],
        buffers: &[BufferBarrier<'_>],
    ) -> Result<()> {
        let mut src = vk::PipelineStageFlags::empty();
        let mut dst = vk::PipelineStageFlags::empty();
        let mut image_barriers = Vec::with_capacity(images.len());
        for b in images {
            let name = b.image.name();
            let (Some(old), Some(new)) = (b.from.layout(), b.to.layout()) else {
                return Err(GpuError::Invalid(format!(
                    "image `{name}`: a barrier from {:?} to {:?} names a buffer-only access",
                    b.from, b.to
                )));
            };
            if b.to == Access::Nothing {
                return Err(GpuError::Invalid(format!(
                    "image `{name}`: no barrier can move an image back to Access::Nothing"
                )));
            }
            src |= b.from.stages();
            dst |= b.to.stages();
            image_barriers.push(
                vk::ImageMemoryBarrier::default()
                    .src_access_mask(b.from.writes())
                    .dst_access_mask(b.to.access())
                    .old_layout(if b.discard {
                        vk::ImageLayout::UNDEFINED
                    } else {
                        old
                    })
                    .new_layout(new)
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .image(b.image.raw())
                    .subresource_range(b.image.subresource_range()),
            );
        }
        let buffer_barriers: Vec<vk::BufferMemoryBarrier> = buffers
            .iter()
            .map(|b| {
                src |= b.from.stages();
                dst |= b.to.stages();
                vk::BufferMemoryBarrier::default()
                    .src_access_mask(b.from.writes())
                    .dst_access_mask(b.to.access())
                    .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                    .buffer(b.buffer.raw())
                    .offset(0)
                    .size(vk::WHOLE_SIZE)
            })
            .collect();
        if image_barriers.is_empty() && buffer_barriers.is_empty() {
            return Ok(());
        }
        // SAFETY: `cmd` is recording on this device, outside a rendering; every handle
        // belongs to it.
        unsafe {
            self.shared.device.cmd_pipeline_barrier(
                cmd,
                src,
                dst,
                vk::DependencyFlags::empty(),
                &[],
                &buffer_barriers,
                &image_barriers,
            )
        };
        Ok(())
    }

    /// Begins a dynamic rendering into `rendering`'s attachments (which must be in
    /// [`Access::ColorAttachment`] / [`Access::DepthAttachment`]) and sets the viewport
    /// (depth 0 to 1) and scissor to their whole extent. Pair with
    /// [`Recorder::end_rendering`].
    pub fn begin_rendering(&self, cmd: vk::CommandBuffer, rendering: &Rendering<'_>) -> Result<()> {
        let name = rendering.name;
        let Some(dr) = &self.shared.dynamic_rendering else {
            return Err(GpuError::Unsupported {
                what: format!("rendering `{name}`"),
                hint: "the device has neither Vulkan 1.3 dynamic rendering nor \
                       VK_KHR_dynamic_rendering"
                    .to_string(),
            });
        };
        let extent = rendering
            .colors
            .first()
            .map(|c| c.image.extent())
            .or(rendering.depth.map(|d| d.image.extent()));
        let Some(extent) = extent else {
            return Err(GpuError::Invalid(format!(
                "rendering `{name}` has no attachment"
            )));
        };
        let images = rendering
            .colors
            .iter()
            .map(|c| c.image)
            .chain(rendering.depth.map(|d| d.image));
        for image in images {
            if image.extent() != extent {
                return Err(GpuError::Invalid(format!(
                    "rendering `{name}`: attachment `{}` is {} x {}, the others {} x {}",
                    image.name(),
                    image.extent().width,
                    image.extent().height,
                    extent.width,
                    extent.height
                )));
            }
        }
        for c in rendering.colors {
            if !c
                .image
                .usage()
                .contains(vk::ImageUsageFlags::COLOR_ATTACHMENT)
                || c.image.aspect() != vk::ImageAspectFlags::COLOR
            {
                return Err(GpuError::Invalid(format!(
                    "rendering `{name}`: `{}` is no colour attachment (create it with \
                     COLOR_ATTACHMENT usage and a colour format)",
                    c.image.name()
                )));
            }
        }
        if let Some(depth) = &rendering.depth
            && (!depth
                .image
                .usage()
                .contains(vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT)
                || depth.image.aspect() != vk::ImageAspectFlags::DEPTH)
        {
            return Err(GpuError::Invalid(format!(
                "rendering `{name}`: `{}` is no depth attachment (create it with \
                 DEPTH_STENCIL_ATTACHMENT usage and a depth-only format)",
                depth.image.name()
            )));
        }
        let load = |clear: bool| {
            if clear {
                vk::AttachmentLoadOp::CLEAR
            } else {
                vk::AttachmentLoadOp::LOAD
            }
        };
        let colors: Vec<vk::RenderingAttachmentInfo> = rendering
            .colors
            .iter()
            .map(|c| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(c.image.view())
                    .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                    .load_op(load(c.clear.is_some()))
                    .store_op(vk::AttachmentStoreOp::STORE)
                    .clear_value(vk::ClearValue {
                        color: vk::ClearColorValue {
                            float32: c.clear.unwrap_or_default(),
                        },
                    })
            })
            .collect();
        let depth = rendering.depth.map(|d| {
            vk::RenderingAttachmentInfo::default()
                .image_view(d.image.view())
                .image_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
                .load_op(load(d.clear.is_some()))
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue {
                    depth_stencil: vk::ClearDepthStencilValue {
                        depth: d.clear.unwrap_or(1.0),
                        stencil: 0,
                    },
                })
        });
        let area = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent,
        };
        let mut info = vk::RenderingInfo::default()
            .render_area(area)
            .layer_count(1)
            .color_attachments(&colors);
        if let Some(depth) = &depth {
            info = info.depth_attachment(depth);
        }
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: extent.width as f32,
            height: extent.height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        let d = &self.shared.device;
        // SAFETY: `cmd` is recording outside a rendering; the attachments were checked above
        // and their layouts are the caller's contract (see the doc comment).
        unsafe {
            match dr {
                DynamicRendering::Core => d.cmd_begin_rendering(cmd, &info),
                DynamicRendering::Khr(k) => k.cmd_begin_rendering(cmd, &info),
            }
            d.cmd_set_viewport(cmd, 0, &[viewport]);
            d.cmd_set_scissor(cmd, 0, &[area]);
        }
        Ok(())
    }

    /// Ends the rendering begun by [`Recorder::begin_rendering`].
    pub fn end_rendering(&self, cmd: vk::CommandBuffer) {
        // SAFETY: paired with `begin_rendering`, which only succeeds with dynamic rendering.
        unsafe {
            match &self.shared.dynamic_rendering {
                Some(DynamicRendering::Core) => self.shared.device.cmd_end_rendering(cmd),
                Some(DynamicRendering::Khr(k)) => k.cmd_end_rendering(cmd),
                None => {}
            }
        }
    }

    /// Copies the whole of `image` (in [`Access::TransferRead`]) tightly into `buffer` at
    /// byte `offset`: row after row, row 0 first, texel `(x, y)` at
    /// `offset + (x + width * y) * texel_bytes`.
    pub fn copy_image_to_buffer(
        &self,
        cmd: vk::CommandBuffer,
        image: &Image,
        buffer: &Buffer,
        offset: u64,
    ) -> Result<()> {
        let region = tight_region(image, buffer, offset)?;
        // SAFETY: the region lies inside both (checked above); the layout is the caller's
        // contract.
        unsafe {
            self.shared.device.cmd_copy_image_to_buffer(
                cmd,
                image.raw(),
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                buffer.raw(),
                &[region],
            )
        };
        Ok(())
    }

    /// Copies `buffer` from byte `offset`, laid out as [`Recorder::copy_image_to_buffer`]
    /// writes it, into the whole of `image` (in [`Access::TransferWrite`]).
    pub fn copy_buffer_to_image(
        &self,
        cmd: vk::CommandBuffer,
        buffer: &Buffer,
        offset: u64,
        image: &Image,
    ) -> Result<()> {
        let region = tight_region(image, buffer, offset)?;
        // SAFETY: the region lies inside both (checked above); the layout is the caller's
        // contract.
        unsafe {
            self.shared.device.cmd_copy_buffer_to_image(
                cmd,
                buffer.raw(),
                image.raw(),
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            )
        };
        Ok(())
    }
}

/// The region of a copy between the whole of `image` and `buffer` at byte `offset`, tightly
/// packed, after checking that it fits and that Vulkan's alignment holds.
fn tight_region(image: &Image, buffer: &Buffer, offset: u64) -> Result<vk::BufferImageCopy> {
    let name = image.name();
    let Some(bytes) = image.tight_bytes() else {
        return Err(GpuError::Invalid(format!(
            "image `{name}` has format {:?}, whose texels cannot be copied by this helper",
            image.format()
        )));
    };
    if image.aspect().as_raw().count_ones() != 1 {
        return Err(GpuError::Invalid(format!(
            "image `{name}` has both depth and stencil; copy each aspect separately"
        )));
    }
    // Vulkan wants the offset aligned to 4 and to the texel size (a power of two here).
    let align = u64::from(image.texel_bytes().unwrap_or(4).max(4));
    if !offset.is_multiple_of(align) || offset.saturating_add(bytes) > buffer.size() {
        return Err(GpuError::Invalid(format!(
            "copying image `{name}` ({bytes} bytes) and buffer `{}` of {} bytes at offset \
             {offset}: it does not fit or the offset is not a multiple of {align}",
            buffer.name(),
            buffer.size()
        )));
    }
    let extent = image.extent();
    Ok(vk::BufferImageCopy::default()
        .buffer_offset(offset)
        .image_subresource(
            vk::ImageSubresourceLayers::default()
                .aspect_mask(image.aspect())
                .layer_count(1),
        )
        .image_extent(vk::Extent3D {
            width: extent.width,
            height: extent.height,
            depth: 1,
        }))
}
