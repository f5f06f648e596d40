//! Buffers owning their gpu-allocator allocation, with staging upload and readback.
//!
//! Inputs: a size, usage flags, a memory location and a debug name. Outputs: a [`Buffer`]
//! (named, with a device address) that frees its memory when dropped. Every buffer also gets
//! `TRANSFER_SRC | TRANSFER_DST | SHADER_DEVICE_ADDRESS`, so the upload and readback helpers
//! and buffer-device-address shaders work on any of them.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use ash::vk;
use gpu_allocator::MemoryLocation;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};

use crate::context::{Context, Shared};
use crate::error::{GpuError, Result, VkContext};

/// A Vulkan buffer and its memory.
pub struct Buffer {
    shared: Arc<Shared>,
    raw: vk::Buffer,
    allocation: Option<Allocation>,
    size: u64,
    usage: vk::BufferUsageFlags,
    address: vk::DeviceAddress,
    name: String,
    /// Whether [`Context::upload_slice`] writes through the mapping (host-visible memory
    /// that is not device-local memory staged under [`STAGE_DEVICE_LOCAL_VARIABLE`]).
    host_written: bool,
}

/// With this environment variable set to `1`, uploads into [`MemoryLocation::GpuOnly`]
/// buffers go through a staging buffer and a submission even where that memory is
/// host-visible (lavapipe, integrated GPUs), as they do on a discrete GPU: tests count a
/// discrete GPU's submissions with it.
pub const STAGE_DEVICE_LOCAL_VARIABLE: &str = "CAUSTICS_STAGE_DEVICE_LOCAL";

fn stage_device_local() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var(STAGE_DEVICE_LOCAL_VARIABLE).is_ok_and(|v| v == "1"))
}

impl Buffer {
    pub fn raw(&self) -> vk::Buffer {
        self.raw
    }

    /// Size in bytes as requested.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// The usage flags it was created with, the ones the module header adds included.
    pub fn usage(&self) -> vk::BufferUsageFlags {
        self.usage
    }

    /// The buffer device address, for `GL_EXT_buffer_reference` shaders.
    pub fn device_address(&self) -> vk::DeviceAddress {
        self.address
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The mapped bytes when the memory is host-visible (`CpuToGpu`, `GpuToCpu`).
    pub fn mapped(&self) -> Option<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .map(|s| &s[..self.size as usize])
    }

    fn mapped_mut(&mut self) -> Option<&mut [u8]> {
        let size = self.size as usize;
        self.allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .map(|s| &mut s[..size])
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: the buffer is not in use by a pending submission: every submission through
        // the context waits for completion.
        unsafe { self.shared.device.destroy_buffer(self.raw, None) };
        if let (Some(a), Some(allocator)) =
            (self.allocation.take(), self.shared.allocator().as_mut())
        {
            // Freeing can only fail for a foreign allocation, which cannot happen here.
            let _ = allocator.free(a);
        }
        self.shared.live_buffers.fetch_sub(1, Ordering::SeqCst);
    }
}

impl Context {
    /// Creates a buffer of `size` bytes; see the module header for the usage flags added.
    pub fn create_buffer(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
        name: &str,
    ) -> Result<Buffer> {
        if size == 0 {
            return Err(GpuError::Invalid(format!(
                "buffer `{name}` has size 0: give it at least one byte"
            )));
        }
        let shared = &self.shared;
        let d = &shared.device;
        let usage = usage
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: a valid create info; the buffer is destroyed on every path below.
        let raw =
            unsafe { d.create_buffer(&info, None) }.what(format!("creating buffer `{name}`"))?;
        shared.set_name(raw, name);
        let requirements = unsafe { d.get_buffer_memory_requirements(raw) };
        let allocation = {
            let mut guard = shared.allocator();
            let allocator = guard
                .as_mut()
                .expect("the allocator lives as long as the device");
            allocator.allocate(&AllocationCreateDesc {
                name,
                requirements,
                location,
                linear: true,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
        };
        let allocation = match allocation {
            Ok(a) => a,
            Err(source) => {
                unsafe { d.destroy_buffer(raw, None) };
                return Err(GpuError::Allocation {
                    what: format!("buffer `{name}` ({size} bytes)"),
                    source,
                });
            }
        };
        // From here the buffer owns both, so an error below frees them through `Drop`.
        shared.live_buffers.fetch_add(1, Ordering::SeqCst);
        shared.created.fetch_add(1, Ordering::SeqCst);
        let mut buffer = Buffer {
            shared: shared.clone(),
            raw,
            allocation: Some(allocation),
            size,
            usage,
            address: 0,
            name: name.to_string(),
            host_written: !(location == MemoryLocation::GpuOnly && stage_device_local()),
        };
        let a = buffer.allocation.as_ref().expect("just set");
        unsafe { d.bind_buffer_memory(raw, a.memory(), a.offset()) }
            .what(format!("binding memory to buffer `{name}`"))?;
        let address_info = vk::BufferDeviceAddressInfo::default().buffer(raw);
        buffer.address = unsafe { d.get_buffer_device_address(&address_info) };
        Ok(buffer)
    }

    /// Creates a buffer holding `data`.
    pub fn create_buffer_with_data<T: bytemuck::Pod>(
        &self,
        data: &[T],
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
        name: &str,
    ) -> Result<Buffer> {
        let mut buffer =
            self.create_buffer(std::mem::size_of_val(data) as u64, usage, location, name)?;
        self.upload_slice(&mut buffer, data)?;
        Ok(buffer)
    }

    /// Writes `data` at the start of `buffer`: directly when it is mapped, else through a
    /// staging buffer and a GPU copy (waited for).
    pub fn upload_slice<T: bytemuck::Pod>(&self, buffer: &mut Buffer, data: &[T]) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.len() as u64 > buffer.size {
            return Err(GpuError::Invalid(format!(
                "uploading {} bytes into buffer `{}` of {} bytes: the data does not fit",
                bytes.len(),
                buffer.name,
                buffer.size
            )));
        }
        if bytes.is_empty() {
            return Ok(());
        }
        let host_written = buffer.host_written;
        if let Some(mapped) = buffer.mapped_mut().filter(|_| host_written) {
            // gpu-allocator's host-visible memory is host-coherent, so no flush is needed.
            mapped[..bytes.len()].copy_from_slice(bytes);
            return Ok(());
        }
        let mut staging = self.create_buffer(
            bytes.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            MemoryLocation::CpuToGpu,
            &format!("staging upload to {}", buffer.name),
        )?;
        staging
            .mapped_mut()
            .expect("CpuToGpu memory is mapped")
            .copy_from_slice(bytes);
        let region = vk::BufferCopy::default().size(bytes.len() as u64);
        self.submit_and_wait(&format!("upload {}", buffer.name), |cmd| unsafe {
            self.device()
                .cmd_copy_buffer(cmd, staging.raw, buffer.raw, &[region]);
        })
    }

    /// Reads the whole of `buffer` as `T`s: directly when it is mapped, else through a GPU
    /// copy into a staging buffer. Work writing to it must have been waited for (every
    /// `submit_and_wait` is).
    pub fn read_back<T: bytemuck::Pod>(&self, buffer: &Buffer) -> Result<Vec<T>> {
        let elem = std::mem::size_of::<T>() as u64;
        if elem == 0 || !buffer.size.is_multiple_of(elem) {
            return Err(GpuError::Invalid(format!(
                "buffer `{}` holds {} bytes, not a whole number of {}-byte elements",
                buffer.name, buffer.size, elem
            )));
        }
        if let Some(mapped) = buffer.mapped() {
            return Ok(bytes_to_vec(mapped));
        }
        let staging = self.create_buffer(
            buffer.size,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
            &format!("staging readback of {}", buffer.name),
        )?;
        let region = vk::BufferCopy::default().size(buffer.size);
        self.submit_and_wait(&format!("read back {}", buffer.name), |cmd| unsafe {
            self.device()
                .cmd_copy_buffer(cmd, buffer.raw, staging.raw, &[region]);
        })?;
        let mapped = staging.mapped().expect("GpuToCpu memory is mapped");
        Ok(bytes_to_vec(mapped))
    }
}

/// Copies bytes into a vector of `T` (the bytes need not be aligned for `T`).
pub(crate) fn bytes_to_vec<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    let mut out = vec![T::zeroed(); bytes.len() / std::mem::size_of::<T>()];
    bytemuck::cast_slice_mut::<T, u8>(&mut out).copy_from_slice(bytes);
    out
}
