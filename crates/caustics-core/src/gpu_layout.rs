//! One declaration for every struct and constant the GPU passes share with their shaders.
//!
//! [`gpu_struct!`](crate::gpu_struct) (buffer records) and [`gpu_push!`](crate::gpu_push)
//! (push-constant blocks) declare a `#[repr(C)]` [`bytemuck::Pod`] struct that carries its
//! GLSL declaration as a [`StructLayout`]; [`gpu_consts!`](crate::gpu_consts) declares
//! constants (flags, modes, status codes, binding numbers) under the shaders' names. Each
//! crate lists its [`Header`]s in a `glsl_headers()` function, `cargo xtask codegen` writes
//! them to `shaders/common/generated/<name>.glsl` ([`Header::render`]), and shaders include
//! those files and declare nothing of their own.
//!
//! A field's GLSL type follows from its Rust type through [`Glsl`] (`u32` is `uint`, a
//! declared struct is itself, ...) or is named after `as`: a built-in (`[f32; 16] as mat4`),
//! a device address's `buffer_reference` type, an array, or `..` for another declaration's
//! members in place (`base: UpsamplePush as ..`). Invariant, checked at compile time by
//! [`check`]: every field sits where std430 puts it (push constants too) and is as large as
//! its GLSL type. A `vec3` is 16-aligned but 12 bytes long, so a scalar may follow it in the
//! same 16 while two `vec3`s in a row need a pad.
//!
//! ```
//! use caustics_core::gpu_layout::{GpuStruct, Header, Item, check};
//!
//! caustics_core::gpu_struct! {
//!     /// A light as the shaders see it.
//!     #[derive(Debug, Default)]
//!     pub struct Light {
//!         pub direction: [f32; 3],
//!         pub kind: u32,
//!         pub colour: [f32; 4],
//!     }
//! }
//! caustics_core::gpu_push! {
//!     /// The push constants of `shaders/example/blur.comp`.
//!     pub struct BlurPush {
//!         /// The image read, `vec4` per pixel.
//!         pub src: u64 as DenoiseIn,
//!         pub width: u32,
//!         pub height: u32,
//!         pub light: Light,
//!         pub pad: [u32; 3] as [uint; 3],
//!         pub step: i32,
//!     }
//! }
//! caustics_core::gpu_consts! {
//!     /// `Light::kind`.
//!     pub const LIGHT_KINDS = [
//!         pub const LIGHT_SUN: u32 = 0;
//!         pub const LIGHT_SPOT: u32 = 1;
//!     ];
//! }
//! const HEADER: Header = Header {
//!     name: "example",
//!     doc: "The example pass's records.",
//!     items: &[
//!         Item::Consts(&LIGHT_KINDS),
//!         Item::Struct(&Light::LAYOUT),
//!         Item::Members(&BlurPush::LAYOUT),
//!     ],
//! };
//! assert!(check(&BlurPush::LAYOUT).is_ok());
//! let glsl = HEADER.render().unwrap();
//! assert!(glsl.contains(
//!     "struct Light {\n    vec3 direction;\n    uint kind;\n    vec4 colour;\n};"
//! ));
//! assert!(glsl.contains("#define BLUR_PUSH \\\n    DenoiseIn src; \\\n    uint width; \\\n"));
//! assert!(glsl.contains("    uint pad[3]; \\\n    int step;\n"));
//! assert!(glsl.contains("#define LIGHT_SPOT 1u"));
//! ```
//!
//! A shader then writes `layout(push_constant) uniform Push { BLUR_PUSH } pc;` after
//! declaring `DenoiseIn`. A struct whose Rust layout is not std430's is refused:
//!
//! ```compile_fail
//! caustics_core::gpu_struct! {
//!     /// Two vec3s in a row: GLSL puts `b` at 16, Rust at 12.
//!     pub struct Bad {
//!         pub a: [f32; 3],
//!         pub b: [f32; 3],
//!         pub pad: [f32; 2],
//!     }
//! }
//! ```

use std::fmt;

#[doc(hidden)]
pub use bytemuck as __bytemuck;

/// A GLSL type as std430 lays it out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GlslType {
    /// The type's GLSL name (for an array, its element's).
    pub name: &'static str,
    /// 0 for a single value, else the array's length (`name field[len]`).
    pub len: usize,
    /// Bytes it occupies (an array: its stride times its length).
    pub size: usize,
    /// std430 base alignment, bytes.
    pub align: usize,
    pub kind: TypeKind,
}

/// What a [`GlslType`] names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TypeKind {
    /// A built-in scalar, vector or matrix type.
    Builtin,
    /// A `buffer_reference` block the shader declares (a buffer device address).
    Reference,
    /// A struct declared with [`gpu_struct!`](crate::gpu_struct).
    Struct,
    /// Another declaration's members in place (`as ..`): GLSL sees its fields as members of
    /// this struct, so one push block can extend another.
    Inline(&'static StructLayout),
}

impl GlslType {
    const fn builtin(name: &'static str, size: usize, align: usize) -> GlslType {
        GlslType {
            name,
            len: 0,
            size,
            align,
            kind: TypeKind::Builtin,
        }
    }

    /// A buffer device address read through the shader's `buffer_reference` block `name`.
    pub const fn reference(name: &'static str) -> GlslType {
        GlslType {
            name,
            len: 0,
            size: 8,
            align: 8,
            kind: TypeKind::Reference,
        }
    }

    /// A struct of `size` bytes (already a multiple of `align`) aligned to `align`.
    pub const fn record(name: &'static str, size: usize, align: usize) -> GlslType {
        GlslType {
            name,
            len: 0,
            size,
            align,
            kind: TypeKind::Struct,
        }
    }

    /// The type a field names after `as`: the built-in of that name (see [`glsl`]), else
    /// the `buffer_reference` block of that name.
    pub const fn named(name: &'static str) -> GlslType {
        let mut i = 0;
        while i < glsl::ALL.len() {
            if str_eq(glsl::ALL[i].name, name) {
                return glsl::ALL[i];
            }
            i += 1;
        }
        GlslType::reference(name)
    }

    /// `layout`'s members in place of one field (`as ..`).
    pub const fn inline(layout: &'static StructLayout) -> GlslType {
        GlslType {
            name: layout.name,
            len: 0,
            size: layout.size,
            align: layout.align(),
            kind: TypeKind::Inline(layout),
        }
    }

    /// `len` elements of `element`, std430: the stride is the element's size rounded up to
    /// its alignment.
    pub const fn array(element: GlslType, len: usize) -> GlslType {
        assert!(
            element.len == 0,
            "gpu_layout: arrays of arrays are not supported"
        );
        assert!(len > 0, "gpu_layout: an array needs at least one element");
        GlslType {
            len,
            size: round_up(element.size, element.align) * len,
            ..element
        }
    }
}

/// The built-in GLSL types by their GLSL names, for `as [element; length]` in a field.
#[allow(non_upper_case_globals)]
pub mod glsl {
    use super::GlslType;

    pub const uint: GlslType = GlslType::builtin("uint", 4, 4);
    pub const int: GlslType = GlslType::builtin("int", 4, 4);
    pub const float: GlslType = GlslType::builtin("float", 4, 4);
    /// Needs `GL_EXT_shader_explicit_arithmetic_types_int64` in the shader.
    pub const uint64_t: GlslType = GlslType::builtin("uint64_t", 8, 8);
    pub const vec2: GlslType = GlslType::builtin("vec2", 8, 8);
    pub const vec3: GlslType = GlslType::builtin("vec3", 12, 16);
    pub const vec4: GlslType = GlslType::builtin("vec4", 16, 16);
    pub const uvec2: GlslType = GlslType::builtin("uvec2", 8, 8);
    pub const uvec3: GlslType = GlslType::builtin("uvec3", 12, 16);
    pub const uvec4: GlslType = GlslType::builtin("uvec4", 16, 16);
    pub const ivec2: GlslType = GlslType::builtin("ivec2", 8, 8);
    pub const ivec3: GlslType = GlslType::builtin("ivec3", 12, 16);
    pub const ivec4: GlslType = GlslType::builtin("ivec4", 16, 16);
    /// Column-major, four `vec4` columns.
    pub const mat4: GlslType = GlslType::builtin("mat4", 64, 16);

    /// Every built-in above.
    pub const ALL: [GlslType; 14] = [
        uint, int, float, uint64_t, vec2, vec3, vec4, uvec2, uvec3, uvec4, ivec2, ivec3, ivec4,
        mat4,
    ];
}

/// A Rust type's GLSL type when a field names none after `as`.
pub trait Glsl {
    const GLSL: GlslType;
}

macro_rules! impl_glsl {
    ($($rust:ty => $glsl:ident),* $(,)?) => {
        $(impl Glsl for $rust {
            const GLSL: GlslType = glsl::$glsl;
        })*
    };
}

impl_glsl! {
    u32 => uint, i32 => int, f32 => float, u64 => uint64_t,
    [f32; 2] => vec2, [f32; 3] => vec3, [f32; 4] => vec4,
    [u32; 2] => uvec2, [u32; 3] => uvec3, [u32; 4] => uvec4,
    [i32; 2] => ivec2, [i32; 3] => ivec3, [i32; 4] => ivec4,
    [[f32; 4]; 4] => mat4,
    glam::Vec2 => vec2, glam::Vec3 => vec3, glam::Vec4 => vec4,
    glam::UVec2 => uvec2, glam::UVec3 => uvec3, glam::UVec4 => uvec4,
    glam::IVec2 => ivec2, glam::IVec3 => ivec3, glam::IVec4 => ivec4,
    glam::Mat4 => mat4,
}

/// Whether a struct is a record (an element of buffer arrays, or a member of other structs)
/// or a push-constant block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StructKind {
    /// Its size must be a whole std430 stride, so arrays of it match.
    Record,
    /// At most [`MAX_PUSH_BYTES`]; its size is where its last member ends.
    Push,
}

/// The push-constant bytes every Vulkan device offers (`maxPushConstantsSize` >= 128).
pub const MAX_PUSH_BYTES: usize = 128;

/// One field of a [`StructLayout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: &'static str,
    pub ty: GlslType,
    /// Byte offset in the Rust struct.
    pub offset: usize,
    /// Bytes of the Rust field.
    pub rust_size: usize,
    /// The field's attributes as written (`doc = r" ..."` for its doc comment).
    pub attrs: &'static [&'static str],
}

/// A struct's Rust layout and its GLSL declaration, made by the macros.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StructLayout {
    /// The Rust and GLSL name.
    pub name: &'static str,
    pub kind: StructKind,
    /// The file that declares it, as `file!()` gives it.
    pub source: &'static str,
    /// The struct's attributes as written (doc comments among them).
    pub attrs: &'static [&'static str],
    pub fields: &'static [Field],
    /// `size_of` the Rust struct.
    pub size: usize,
}

/// Implemented by the macros: the struct's [`StructLayout`].
pub trait GpuStruct: bytemuck::Pod {
    const LAYOUT: StructLayout;
}

const fn round_up(x: usize, align: usize) -> usize {
    x.div_ceil(align) * align
}

impl StructLayout {
    /// std430 alignment: the largest of its members'.
    pub const fn align(&self) -> usize {
        let mut align = 4;
        let mut i = 0;
        while i < self.fields.len() {
            if self.fields[i].ty.align > align {
                align = self.fields[i].ty.align;
            }
            i += 1;
        }
        align
    }

    /// The struct as the type of a field of another.
    pub const fn glsl_type(&self) -> GlslType {
        GlslType::record(self.name, self.size, self.align())
    }
}

/// Where a struct's Rust layout departs from GLSL's, as [`check`] finds it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mismatch {
    /// The field is at `rust` bytes in Rust but std430 puts it at `glsl`.
    Offset {
        field: &'static str,
        rust: usize,
        glsl: usize,
    },
    /// The Rust field is `rust` bytes, its GLSL type `glsl`.
    Size {
        field: &'static str,
        rust: usize,
        glsl: usize,
    },
    /// The Rust struct is `rust` bytes; GLSL's is `glsl` (a record's std430 size is where
    /// its last member ends rounded up to its alignment, which is also its array stride).
    StructSize { rust: usize, glsl: usize },
    /// A push-constant block larger than [`MAX_PUSH_BYTES`].
    PushTooLarge { size: usize },
}

impl Mismatch {
    /// The field it concerns, if any.
    pub const fn field(&self) -> Option<&'static str> {
        match *self {
            Mismatch::Offset { field, .. } | Mismatch::Size { field, .. } => Some(field),
            Mismatch::StructSize { .. } | Mismatch::PushTooLarge { .. } => None,
        }
    }
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Mismatch::Offset { field, rust, glsl } => write!(
                f,
                "field `{field}` is at byte {rust} in Rust but std430 puts it at byte {glsl}"
            ),
            Mismatch::Size { field, rust, glsl } => write!(
                f,
                "field `{field}` is {rust} bytes in Rust but its GLSL type is {glsl} bytes"
            ),
            Mismatch::StructSize { rust, glsl } => write!(
                f,
                "the struct is {rust} bytes in Rust but {glsl} bytes in GLSL std430"
            ),
            Mismatch::PushTooLarge { size } => write!(
                f,
                "the push constants are {size} bytes, more than the {MAX_PUSH_BYTES} every \
                 device offers"
            ),
        }
    }
}

/// Checks `layout`'s Rust offsets and sizes against GLSL's std430 rules: each field where
/// std430 places it after the one before (rounded up to its type's alignment) and as large
/// as its type; a record as large as its std430 stride, a push block as large as its members
/// and within [`MAX_PUSH_BYTES`]. The macros run it at compile time.
pub const fn check(layout: &StructLayout) -> Result<(), Mismatch> {
    let mut glsl = 0;
    let mut i = 0;
    while i < layout.fields.len() {
        let f = &layout.fields[i];
        if let TypeKind::Inline(inner) = f.ty.kind {
            // Each member of `inner` where std430 puts it after the one before, the first
            // after this struct's previous member; `inner` ends where its last member does.
            let start = f.offset;
            let mut j = 0;
            while j < inner.fields.len() {
                let g = &inner.fields[j];
                assert!(
                    !matches!(g.ty.kind, TypeKind::Inline(_)),
                    "gpu_layout: an inlined struct cannot inline another"
                );
                glsl = round_up(glsl, g.ty.align);
                if start + g.offset != glsl {
                    return Err(Mismatch::Offset {
                        field: g.name,
                        rust: start + g.offset,
                        glsl,
                    });
                }
                glsl += g.ty.size;
                j += 1;
            }
            if start + inner.size != glsl {
                return Err(Mismatch::Size {
                    field: f.name,
                    rust: inner.size,
                    glsl: glsl - start,
                });
            }
            i += 1;
            continue;
        }
        glsl = round_up(glsl, f.ty.align);
        if f.offset != glsl {
            return Err(Mismatch::Offset {
                field: f.name,
                rust: f.offset,
                glsl,
            });
        }
        if f.rust_size != f.ty.size {
            return Err(Mismatch::Size {
                field: f.name,
                rust: f.rust_size,
                glsl: f.ty.size,
            });
        }
        glsl += f.ty.size;
        i += 1;
    }
    if let StructKind::Record = layout.kind {
        glsl = round_up(glsl, layout.align());
    }
    if layout.size != glsl {
        return Err(Mismatch::StructSize {
            rust: layout.size,
            glsl,
        });
    }
    if let StructKind::Push = layout.kind
        && layout.size > MAX_PUSH_BYTES
    {
        return Err(Mismatch::PushTooLarge { size: layout.size });
    }
    Ok(())
}

/// Whether [`check`] finds a mismatch at field `name` (for the macros' messages).
#[doc(hidden)]
pub const fn mismatch_at(layout: &StructLayout, name: &str) -> bool {
    match check(layout) {
        Ok(()) => false,
        Err(m) => match m.field() {
            Some(field) => str_eq(field, name),
            None => false,
        },
    }
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// The value of a [`GlslConst`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConstValue {
    /// `u32`, written `<n>u`.
    Uint(u32),
    /// `i32`, written `<n>`.
    Int(i32),
    /// `f32`, written as the shortest decimal that reads back as the same `f32`.
    Float(f32),
}

/// A constant the shaders see as `#define NAME value`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GlslConst {
    pub name: &'static str,
    pub value: ConstValue,
    /// Its doc comment's lines (without `///`), for the GLSL comment above it.
    pub doc: &'static [&'static str],
}

impl GlslConst {
    pub const fn uint(name: &'static str, value: u32) -> GlslConst {
        GlslConst {
            name,
            value: ConstValue::Uint(value),
            doc: &[],
        }
    }
}

/// Constants declared together, as [`gpu_consts!`](crate::gpu_consts) makes them or by hand
/// (for values another declaration owns, such as an enum's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstGroup {
    /// The file that declares them, as `file!()` gives it.
    pub source: &'static str,
    /// The group's doc comment's lines, for the GLSL comment above them.
    pub doc: &'static [&'static str],
    pub consts: &'static [GlslConst],
}

/// What a [`Header`] declares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Item {
    /// `struct Name { members };` (records only).
    Struct(&'static StructLayout),
    /// `#define NAME members` with NAME the struct's name in SCREAMING_SNAKE_CASE, for
    /// `layout(push_constant) uniform Push { NAME } pc;`, or for a record whose members name
    /// `buffer_reference` types that must be declared first (`struct Name { NAME };`).
    Members(&'static StructLayout),
    /// `#define NAME value` for each constant.
    Consts(&'static ConstGroup),
}

/// One generated file, `shaders/common/generated/<name>.glsl`, included by the shaders as
/// `#include "generated/<name>.glsl"`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Header {
    /// The file's stem.
    pub name: &'static str,
    /// What it holds, for its opening comment.
    pub doc: &'static str,
    pub items: &'static [Item],
}

/// The folder of the generated headers, relative to the workspace root.
pub const GENERATED_DIR: &str = "shaders/common/generated";

impl Header {
    /// Its path relative to the workspace root.
    pub fn path(&self) -> String {
        format!("{GENERATED_DIR}/{}.glsl", self.name)
    }

    /// The Rust files its items are declared in, relative to the workspace root, in order.
    pub fn sources(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for item in self.items {
            let source = match item {
                Item::Struct(l) | Item::Members(l) => l.source,
                Item::Consts(g) => g.source,
            };
            let source = workspace_path(source);
            if !out.contains(&source) {
                out.push(source);
            }
        }
        out
    }

    /// The file's text: the "generated by" line, an include guard and each item in order.
    /// Errors on a layout [`check`] refuses, a push block declared as a struct, or a name
    /// declared twice.
    pub fn render(&self) -> Result<String, String> {
        let mut names: Vec<String> = Vec::new();
        let mut declare = |name: String| {
            if names.contains(&name) {
                Err(format!("{}: `{name}` is declared twice", self.path()))
            } else {
                names.push(name);
                Ok(())
            }
        };
        let guard = format!("GENERATED_{}_GLSL", screaming_snake(self.name));
        let mut out = format!(
            "// generated by cargo xtask codegen from {}; do not edit\n",
            self.sources().join(", ")
        );
        for line in self.doc.lines() {
            push_comment(&mut out, "", line);
        }
        out.push_str(&format!("#ifndef {guard}\n#define {guard}\n"));
        for item in self.items {
            out.push('\n');
            match item {
                Item::Struct(l) | Item::Members(l) => {
                    check(l).map_err(|m| format!("{}: {}: {m}", self.path(), l.name))?;
                }
                Item::Consts(_) => {}
            }
            match item {
                Item::Struct(l) => {
                    if l.kind == StructKind::Push {
                        return Err(format!(
                            "{}: {} is a push-constant block; declare it with Item::Members",
                            self.path(),
                            l.name
                        ));
                    }
                    declare(l.name.to_string())?;
                    render_struct(&mut out, l);
                }
                Item::Members(l) => {
                    declare(members_macro(l.name))?;
                    render_members(&mut out, l);
                }
                Item::Consts(g) => {
                    for line in g.doc {
                        push_comment(&mut out, "", line.strip_prefix(' ').unwrap_or(line));
                    }
                    for c in g.consts {
                        declare(c.name.to_string())?;
                        for line in c.doc {
                            push_comment(&mut out, "", line.strip_prefix(' ').unwrap_or(line));
                        }
                        out.push_str(&format!("#define {} {}\n", c.name, const_text(c.value)));
                    }
                }
            }
        }
        out.push_str("\n#endif\n");
        Ok(out)
    }
}

/// The name of the macro holding a struct's members: `RaysPush` gives `RAYS_PUSH`.
pub fn members_macro(struct_name: &str) -> String {
    screaming_snake(struct_name)
}

/// `CamelCase` or `snake_case` to `SCREAMING_SNAKE_CASE` (`GpuRay` -> `GPU_RAY`,
/// `RTPush` -> `RT_PUSH`).
fn screaming_snake(name: &str) -> String {
    let chars: Vec<char> = name.chars().collect();
    let mut out = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            let prev = chars[i - 1];
            let next_lower = chars.get(i + 1).is_some_and(|n| n.is_ascii_lowercase());
            if prev.is_ascii_lowercase()
                || prev.is_ascii_digit()
                || (prev.is_ascii_uppercase() && next_lower)
            {
                out.push('_');
            }
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

/// `file!()`'s path relative to the workspace root: `crates/...` or `xtask/...` with `.`
/// and `..` resolved, whatever folder the compiler was given it from.
fn workspace_path(file: &str) -> String {
    let mut parts: Vec<&str> = Vec::new();
    for part in file.split(['/', '\\']) {
        match part {
            "" | "." => {}
            ".." => {
                parts.pop();
            }
            p => parts.push(p),
        }
    }
    let start = parts
        .iter()
        .rposition(|p| *p == "crates" || *p == "xtask")
        .unwrap_or(0);
    parts[start..].join("/")
}

fn push_comment(out: &mut String, indent: &str, line: &str) {
    let line = line.trim_end();
    if line.is_empty() {
        out.push_str(&format!("{indent}//\n"));
    } else {
        out.push_str(&format!("{indent}// {line}\n"));
    }
}

/// The doc-comment lines among attributes as the macros record them (`doc = r" text"`,
/// `doc = r#" text "#`, `doc = " text"`), each without its leading space; other
/// attributes are skipped.
pub fn doc_lines(attrs: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    for attr in attrs {
        let Some(rest) = attr.strip_prefix("doc") else {
            continue;
        };
        let Some(lit) = rest.trim_start().strip_prefix('=') else {
            continue;
        };
        let text = string_literal(lit.trim());
        for line in text.lines() {
            out.push(line.strip_prefix(' ').unwrap_or(line).to_string());
        }
        if text.is_empty() {
            out.push(String::new());
        }
    }
    out
}

/// The text of a Rust string literal as `stringify!` writes one: raw (`r"..."`,
/// `r#"..."#`) or plain with escapes.
fn string_literal(lit: &str) -> String {
    if let Some(raw) = lit.strip_prefix('r') {
        let hashes = raw.len() - raw.trim_start_matches('#').len();
        let body = &raw[hashes..];
        let body = body.strip_prefix('"').unwrap_or(body);
        let body = &body[..body.len().saturating_sub(hashes)];
        return body.strip_suffix('"').unwrap_or(body).to_string();
    }
    let body = lit.strip_prefix('"').unwrap_or(lit);
    let body = body.strip_suffix('"').unwrap_or(body);
    let mut out = String::new();
    let mut chars = body.chars();
    while let Some(c) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some('n') => out.push('\n'),
            Some('t') => out.push('\t'),
            Some(other) => out.push(other),
            None => {}
        }
    }
    out
}

/// The first paragraph of a doc comment.
fn first_paragraph(lines: &[String]) -> Vec<String> {
    lines
        .iter()
        .take_while(|l| !l.trim().is_empty())
        .cloned()
        .collect()
}

fn field_decl(f: &Field) -> String {
    if f.ty.len == 0 {
        format!("{} {};", f.ty.name, f.name)
    } else {
        format!("{} {}[{}];", f.ty.name, f.name, f.ty.len)
    }
}

/// One member of a struct's GLSL declaration, inlined structs expanded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Member {
    pub name: &'static str,
    /// Its declaration, `vec3 direction;` or `uint pad[3];`.
    pub decl: String,
    /// Byte offset in the Rust struct.
    pub offset: usize,
    /// Its doc comment's lines.
    pub doc: Vec<String>,
}

impl StructLayout {
    /// The GLSL members in order, inlined structs' members in their place.
    pub fn members(&self) -> Vec<Member> {
        fn push(fields: &[Field], base: usize, out: &mut Vec<Member>) {
            for f in fields {
                match f.ty.kind {
                    TypeKind::Inline(inner) => push(inner.fields, base + f.offset, out),
                    _ => out.push(Member {
                        name: f.name,
                        decl: field_decl(f),
                        offset: base + f.offset,
                        doc: doc_lines(f.attrs),
                    }),
                }
            }
        }
        let mut out = Vec::new();
        push(self.fields, 0, &mut out);
        out
    }

    /// The members as one line, `vec3 direction; uint kind;`, for a struct or block body.
    pub fn glsl_members(&self) -> String {
        let decls: Vec<String> = self.members().into_iter().map(|m| m.decl).collect();
        decls.join(" ")
    }
}

fn render_struct(out: &mut String, l: &StructLayout) {
    for line in first_paragraph(&doc_lines(l.attrs)) {
        push_comment(out, "", &line);
    }
    out.push_str(&format!("struct {} {{\n", l.name));
    for m in l.members() {
        for line in &m.doc {
            push_comment(out, "    ", line);
        }
        out.push_str(&format!("    {}\n", m.decl));
    }
    out.push_str("};\n");
}

fn render_members(out: &mut String, l: &StructLayout) {
    let name = members_macro(l.name);
    for line in first_paragraph(&doc_lines(l.attrs)) {
        push_comment(out, "", &line);
    }
    push_comment(out, "", &format!("{name}: the members of {}.", l.name));
    let members = l.members();
    for m in &members {
        if let Some((first, rest)) = m.doc.split_first() {
            push_comment(out, "", &format!("  {}: {first}", m.name));
            for line in rest {
                push_comment(out, "", &format!("    {line}"));
            }
        }
    }
    out.push_str(&format!("#define {name} \\\n"));
    let decls: Vec<&str> = members.iter().map(|m| m.decl.as_str()).collect();
    out.push_str(&format!("    {}\n", decls.join(" \\\n    ")));
}

fn const_text(value: ConstValue) -> String {
    match value {
        ConstValue::Uint(v) if v > 0xFFFF => format!("0x{v:X}u"),
        ConstValue::Uint(v) => format!("{v}u"),
        ConstValue::Int(v) => format!("{v}"),
        // Debug prints the shortest decimal that reads back as the same f32, always with a
        // `.` or an exponent, so GLSL reads a float.
        ConstValue::Float(v) => format!("{v:?}"),
    }
}

/// Declares a `#[repr(C)]` struct shared with the shaders as a record (an element of buffer
/// arrays, or a member of other shared structs): `Clone`, `Copy`, [`bytemuck::Pod`],
/// [`GpuStruct`](crate::gpu_layout::GpuStruct) and [`Glsl`](crate::gpu_layout::Glsl) (so
/// other declarations may hold it). Its fields' offsets and sizes are checked against
/// GLSL std430 at compile time; see [the module](crate::gpu_layout) for the syntax.
#[macro_export]
macro_rules! gpu_struct {
    ($($body:tt)*) => { $crate::__gpu_struct!(Record; $($body)*); };
}

/// Declares a `#[repr(C)]` push-constant struct, as [`gpu_struct!`](crate::gpu_struct)
/// does a record: checked against std430 and [`MAX_PUSH_BYTES`](crate::gpu_layout::MAX_PUSH_BYTES)
/// at compile time, its GLSL a member list ([`Item::Members`](crate::gpu_layout::Item)).
#[macro_export]
macro_rules! gpu_push {
    ($($body:tt)*) => { $crate::__gpu_struct!(Push; $($body)*); };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __gpu_struct {
    (
        $kind:ident;
        $(#[$meta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[$fmeta:meta])*
                $fvis:vis $field:ident : $fty:ty $(as $glsl:tt)?
            ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy)]
        $vis struct $name {
            $(
                $(#[$fmeta])*
                $fvis $field: $fty,
            )*
        }

        // SAFETY: `repr(C)`, every field is `Pod` and the fields fill the struct without
        // padding (both asserted below), which is what `Pod` and `Zeroable` require.
        unsafe impl $crate::gpu_layout::__bytemuck::Zeroable for $name {}
        unsafe impl $crate::gpu_layout::__bytemuck::Pod for $name {}

        impl $crate::gpu_layout::GpuStruct for $name {
            const LAYOUT: $crate::gpu_layout::StructLayout = $crate::gpu_layout::StructLayout {
                name: stringify!($name),
                kind: $crate::gpu_layout::StructKind::$kind,
                source: file!(),
                attrs: &[$(stringify!($meta)),*],
                fields: &[$(
                    $crate::gpu_layout::Field {
                        name: stringify!($field),
                        ty: $crate::__gpu_glsl_type!($fty $(, $glsl)?),
                        offset: ::core::mem::offset_of!($name, $field),
                        rust_size: ::core::mem::size_of::<$fty>(),
                        attrs: &[$(stringify!($fmeta)),*],
                    }
                ),*],
                size: ::core::mem::size_of::<$name>(),
            };
        }

        $crate::__gpu_glsl_impl!($kind $name);

        const _: () = {
            const fn is_pod<T: $crate::gpu_layout::__bytemuck::Pod>() {}
            $(is_pod::<$fty>();)*
            assert!(
                ::core::mem::size_of::<$name>() == 0 $(+ ::core::mem::size_of::<$fty>())*,
                concat!(
                    "gpu_layout: ", stringify!($name),
                    " has padding between or after its fields; declare it as explicit fields"
                )
            );
            let layout = &<$name as $crate::gpu_layout::GpuStruct>::LAYOUT;
            $(
                if $crate::gpu_layout::mismatch_at(layout, stringify!($field)) {
                    panic!(concat!(
                        "gpu_layout: ", stringify!($name), ".", stringify!($field),
                        " is not where GLSL std430 puts it, or not the size of its GLSL type \
                         (caustics_core::gpu_layout::check says which)"
                    ));
                }
            )*
            if $crate::gpu_layout::check(layout).is_err() {
                panic!(concat!(
                    "gpu_layout: the size of ", stringify!($name),
                    " is not its GLSL std430 size (caustics_core::gpu_layout::check says why)"
                ));
            }
        };
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __gpu_glsl_impl {
    (Record $name:ident) => {
        impl $crate::gpu_layout::Glsl for $name {
            const GLSL: $crate::gpu_layout::GlslType =
                <$name as $crate::gpu_layout::GpuStruct>::LAYOUT.glsl_type();
        }
    };
    (Push $name:ident) => {};
}

#[doc(hidden)]
#[macro_export]
macro_rules! __gpu_glsl_type {
    ($fty:ty) => {
        <$fty as $crate::gpu_layout::Glsl>::GLSL
    };
    ($fty:ty, [$element:ident; $len:literal]) => {
        $crate::gpu_layout::GlslType::array($crate::gpu_layout::glsl::$element, $len)
    };
    ($fty:ty, ..) => {
        $crate::gpu_layout::GlslType::inline(&<$fty as $crate::gpu_layout::GpuStruct>::LAYOUT)
    };
    ($fty:ty, $name:ident) => {
        $crate::gpu_layout::GlslType::named(stringify!($name))
    };
}

/// Declares constants the shaders share, each a Rust `const` and, in the group's
/// [`ConstGroup`](crate::gpu_layout::ConstGroup), a GLSL `#define` of the same name. Types:
/// `u32` (GLSL `uint`), `i32` (`int`) and `f32` (`float`).
///
/// ```
/// caustics_core::gpu_consts! {
///     /// Bits of the direct-light pass's `flags`.
///     pub const DIRECT_FLAGS = [
///         /// The sky lights the scene.
///         pub const FLAG_SKY: u32 = 1;
///         pub const FLAG_MIRROR_CAUSTICS: u32 = 1 << 1;
///     ];
/// }
/// assert_eq!(FLAG_MIRROR_CAUSTICS, 2);
/// assert_eq!(DIRECT_FLAGS.consts[1].name, "FLAG_MIRROR_CAUSTICS");
/// ```
#[macro_export]
macro_rules! gpu_consts {
    (
        $(#[doc = $gdoc:literal])*
        $gvis:vis const $group:ident = [
            $(
                $(#[doc = $doc:literal])*
                $vis:vis const $name:ident : $ty:ident = $value:expr;
            )*
        ];
    ) => {
        $(
            $(#[doc = $doc])*
            $vis const $name: $ty = $value;
        )*
        $(#[doc = $gdoc])*
        $gvis const $group: $crate::gpu_layout::ConstGroup = $crate::gpu_layout::ConstGroup {
            source: file!(),
            doc: &[$($gdoc),*],
            consts: &[$(
                $crate::gpu_layout::GlslConst {
                    name: stringify!($name),
                    value: $crate::__gpu_const_value!($ty, $name),
                    doc: &[$($doc),*],
                }
            ),*],
        };
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! __gpu_const_value {
    (u32, $v:expr) => {
        $crate::gpu_layout::ConstValue::Uint($v)
    };
    (i32, $v:expr) => {
        $crate::gpu_layout::ConstValue::Int($v)
    };
    (f32, $v:expr) => {
        $crate::gpu_layout::ConstValue::Float($v)
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::gpu_struct! {
        /// A record with a vec3 and a scalar packed into 16 bytes.
        #[derive(Debug, Default, PartialEq)]
        struct Packed {
            /// The direction.
            direction: [f32; 3],
            kind: u32,
            colour: glam::Vec4,
        }
    }

    crate::gpu_push! {
        /// Test push constants.
        struct TestPush {
            src: u64 as DenoiseIn,
            width: u32,
            height: i32,
            packed: Packed,
            count: u32,
            pad: [u32; 3] as [uint; 3],
            scene_origin: [f32; 3],
            first: u32,
        }
    }

    crate::gpu_push! {
        /// A push block that extends another.
        struct ExtendedPush {
            /// Not in the GLSL: its members are.
            base: TestPush as ..,
            extra: [f32; 4],
        }
    }

    crate::gpu_consts! {
        /// Test flags.
        const TEST_FLAGS = [
            /// The first.
            const FLAG_A: u32 = 1;
            const NEG: i32 = -3;
            const BIG: f32 = 8.0e4;
            const ALL: u32 = u32::MAX;
        ];
    }

    /// The std430 offsets a shader compiler gives these members (checked by hand against
    /// glslang's reflection of the same block).
    #[test]
    fn offsets_are_std430() {
        let l = TestPush::LAYOUT;
        let offsets: Vec<(&str, usize)> = l.fields.iter().map(|f| (f.name, f.offset)).collect();
        assert_eq!(
            offsets,
            [
                ("src", 0),
                ("width", 8),
                ("height", 12),
                ("packed", 16),
                ("count", 48),
                ("pad", 52),
                ("scene_origin", 64),
                ("first", 76)
            ]
        );
        assert_eq!(l.size, 80);
        assert_eq!(Packed::GLSL, GlslType::record("Packed", 32, 16));
        assert_eq!(check(&l), Ok(()));
    }

    fn field(name: &'static str, ty: GlslType, offset: usize, rust_size: usize) -> Field {
        Field {
            name,
            ty,
            offset,
            rust_size,
            attrs: &[],
        }
    }

    fn layout(kind: StructKind, fields: Vec<Field>, size: usize) -> StructLayout {
        StructLayout {
            name: "Bad",
            kind,
            source: file!(),
            attrs: &[],
            fields: Vec::leak(fields),
            size,
        }
    }

    /// Layouts written by hand as a Rust compiler would lay out structs the macros refuse.
    #[test]
    fn mismatched_layouts_are_refused() {
        // `[f32; 3], [f32; 3]`: Rust puts the second at 12, std430 at 16.
        let two_vec3 = layout(
            StructKind::Record,
            vec![
                field("a", glsl::vec3, 0, 12),
                field("b", glsl::vec3, 12, 12),
                field("pad", glsl::vec2, 24, 8),
            ],
            32,
        );
        assert_eq!(
            check(&two_vec3),
            Err(Mismatch::Offset {
                field: "b",
                rust: 12,
                glsl: 16
            })
        );
        assert!(mismatch_at(&two_vec3, "b") && !mismatch_at(&two_vec3, "a"));
        // A `u32` after a `u32`, declared vec4 in GLSL by mistake: wrong size, then offset.
        let wrong_size = layout(
            StructKind::Push,
            vec![field("a", glsl::uint, 0, 4), field("b", glsl::vec4, 4, 4)],
            8,
        );
        assert_eq!(
            check(&wrong_size),
            Err(Mismatch::Offset {
                field: "b",
                rust: 4,
                glsl: 16
            })
        );
        let wrong_size = layout(
            StructKind::Push,
            vec![field("a", glsl::uint, 0, 4), field("b", glsl::uvec2, 8, 4)],
            12,
        );
        assert_eq!(
            check(&wrong_size),
            Err(Mismatch::Size {
                field: "b",
                rust: 4,
                glsl: 8
            })
        );
        // A record whose size is not its stride: vec4 then float is 20 bytes in Rust with
        // `[f32; 4]`, 32 in std430.
        let short = layout(
            StructKind::Record,
            vec![
                field("a", glsl::vec4, 0, 16),
                field("b", glsl::float, 16, 4),
            ],
            20,
        );
        assert_eq!(
            check(&short),
            Err(Mismatch::StructSize { rust: 20, glsl: 32 })
        );
        // The same as push constants is fine: a block ends where its last member does.
        let push = StructLayout {
            kind: StructKind::Push,
            ..short
        };
        assert_eq!(check(&push), Ok(()));
        let big = layout(
            StructKind::Push,
            vec![field("a", GlslType::array(glsl::vec4, 9), 0, 144)],
            144,
        );
        assert_eq!(check(&big), Err(Mismatch::PushTooLarge { size: 144 }));
        assert!(
            check(&two_vec3)
                .unwrap_err()
                .to_string()
                .contains("field `b` is at byte 12 in Rust but std430 puts it at byte 16")
        );
        // A vec3 array's stride is 16.
        assert_eq!(GlslType::array(glsl::vec3, 3).size, 48);
        assert_eq!(GlslType::named("mat4"), glsl::mat4);
        assert_eq!(
            GlslType::named("DenoiseIn"),
            GlslType::reference("DenoiseIn")
        );
    }

    #[test]
    fn renders_structs_members_and_constants() {
        const HEADER: Header = Header {
            name: "test_pass",
            doc: "The test pass.\nSecond line.",
            items: &[
                Item::Consts(&TEST_FLAGS),
                Item::Struct(&Packed::LAYOUT),
                Item::Members(&TestPush::LAYOUT),
            ],
        };
        let text = HEADER.render().unwrap();
        let expected = "\
// generated by cargo xtask codegen from crates/caustics-core/src/gpu_layout.rs; do not edit
// The test pass.
// Second line.
#ifndef GENERATED_TEST_PASS_GLSL
#define GENERATED_TEST_PASS_GLSL

// Test flags.
// The first.
#define FLAG_A 1u
#define NEG -3
#define BIG 80000.0
#define ALL 0xFFFFFFFFu

// A record with a vec3 and a scalar packed into 16 bytes.
struct Packed {
    // The direction.
    vec3 direction;
    uint kind;
    vec4 colour;
};

// Test push constants.
// TEST_PUSH: the members of TestPush.
#define TEST_PUSH \\
    DenoiseIn src; \\
    uint width; \\
    int height; \\
    Packed packed; \\
    uint count; \\
    uint pad[3]; \\
    vec3 scene_origin; \\
    uint first;

#endif
";
        assert_eq!(text, expected);
        assert_eq!(HEADER.path(), "shaders/common/generated/test_pass.glsl");
        assert_eq!(FLAG_A | BIG as u32, 80001);
        assert_eq!((NEG, ALL), (-3, u32::MAX));
    }

    #[test]
    fn inlined_members_continue_the_layout() {
        assert_eq!(check(&ExtendedPush::LAYOUT), Ok(()));
        assert_eq!(ExtendedPush::LAYOUT.size, 96);
        let header = Header {
            name: "inline",
            doc: "",
            items: &[Item::Members(&ExtendedPush::LAYOUT)],
        };
        let text = header.render().unwrap();
        assert!(
            text.contains("    uint first; \\\n    vec4 extra;\n"),
            "{text}"
        );
        assert!(text.contains("#define EXTENDED_PUSH \\\n    DenoiseIn src; \\\n"));
        // Inlined after a lone uint, TestPush's members would not be where its layout has
        // them: std430 puts its `packed` at 32 in the outer block, 16 + 4 rounded up.
        let base = TestPush::LAYOUT;
        let shifted = layout(
            StructKind::Push,
            vec![
                field("count", glsl::uint, 0, 4),
                field("pad", glsl::uint, 4, 4),
                field("base", GlslType::inline(Box::leak(Box::new(base))), 8, 80),
            ],
            88,
        );
        assert_eq!(
            check(&shifted),
            Err(Mismatch::Offset {
                field: "packed",
                rust: 24,
                glsl: 32
            })
        );
    }

    #[test]
    fn refuses_push_structs_and_duplicate_names() {
        let push_as_struct = Header {
            name: "bad",
            doc: "",
            items: &[Item::Struct(&TestPush::LAYOUT)],
        };
        assert!(
            push_as_struct
                .render()
                .unwrap_err()
                .contains("Item::Members")
        );
        let twice = Header {
            name: "bad",
            doc: "",
            items: &[Item::Consts(&TEST_FLAGS), Item::Consts(&TEST_FLAGS)],
        };
        assert!(
            twice
                .render()
                .unwrap_err()
                .contains("`FLAG_A` is declared twice")
        );
    }

    #[test]
    fn names_and_paths() {
        assert_eq!(screaming_snake("RaysPush"), "RAYS_PUSH");
        assert_eq!(screaming_snake("GpuRay"), "GPU_RAY");
        assert_eq!(screaming_snake("RTPipelinePush"), "RT_PIPELINE_PUSH");
        assert_eq!(screaming_snake("refracted_mesh"), "REFRACTED_MESH");
        assert_eq!(
            workspace_path("crates/caustics-core/src/./shader_types.rs"),
            "crates/caustics-core/src/shader_types.rs"
        );
        assert_eq!(
            workspace_path("xtask/src/../../crates/caustics-gpu/tests/support/layouts.rs"),
            "crates/caustics-gpu/tests/support/layouts.rs"
        );
        assert_eq!(
            workspace_path("/home/ci/caustics/crates/a/src/b.rs"),
            "crates/a/src/b.rs"
        );
        assert_eq!(
            doc_lines(&[
                "doc = r\" One.\"",
                "derive(Debug)",
                "doc = r#\" Two \"q\"\"#"
            ]),
            ["One.", "Two \"q\""]
        );
        assert_eq!(doc_lines(&["doc = \" a \\\"b\\\"\""]), ["a \"b\""]);
    }
}
