//! 2D images owning their gpu-allocator allocation and one view, with readback.
//!
//! Inputs: an [`ImageDesc`] (debug name, format, extent, usage). Outputs: an [`Image`] in
//! device-local memory (named image and view) that frees its memory when dropped, and
//! [`Context::read_back_image`], which copies an image into a `Vec` through a staging buffer.
//! Every image also gets `TRANSFER_SRC | TRANSFER_DST`, so readback works on any of them.
//! Images are 2D with one mip level, one layer, one sample and optimal tiling: what render
//! targets and the caustics maps need. A new image is in [`Access::Nothing`] (layout
//! `UNDEFINED`); barriers ([`crate::Recorder::barrier`]) move it between uses.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use ash::vk;
use gpu_allocator::MemoryLocation;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};

use crate::buffer::bytes_to_vec;
use crate::commands::{Access, ImageBarrier};
use crate::context::{Context, Shared};
use crate::error::{GpuError, Result, VkContext};

/// What an image is made from.
#[derive(Clone, Copy, Debug)]
pub struct ImageDesc<'a> {
    /// Debug name, a lowercase phrase ("caustics map positions"); the view is named
    /// `"<name> view"`.
    pub name: &'a str,
    pub format: vk::Format,
    /// Width and height in texels, each at least 1 and at most the device's
    /// `maxImageDimension2D`.
    pub extent: vk::Extent2D,
    /// How the image is used (`COLOR_ATTACHMENT`, `SAMPLED`, `STORAGE`, ...); transfer source
    /// and destination are always added.
    pub usage: vk::ImageUsageFlags,
}

/// A Vulkan image, its memory and a view of the whole image.
pub struct Image {
    shared: Arc<Shared>,
    raw: vk::Image,
    view: vk::ImageView,
    allocation: Option<Allocation>,
    format: vk::Format,
    extent: vk::Extent2D,
    usage: vk::ImageUsageFlags,
    aspect: vk::ImageAspectFlags,
    name: String,
}

impl Image {
    pub fn raw(&self) -> vk::Image {
        self.raw
    }

    /// A 2D view of the whole image with the format's aspects.
    pub fn view(&self) -> vk::ImageView {
        self.view
    }

    pub fn format(&self) -> vk::Format {
        self.format
    }

    pub fn extent(&self) -> vk::Extent2D {
        self.extent
    }

    /// The usage flags it was created with, transfer source and destination included.
    pub fn usage(&self) -> vk::ImageUsageFlags {
        self.usage
    }

    /// `COLOR`, `DEPTH`, `STENCIL` or `DEPTH | STENCIL`, from the format.
    pub fn aspect(&self) -> vk::ImageAspectFlags {
        self.aspect
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The whole image as a subresource range (every aspect, the one mip level and layer).
    pub fn subresource_range(&self) -> vk::ImageSubresourceRange {
        vk::ImageSubresourceRange::default()
            .aspect_mask(self.aspect)
            .level_count(1)
            .layer_count(1)
    }

    /// Bytes of one texel as copied to a buffer, for the formats [`texel_bytes`] knows.
    pub fn texel_bytes(&self) -> Option<u32> {
        texel_bytes(self.format)
    }

    /// Bytes of the whole image copied tightly to a buffer (row after row, row 0 first).
    pub fn tight_bytes(&self) -> Option<u64> {
        self.texel_bytes()
            .map(|b| b as u64 * self.extent.width as u64 * self.extent.height as u64)
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        // SAFETY: every submission through the context is waited for, so the image is unused.
        unsafe {
            self.shared.device.destroy_image_view(self.view, None);
            self.shared.device.destroy_image(self.raw, None);
        }
        if let (Some(a), Some(allocator)) =
            (self.allocation.take(), self.shared.allocator().as_mut())
        {
            // Freeing can only fail for a foreign allocation, which cannot happen here.
            let _ = allocator.free(a);
        }
        self.shared.live_images.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Bytes per texel of the formats this crate reads back or copies, `None` for others
/// (compressed, packed or combined depth-stencil formats).
pub fn texel_bytes(format: vk::Format) -> Option<u32> {
    use vk::Format as F;
    Some(match format {
        F::R8_UNORM | F::R8_UINT | F::R8_SNORM | F::S8_UINT => 1,
        F::R16_SFLOAT | F::R16_UINT | F::R16_UNORM | F::R8G8_UNORM | F::D16_UNORM => 2,
        F::R8G8B8A8_UNORM
        | F::R8G8B8A8_SRGB
        | F::B8G8R8A8_UNORM
        | F::B8G8R8A8_SRGB
        | F::R8G8B8A8_UINT
        | F::R16G16_SFLOAT
        | F::R32_SFLOAT
        | F::R32_UINT
        | F::R32_SINT
        | F::A2B10G10R10_UNORM_PACK32
        | F::B10G11R11_UFLOAT_PACK32
        | F::D32_SFLOAT => 4,
        F::R16G16B16A16_SFLOAT | F::R16G16B16A16_UNORM | F::R32G32_SFLOAT | F::R32G32_UINT => 8,
        F::R32G32B32A32_SFLOAT | F::R32G32B32A32_UINT | F::R32G32B32A32_SINT => 16,
        _ => return None,
    })
}

/// The aspects of `format`.
pub fn format_aspect(format: vk::Format) -> vk::ImageAspectFlags {
    use vk::Format as F;
    match format {
        F::D16_UNORM | F::X8_D24_UNORM_PACK32 | F::D32_SFLOAT => vk::ImageAspectFlags::DEPTH,
        F::S8_UINT => vk::ImageAspectFlags::STENCIL,
        F::D16_UNORM_S8_UINT | F::D24_UNORM_S8_UINT | F::D32_SFLOAT_S8_UINT => {
            vk::ImageAspectFlags::DEPTH | vk::ImageAspectFlags::STENCIL
        }
        _ => vk::ImageAspectFlags::COLOR,
    }
}

impl Context {
    /// Creates a device-local image; see the module header for what every image has.
    pub fn create_image(&self, desc: &ImageDesc<'_>) -> Result<Image> {
        let name = desc.name;
        let shared = &self.shared;
        let d = &shared.device;
        let vk::Extent2D { width, height } = desc.extent;
        // SAFETY: `physical_device` comes from this instance.
        let limits = unsafe {
            shared
                .instance
                .get_physical_device_properties(shared.physical_device)
        }
        .limits;
        let max = limits.max_image_dimension2_d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(GpuError::Invalid(format!(
                "image `{name}` is {width} x {height} texels: each side must be 1 to {max} on \
                 this device"
            )));
        }
        let usage =
            desc.usage | vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::TRANSFER_DST;
        // SAFETY: a plain query on this instance's physical device.
        let supported = unsafe {
            shared.instance.get_physical_device_image_format_properties(
                shared.physical_device,
                desc.format,
                vk::ImageType::TYPE_2D,
                vk::ImageTiling::OPTIMAL,
                usage,
                vk::ImageCreateFlags::empty(),
            )
        };
        match supported {
            Ok(p) if p.max_extent.width >= width && p.max_extent.height >= height => {}
            Ok(p) => {
                return Err(GpuError::Unsupported {
                    what: format!("image `{name}` of {width} x {height} texels"),
                    hint: format!(
                        "format {:?} with usage {usage:?} allows at most {} x {}",
                        desc.format, p.max_extent.width, p.max_extent.height
                    ),
                });
            }
            Err(vk::Result::ERROR_FORMAT_NOT_SUPPORTED) => {
                return Err(GpuError::Unsupported {
                    what: format!("format {:?} with usage {usage:?}", desc.format),
                    hint: format!("image `{name}` needs another format or fewer usages"),
                });
            }
            Err(result) => {
                return Err(GpuError::Vulkan {
                    what: format!("querying the format of image `{name}`"),
                    result,
                });
            }
        }
        let aspect = format_aspect(desc.format);
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(desc.format)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: a valid create info (format and size checked above); destroyed on every
        // path below, through `Drop` once the `Image` exists.
        let raw =
            unsafe { d.create_image(&info, None) }.what(format!("creating image `{name}`"))?;
        shared.set_name(raw, name);
        let requirements = unsafe { d.get_image_memory_requirements(raw) };
        let allocation = {
            let mut guard = shared.allocator();
            let allocator = guard
                .as_mut()
                .expect("the allocator lives as long as the device");
            allocator.allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
        };
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                unsafe { d.destroy_image(raw, None) };
                return Err(GpuError::Allocation {
                    what: format!("image `{name}` ({width} x {height} {:?})", desc.format),
                    source,
                });
            }
        };
        // From here the image owns both, so an error below frees them through `Drop`.
        shared.live_images.fetch_add(1, Ordering::SeqCst);
        shared.created.fetch_add(1, Ordering::SeqCst);
        let mut image = Image {
            shared: shared.clone(),
            raw,
            view: vk::ImageView::null(),
            allocation: Some(allocation),
            format: desc.format,
            extent: desc.extent,
            usage,
            aspect,
            name: name.to_string(),
        };
        let a = image.allocation.as_ref().expect("just set");
        unsafe { d.bind_image_memory(raw, a.memory(), a.offset()) }
            .what(format!("binding memory to image `{name}`"))?;
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(vk::ImageViewType::TYPE_2D)
            .format(desc.format)
            .subresource_range(image.subresource_range());
        image.view = unsafe { d.create_image_view(&view_info, None) }
            .what(format!("creating the view of image `{name}`"))?;
        shared.set_name(image.view, &format!("{name} view"));
        Ok(image)
    }

    /// Reads the whole of `image` as `T`s, row 0 first, each row `width` texels, through a
    /// staging buffer and one waited-for submission. `current` is how the image was last
    /// used; the image is back in that state afterwards. Work writing to it must have been
    /// submitted before (every `submit_and_wait` is waited for).
    pub fn read_back_image<T: bytemuck::Pod>(
        &self,
        image: &Image,
        current: Access,
    ) -> Result<Vec<T>> {
        let name = &image.name;
        if current == Access::Nothing {
            return Err(GpuError::Invalid(format!(
                "image `{name}` has never been written (Access::Nothing): there is nothing to \
                 read back"
            )));
        }
        let Some(bytes) = image.tight_bytes() else {
            return Err(GpuError::Invalid(format!(
                "image `{name}` has format {:?}, whose texels cannot be read back by this \
                 helper",
                image.format
            )));
        };
        if image.aspect.as_raw().count_ones() != 1 {
            return Err(GpuError::Invalid(format!(
                "image `{name}` has both depth and stencil; read each aspect separately"
            )));
        }
        let elem = std::mem::size_of::<T>() as u64;
        if elem == 0 || !bytes.is_multiple_of(elem) {
            return Err(GpuError::Invalid(format!(
                "image `{name}` holds {bytes} bytes, not a whole number of {elem}-byte elements"
            )));
        }
        let staging = self.create_buffer(
            bytes,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
            &format!("staging readback of {name}"),
        )?;
        let rec = self.recorder();
        self.submit_and_wait(&format!("read back {name}"), |cmd| -> Result<()> {
            rec.barrier(
                cmd,
                &[ImageBarrier::new(image, current, Access::TransferRead)],
                &[],
            )?;
            rec.copy_image_to_buffer(cmd, image, &staging, 0)?;
            rec.barrier(
                cmd,
                &[ImageBarrier::new(image, Access::TransferRead, current)],
                &[],
            )
        })??;
        let mapped = staging.mapped().expect("GpuToCpu memory is mapped");
        Ok(bytes_to_vec(mapped))
    }
}
