//! The bytes of a glTF file's buffers and buffer views, with EXT_meshopt_compression (or
//! KHR_meshopt_compression, its successor of the same layout that may use meshoptimizer's
//! version 1 vertex codec) views decoded by meshoptimizer (the `meshopt` crate's FFI) when an
//! accessor first reads them.
//!
//! Input: the parsed document, its raw JSON (for the extension objects, which the `gltf`
//! crate does not keep) and the loaded buffers. Output: each view's bytes, or an error
//! naming the view. Fallback buffers (the extension's `fallback: true`) have no
//! data: only compressed views may point into them.

use std::cell::OnceCell;

use gltf::json::Value;

/// The most bytes meshoptimizer's codecs decode from one compressed byte: the attribute
/// codec's version 1 spends 2 control bits on a 256-byte column of zeros (1024:1); the index
/// codecs need a byte per triangle or per index. A view claiming more is rejected before
/// anything is allocated for it.
const MESHOPT_MAX_RATIO: usize = 1024;

pub(super) struct Data<'a> {
    json: &'a gltf::json::Root,
    raw: &'a Value,
    /// Each buffer's bytes; `None` for a fallback buffer.
    buffers: Vec<Option<Vec<u8>>>,
    /// Decoded EXT_meshopt_compression views, as 4-byte words (meshoptimizer's filters read
    /// 16- and 32-bit integers in place) and the length in bytes.
    decoded: Vec<OnceCell<(Vec<u32>, usize)>>,
}

/// The meshopt compression extensions, which share one layout.
const MESHOPT: [&str; 2] = ["EXT_meshopt_compression", "KHR_meshopt_compression"];

/// The meshopt compression extension object of a buffer or buffer view, with its name.
fn meshopt_extension(object: &Value) -> Option<(&'static str, &Value)> {
    MESHOPT
        .into_iter()
        .find_map(|name| extension(object, name).map(|e| (name, e)))
}

/// Whether buffer `index` is a meshopt compression fallback buffer (which has no data).
pub(super) fn is_fallback_buffer(raw: &Value, index: usize) -> bool {
    raw.get("buffers")
        .and_then(|b| b.get(index))
        .and_then(meshopt_extension)
        .and_then(|(_, e)| e.get("fallback"))
        .and_then(Value::as_bool)
        == Some(true)
}

/// The object `extensions.<name>` of a glTF JSON object, if present.
pub(super) fn extension<'v>(object: &'v Value, name: &str) -> Option<&'v Value> {
    object.get("extensions")?.get(name)
}

impl<'a> Data<'a> {
    /// `buffers` holds one entry per buffer of `json`, `None` for fallback buffers.
    pub(super) fn new(
        json: &'a gltf::json::Root,
        raw: &'a Value,
        buffers: Vec<Option<Vec<u8>>>,
    ) -> Self {
        Self {
            json,
            raw,
            buffers,
            decoded: (0..json.buffer_views.len())
                .map(|_| OnceCell::new())
                .collect(),
        }
    }

    /// The total size of the loaded buffers: an upper bound for data that an accessor may
    /// claim without storing it (a sparse accessor without a buffer view).
    pub(super) fn total_bytes(&self) -> usize {
        self.buffers.iter().flatten().map(Vec::len).sum()
    }

    /// The bytes of buffer view `index`, decoded if it is compressed, and its byteStride.
    pub(super) fn view(&self, index: usize) -> Result<(&[u8], Option<usize>), String> {
        let Some(view) = self.json.buffer_views.get(index) else {
            return Err(format!("buffer view {index} does not exist; fix the file"));
        };
        let stride = view.byte_stride.map(|s| s.0).filter(|&s| s != 0);
        let raw_view = self.raw.get("bufferViews").and_then(|v| v.get(index));
        if let Some((name, ext)) = raw_view.and_then(meshopt_extension) {
            let cell = &self.decoded[index];
            if cell.get().is_none() {
                let decoded = self.decode_meshopt(index, name, ext)?;
                let _ = cell.set(decoded);
            }
            let (words, len) = cell.get().expect("set above");
            return Ok((&bytemuck::cast_slice(words)[..*len], stride));
        }
        let buffer = view.buffer.value();
        let (offset, length) = (view.byte_offset.unwrap_or_default().0, view.byte_length.0);
        let Some(data) = self.buffers.get(buffer).and_then(Option::as_ref) else {
            return Err(format!(
                "buffer view {index} is not compressed but lies in buffer {buffer}, an \
                 meshopt compression fallback buffer without data; re-export the file"
            ));
        };
        let bytes = usize::try_from(offset)
            .ok()
            .zip(usize::try_from(length).ok())
            .and_then(|(o, l)| slice(data, o, l));
        let Some(bytes) = bytes else {
            return Err(format!(
                "buffer view {index} (bytes {offset}..{}) lies beyond the end of buffer {buffer} \
                 ({} bytes); the file is truncated or damaged",
                offset.saturating_add(length),
                data.len()
            ));
        };
        Ok((bytes, stride))
    }

    /// Decodes view `index`, compressed with extension `name` as `ext` describes.
    fn decode_meshopt(
        &self,
        index: usize,
        name: &str,
        ext: &Value,
    ) -> Result<(Vec<u32>, usize), String> {
        let fail = |what: String| format!("buffer view {index}: {name} {what}");
        let field = |key: &str| -> Result<usize, String> {
            ext.get(key)
                .and_then(Value::as_u64)
                .and_then(|v| usize::try_from(v).ok())
                .ok_or_else(|| fail(format!("has no valid `{key}`; fix the file")))
        };
        let buffer = field("buffer")?;
        let offset = if ext.get("byteOffset").is_some() {
            field("byteOffset")?
        } else {
            0
        };
        let length = field("byteLength")?;
        let stride = field("byteStride")?;
        let count = field("count")?;
        let mode = ext.get("mode").and_then(Value::as_str).unwrap_or("");
        let filter = match ext.get("filter") {
            None => "NONE",
            Some(f) => f.as_str().unwrap_or(""),
        };
        let Some(source) = self.buffers.get(buffer).and_then(Option::as_ref) else {
            return Err(fail(format!(
                "reads buffer {buffer}, which does not exist or is a fallback buffer without \
                 data; fix the file"
            )));
        };
        let Some(source) = slice(source, offset, length) else {
            return Err(fail(format!(
                "data (bytes {offset}..{}) lies beyond the end of buffer {buffer} ({} bytes); \
                 the file is truncated or damaged",
                offset.saturating_add(length),
                source.len()
            )));
        };
        let size = count
            .checked_mul(stride)
            .filter(|&s| s <= length.saturating_mul(MESHOPT_MAX_RATIO))
            .ok_or_else(|| {
                fail(format!(
                    "claims {count} elements of {stride} bytes from {length} compressed bytes, \
                     more than the codec can encode; the file is damaged"
                ))
            })?;
        // meshoptimizer asserts these preconditions (aborting the process), so they are
        // checked here first.
        let stride_ok = match (mode, filter) {
            ("ATTRIBUTES", "NONE") => stride % 4 == 0 && stride <= 256,
            ("ATTRIBUTES", "OCTAHEDRAL") => stride == 4 || stride == 8,
            ("ATTRIBUTES", "QUATERNION") => stride == 8,
            ("ATTRIBUTES", "EXPONENTIAL") => stride % 4 == 0 && stride <= 256,
            ("TRIANGLES", "NONE") => (stride == 2 || stride == 4) && count % 3 == 0,
            ("INDICES", "NONE") => stride == 2 || stride == 4,
            ("ATTRIBUTES", _) => {
                return Err(fail(format!(
                    "has filter `{filter}`, which this loader does not decode (it decodes NONE, \
                     OCTAHEDRAL, QUATERNION and EXPONENTIAL); re-export the file without it"
                )));
            }
            ("TRIANGLES" | "INDICES", _) => {
                return Err(fail(format!(
                    "has filter `{filter}`, which mode {mode} does not allow (only NONE); fix the \
                     file"
                )));
            }
            _ => {
                return Err(fail(format!(
                    "has mode `{mode}`; the modes are ATTRIBUTES, TRIANGLES and INDICES; fix the \
                     file"
                )));
            }
        };
        if !stride_ok || stride == 0 {
            return Err(fail(format!(
                "has byteStride {stride} (and count {count}), which mode {mode} with filter \
                 {filter} does not allow; fix the file"
            )));
        }
        let mut words = vec![0u32; size.div_ceil(4)];
        let out = bytemuck::cast_slice_mut::<u32, u8>(&mut words);
        let dst = out.as_mut_ptr().cast();
        let (src, src_len) = (source.as_ptr(), source.len());
        // SAFETY: `dst` holds at least `count * stride` bytes, `src` is `src_len` readable
        // bytes, and the asserted preconditions on stride and count hold (checked above).
        let (function, rc) = unsafe {
            match mode {
                "ATTRIBUTES" => (
                    "meshopt_decodeVertexBuffer",
                    meshopt::ffi::meshopt_decodeVertexBuffer(dst, count, stride, src, src_len),
                ),
                "TRIANGLES" => (
                    "meshopt_decodeIndexBuffer",
                    meshopt::ffi::meshopt_decodeIndexBuffer(dst, count, stride, src, src_len),
                ),
                _ => (
                    "meshopt_decodeIndexSequence",
                    meshopt::ffi::meshopt_decodeIndexSequence(dst, count, stride, src, src_len),
                ),
            }
        };
        if rc != 0 {
            return Err(fail(format!(
                "data could not be decoded ({function} returned {rc}); the file is damaged"
            )));
        }
        // SAFETY: as above; the filters rewrite `count * stride` bytes in place.
        unsafe {
            match filter {
                "OCTAHEDRAL" => meshopt::ffi::meshopt_decodeFilterOct(dst, count, stride),
                "QUATERNION" => meshopt::ffi::meshopt_decodeFilterQuat(dst, count, stride),
                "EXPONENTIAL" => meshopt::ffi::meshopt_decodeFilterExp(dst, count, stride),
                _ => {}
            }
        }
        Ok((words, size))
    }
}

/// `data[offset..offset + length]`, or `None` when that range is not inside `data`.
fn slice(data: &[u8], offset: usize, length: usize) -> Option<&[u8]> {
    data.get(offset..offset.checked_add(length)?)
}
