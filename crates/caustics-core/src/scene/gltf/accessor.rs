//! Accessor decoding: vertex attributes of any component type (float, or integers as
//! KHR_mesh_quantization allows, normalized or not), any byteStride, sparse accessors, and
//! index accessors.
//!
//! Input: an accessor of the parsed JSON and the file's [`Data`]. Output: its elements, or an
//! error naming the accessor. Every size is checked against the bytes actually present before
//! anything is allocated, so a file claiming more elements than it stores is an error.

use glam::Vec3;
use gltf::json::accessor::{ComponentType, Type};
use gltf::json::validation::Checked;

use super::data::Data;

fn component_size(ty: ComponentType) -> usize {
    match ty {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

/// One component as a float: integers divided as the glTF spec says for normalized ones
/// (`max(c / 127, -1)` for BYTE, `c / 255` for UNSIGNED_BYTE, and so on), else converted.
fn float(bytes: &[u8], ty: ComponentType, normalized: bool) -> f32 {
    let (value, scale, signed) = match ty {
        ComponentType::F32 => return f32::from_le_bytes(word(bytes)),
        ComponentType::I8 => (f64::from(bytes[0] as i8), 127.0, true),
        ComponentType::U8 => (f64::from(bytes[0]), 255.0, false),
        ComponentType::I16 => (
            f64::from(i16::from_le_bytes([bytes[0], bytes[1]])),
            32767.0,
            true,
        ),
        ComponentType::U16 => (
            f64::from(u16::from_le_bytes([bytes[0], bytes[1]])),
            65535.0,
            false,
        ),
        ComponentType::U32 => (
            f64::from(u32::from_le_bytes(word(bytes))),
            4294967295.0,
            false,
        ),
    };
    match (normalized, signed) {
        (false, _) => value as f32,
        (true, true) => (value / scale).max(-1.0) as f32,
        (true, false) => (value / scale) as f32,
    }
}

/// One unsigned integer component (an index).
fn index(bytes: &[u8], ty: ComponentType) -> u32 {
    match ty {
        ComponentType::U8 => u32::from(bytes[0]),
        ComponentType::U16 => u32::from(u16::from_le_bytes([bytes[0], bytes[1]])),
        _ => u32::from_le_bytes(word(bytes)),
    }
}

fn word(bytes: &[u8]) -> [u8; 4] {
    bytes[..4].try_into().expect("the caller sized the element")
}

fn is_index_type(ty: ComponentType) -> bool {
    matches!(
        ty,
        ComponentType::U8 | ComponentType::U16 | ComponentType::U32
    )
}

/// The `count` elements of `size` bytes, `stride` apart from `offset` in `bytes`, or an error
/// saying what that needs.
fn elements<'b>(
    bytes: &'b [u8],
    offset: usize,
    count: usize,
    size: usize,
    stride: usize,
    what: &str,
) -> Result<impl Iterator<Item = &'b [u8]> + 'b, String> {
    let needed = match count {
        0 => Some(0),
        _ => (count - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(offset))
            .and_then(|n| n.checked_add(size)),
    };
    if needed.is_none_or(|n| n > bytes.len()) {
        return Err(format!(
            "{what} claims {count} elements of {size} bytes, {stride} apart from byte {offset}, \
             but its buffer view holds {} bytes; the file is truncated or damaged",
            bytes.len()
        ));
    }
    Ok((0..count).map(move |i| &bytes[offset + i * stride..][..size]))
}

/// Reads accessor `index`, which must have `components` components per element, decoding
/// each element's bytes with `decode`; `zero` fills a sparse accessor's unstored elements.
fn read<T: Clone>(
    data: &Data,
    json: &gltf::json::Root,
    index: usize,
    components: usize,
    zero: T,
    decode: impl Fn(&[u8], ComponentType, bool) -> T,
) -> Result<Vec<T>, String> {
    let what = format!("accessor {index}");
    let Some(a) = json.accessors.get(index) else {
        return Err(format!("{what} does not exist; fix the file"));
    };
    let (Checked::Valid(ty), Checked::Valid(kind)) = (a.component_type, a.type_) else {
        return Err(format!("{what} has an invalid type; fix the file"));
    };
    let ty = ty.0;
    if kind.multiplicity() != components {
        return Err(format!(
            "{what} is {kind:?} where {components} components per element are needed; fix the file"
        ));
    }
    let size = component_size(ty) * components;
    let count = a.count.0 as usize;
    let decode = |e: &[u8]| decode(e, ty, a.normalized);
    let mut out = match a.buffer_view {
        Some(view) => {
            let (bytes, stride) = data.view(view.value())?;
            let stride = stride.unwrap_or(size);
            if stride < size {
                return Err(format!(
                    "{what} has elements of {size} bytes but its buffer view {} has byteStride \
                     {stride}; fix the file",
                    view.value()
                ));
            }
            let offset = a.byte_offset.unwrap_or_default().0 as usize;
            elements(bytes, offset, count, size, stride, &what)?
                .map(decode)
                .collect::<Vec<_>>()
        }
        None if a.sparse.is_none() => {
            return Err(format!(
                "{what} has neither a buffer view nor sparse data; fix the file"
            ));
        }
        // A sparse accessor without a buffer view starts from zeros and stores nothing for
        // them: its count is only a claim, bounded here by the size of the file's buffers.
        None if count <= data.total_bytes() => vec![zero; count],
        None => {
            return Err(format!(
                "{what} claims {count} elements without a buffer view, more than the file's {} \
                 bytes of buffers could describe; the file is damaged",
                data.total_bytes()
            ));
        }
    };
    if let Some(sparse) = &a.sparse {
        let sparse_count = sparse.count.0 as usize;
        let index_type = match sparse.indices.component_type {
            Checked::Valid(t) if is_index_type(t.0) => t.0,
            _ => {
                return Err(format!(
                    "{what} has sparse indices that are not UNSIGNED_BYTE, UNSIGNED_SHORT or \
                     UNSIGNED_INT; fix the file"
                ));
            }
        };
        let isize = component_size(index_type);
        let (ibytes, _) = data.view(sparse.indices.buffer_view.value())?;
        let ioffset = sparse.indices.byte_offset.0 as usize;
        let iwhat = format!("the sparse indices of {what}");
        let targets = elements(ibytes, ioffset, sparse_count, isize, isize, &iwhat)?;
        let (vbytes, _) = data.view(sparse.values.buffer_view.value())?;
        let voffset = sparse.values.byte_offset.0 as usize;
        let vwhat = format!("the sparse values of {what}");
        let values = elements(vbytes, voffset, sparse_count, size, size, &vwhat)?;
        for (target, value) in targets.zip(values) {
            let target = self::index(target, index_type);
            let Some(slot) = out.get_mut(target as usize) else {
                return Err(format!(
                    "{what} has a sparse index {target} beyond its {count} elements; fix the file"
                ));
            };
            *slot = decode(value);
        }
    }
    Ok(out)
}

/// Reads accessor `index` as `N`-component floats (`VEC2` to `VEC4`), dequantized.
pub(super) fn read_vec<const N: usize>(
    data: &Data,
    json: &gltf::json::Root,
    index: usize,
) -> Result<Vec<[f32; N]>, String> {
    read(data, json, index, N, [0.0; N], |e, ty, normalized| {
        let size = component_size(ty);
        std::array::from_fn(|c| float(&e[c * size..], ty, normalized))
    })
}

/// Reads accessor `index` as `VEC3` floats (POSITION, NORMAL), dequantized.
pub(super) fn read_vec3(
    data: &Data,
    json: &gltf::json::Root,
    index: usize,
) -> Result<Vec<Vec3>, String> {
    Ok(read_vec::<3>(data, json, index)?
        .into_iter()
        .map(Vec3::from_array)
        .collect())
}

/// Reads accessor `index` as vertex indices (UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT
/// scalars, not normalized).
pub(super) fn read_indices(
    data: &Data,
    json: &gltf::json::Root,
    index: usize,
) -> Result<Vec<u32>, String> {
    let valid = json.accessors.get(index).is_some_and(|a| {
        matches!(a.component_type, Checked::Valid(t) if is_index_type(t.0))
            && a.type_ == Checked::Valid(Type::Scalar)
            && !a.normalized
    });
    if !valid {
        return Err(format!(
            "accessor {index} holds indices, which must be UNSIGNED_BYTE, UNSIGNED_SHORT or \
             UNSIGNED_INT scalars, not normalized; fix the file"
        ));
    }
    read(data, json, index, 1, 0, |e, ty, _| self::index(e, ty))
}
