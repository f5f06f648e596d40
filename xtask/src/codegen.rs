//! `cargo xtask codegen [--check]`: the GLSL of the structs and constants declared in Rust.
//!
//! Inputs: the [`Header`]s each crate lists in its `glsl_headers()` (declared with
//! `caustics_core::gpu_layout`'s macros), and those of the caustics-gpu tests' shaders
//! (`crates/caustics-gpu/tests/support/layouts.rs`, compiled here by path).
//! Outputs: `shaders/common/generated/<name>.glsl`, one per header, committed like the SPIR-V.
//!
//! `build` writes every header and deletes `.glsl` files in that folder that no header
//! produces. `check` changes nothing and reports files that differ, are missing, or have no
//! declaration behind them; it also compiles, for every declared struct, a probe shader that
//! declares its members and compares the offsets glslang gives them with the Rust offsets
//! ([`glslang_mismatches`]), a check of the std430 rules the macros apply that does not rest
//! on their implementation.

use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

use std::process::Command;

use caustics_core::gpu_layout::{GENERATED_DIR, Header, Item, StructKind, StructLayout, TypeKind};

#[path = "../../crates/caustics-gpu/tests/support/layouts.rs"]
#[allow(dead_code)]
mod gpu_test_layouts;

const FIX: &str = "run `cargo xtask codegen` and commit the result";

/// Every crate's headers.
pub fn headers() -> Vec<Header> {
    let mut all = caustics_core::glsl_headers();
    all.extend(caustics_trace::glsl_headers());
    all.extend(caustics_denoise::glsl_headers());
    all.extend(caustics_raster::glsl_headers());
    // caustics-frame's one layout, reached through its public `LayerImages`.
    all.push(caustics_frame::LayerImages::GLSL);
    all.push(gpu_test_layouts::GLSL);
    all
}

/// What `build` did.
#[derive(Debug)]
pub struct BuildReport {
    pub written: usize,
    pub removed: Vec<PathBuf>,
}

impl fmt::Display for BuildReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for p in &self.removed {
            writeln!(f, "removed {} (no declaration generates it)", p.display())?;
        }
        write!(f, "{} header(s) written to {GENERATED_DIR}/", self.written)
    }
}

/// Why a generated file is stale.
#[derive(Debug, PartialEq, Eq)]
pub enum Stale {
    Differs,
    Missing,
    /// A file in the folder that no header produces.
    Orphan,
}

/// What `check` found.
#[derive(Debug)]
pub struct CheckReport {
    pub checked: usize,
    /// Paths relative to the workspace root, sorted.
    pub stale: Vec<(PathBuf, Stale)>,
    /// The structs compared with glslang's offsets, `None` when glslang was not found.
    pub probed: Option<usize>,
    /// Where glslang lays a struct out otherwise than Rust does.
    pub mismatches: Vec<String>,
}

impl CheckReport {
    pub fn is_clean(&self) -> bool {
        self.stale.is_empty() && self.mismatches.is_empty()
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.probed {
            Some(n) => writeln!(f, "{n} struct layout(s) compared with glslang's offsets")?,
            None => writeln!(
                f,
                "glslangValidator not found: struct layouts not compared with glslang's"
            )?,
        }
        for m in &self.mismatches {
            writeln!(f, "layout mismatch: {m}")?;
        }
        if self.stale.is_empty() {
            return write!(
                f,
                "{} generated header(s) in {GENERATED_DIR}/ are up to date",
                self.checked
            );
        }
        writeln!(f, "stale generated GLSL:")?;
        for (p, why) in &self.stale {
            let why = match why {
                Stale::Differs => "differs from what the Rust declarations give",
                Stale::Missing => "not committed",
                Stale::Orphan => "no declaration generates it",
            };
            writeln!(f, "  {}: {why}", p.display())?;
        }
        write!(f, "{FIX}")
    }
}

/// Each header's path (relative to `root`) and text; an error names a header whose
/// declarations cannot be rendered, or two headers with one path.
fn render_all(headers: &[Header]) -> Result<Vec<(PathBuf, String)>, String> {
    let mut out: Vec<(PathBuf, String)> = Vec::new();
    for h in headers {
        let path = PathBuf::from(h.path());
        if out.iter().any(|(p, _)| *p == path) {
            return Err(format!("two headers write {}", path.display()));
        }
        out.push((path, h.render()?));
    }
    Ok(out)
}

/// `.glsl` files in the generated folder, relative to `root`.
fn existing(root: &Path) -> Result<Vec<PathBuf>, String> {
    let dir = root.join(GENERATED_DIR);
    let entries = match fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(format!("cannot list {}: {e}", dir.display())),
    };
    let mut out = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
        let name = PathBuf::from(entry.file_name());
        if name.extension().is_some_and(|e| e == "glsl") {
            out.push(Path::new(GENERATED_DIR).join(name));
        }
    }
    out.sort();
    Ok(out)
}

/// Writes `headers` under `root` and deletes generated files none of them produces.
pub fn build(root: &Path, headers: &[Header]) -> Result<BuildReport, String> {
    let files = render_all(headers)?;
    let dir = root.join(GENERATED_DIR);
    fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    for (rel, text) in &files {
        let path = root.join(rel);
        // Unchanged files are left alone so their modification time stays.
        if fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
            fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
    }
    let mut removed = Vec::new();
    for rel in existing(root)? {
        if !files.iter().any(|(p, _)| *p == rel) {
            let path = root.join(&rel);
            fs::remove_file(&path).map_err(|e| format!("cannot delete {}: {e}", path.display()))?;
            removed.push(rel);
        }
    }
    Ok(BuildReport {
        written: files.len(),
        removed,
    })
}

/// Compares the files under `root` with what `headers` give.
pub fn check(root: &Path, headers: &[Header]) -> Result<CheckReport, String> {
    let files = render_all(headers)?;
    let mut stale = Vec::new();
    for (rel, text) in &files {
        match fs::read_to_string(root.join(rel)) {
            Ok(committed) if committed == *text => {}
            Ok(_) => stale.push((rel.clone(), Stale::Differs)),
            Err(_) => stale.push((rel.clone(), Stale::Missing)),
        }
    }
    for rel in existing(root)? {
        if !files.iter().any(|(p, _)| *p == rel) {
            stale.push((rel, Stale::Orphan));
        }
    }
    stale.sort_by(|a, b| a.0.cmp(&b.0));
    let (probed, mismatches) = match crate::shaders::find_glslang() {
        Ok(glslang) => {
            let (n, m) = glslang_mismatches(&glslang, headers)?;
            (Some(n), m)
        }
        Err(_) => (None, Vec::new()),
    };
    Ok(CheckReport {
        checked: files.len(),
        stale,
        probed,
        mismatches,
    })
}

/// Every struct the headers declare, in order, with whether it is a header's `Struct`.
fn layouts(headers: &[Header]) -> Vec<(&'static StructLayout, bool)> {
    let mut out = Vec::new();
    for h in headers {
        for item in h.items {
            match item {
                Item::Struct(l) => out.push((*l, true)),
                Item::Members(l) => out.push((*l, false)),
                Item::Consts(_) => {}
            }
        }
    }
    out
}

/// The `buffer_reference` types the fields of `l` name, inlined structs' too.
fn references(l: &StructLayout, out: &mut Vec<&'static str>) {
    for f in l.fields {
        match f.ty.kind {
            TypeKind::Reference if !out.contains(&f.ty.name) => out.push(f.ty.name),
            TypeKind::Inline(inner) => references(inner, out),
            _ => {}
        }
    }
}

/// The probe shader of `l`: a stub for every buffer reference and every struct the headers
/// declare, then `l`'s members as a block (a push-constant block for push constants, a
/// storage block for records) and, for records, the struct in a block before a `uint`,
/// whose offset is the struct's std430 size.
fn probe_source(l: &StructLayout, all: &[(&'static StructLayout, bool)]) -> String {
    let mut refs = Vec::new();
    for (s, _) in all {
        references(s, &mut refs);
    }
    let mut src = String::from(
        "#version 460\n\
         #extension GL_EXT_buffer_reference : require\n\
         #extension GL_EXT_shader_explicit_arithmetic_types_int64 : require\n\
         layout(local_size_x = 1) in;\n",
    );
    for r in refs {
        src.push_str(&format!(
            "layout(buffer_reference, std430) buffer {r} {{ uint x; }};\n"
        ));
    }
    for (s, is_struct) in all {
        if *is_struct {
            src.push_str(&format!("struct {} {{ {} }};\n", s.name, s.glsl_members()));
        }
    }
    let members = l.glsl_members();
    match l.kind {
        StructKind::Push => src.push_str(&format!(
            "layout(push_constant) uniform Probe {{ {members} }} probe;\n"
        )),
        StructKind::Record => src.push_str(&format!(
            "layout(std430, set = 0, binding = 0) buffer Probe {{ {members} }} probe;\n\
             struct ProbeRecord {{ {members} }};\n\
             layout(std430, set = 0, binding = 1) buffer ProbeSize {{ ProbeRecord first; \
             uint after; }} probe_size;\n"
        )),
    }
    src.push_str("void main() {}\n");
    src
}

/// The offsets `glslangValidator -H` decorates the members of block `block` with, by member
/// index.
fn block_offsets(listing: &str, block: &str) -> Vec<(usize, usize)> {
    let tag = format!("({block}) ");
    let mut out = Vec::new();
    for line in listing.lines() {
        let line = line.trim();
        let Some(rest) = line.strip_prefix("MemberDecorate ") else {
            continue;
        };
        let Some((_, rest)) = rest.split_once(&tag) else {
            continue;
        };
        let parts: Vec<&str> = rest.split_whitespace().collect();
        if let [index, "Offset", offset] = parts.as_slice()
            && let (Ok(i), Ok(o)) = (index.parse(), offset.parse())
        {
            out.push((i, o));
        }
    }
    out.sort();
    out
}

/// Compiles a probe shader ([`probe_source`]) per declared struct and reports, per struct,
/// a member whose glslang offset differs from its Rust offset, or a record whose glslang
/// size differs from its Rust size. Returns how many structs it compared.
pub fn glslang_mismatches(
    glslang: &Path,
    headers: &[Header],
) -> Result<(usize, Vec<String>), String> {
    let all = layouts(headers);
    let tmp = crate::shaders::TempDir::new("caustics-xtask-probe")?;
    let mut mismatches = Vec::new();
    for (i, (l, _)) in all.iter().enumerate() {
        let src = tmp.path().join(format!("probe{i}.comp"));
        fs::write(&src, probe_source(l, &all))
            .map_err(|e| format!("cannot write {}: {e}", src.display()))?;
        let out = Command::new(glslang)
            .args(["-V", "--target-env", "vulkan1.2", "-H", "-o"])
            .arg(tmp.path().join(format!("probe{i}.spv")))
            .arg(&src)
            .output()
            .map_err(|e| format!("cannot run {}: {e}", glslang.display()))?;
        let listing = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            mismatches.push(format!(
                "{}: glslang refuses its probe shader:\n{}",
                l.name,
                listing.trim_end()
            ));
            continue;
        }
        let glsl = block_offsets(&listing, "Probe");
        let members = l.members();
        if glsl.len() != members.len() {
            mismatches.push(format!(
                "{}: glslang sees {} members, Rust declares {}",
                l.name,
                glsl.len(),
                members.len()
            ));
            continue;
        }
        for (m, (_, offset)) in members.iter().zip(&glsl) {
            if m.offset != *offset {
                mismatches.push(format!(
                    "{}.{} is at byte {} in Rust but glslang puts it at byte {offset}",
                    l.name, m.name, m.offset
                ));
            }
        }
        if l.kind == StructKind::Record {
            let size = block_offsets(&listing, "ProbeSize")
                .into_iter()
                .find(|(i, _)| *i == 1)
                .map(|(_, o)| o);
            if size != Some(l.size) {
                mismatches.push(format!(
                    "{} is {} bytes in Rust but glslang makes it {size:?}",
                    l.name, l.size
                ));
            }
        }
    }
    Ok((all.len(), mismatches))
}

#[cfg(test)]
mod tests {
    use caustics_core::gpu_layout::{ConstGroup, GlslConst, Item};

    use super::*;
    use crate::shaders::TempDir;

    const FLAGS: ConstGroup = ConstGroup {
        source: file!(),
        doc: &["Test flags."],
        consts: &[GlslConst::uint("FLAG_A", 1)],
    };

    fn header(name: &'static str) -> Header {
        Header {
            name,
            doc: "A test header.",
            items: &[Item::Consts(&FLAGS)],
        }
    }

    #[test]
    fn build_then_check_round_trip() {
        let tmp = TempDir::new("caustics-xtask-codegen").unwrap();
        let root = tmp.path();
        let headers = [header("one"), header("two")];
        let report = check(root, &headers).unwrap();
        assert_eq!(report.stale.len(), 2);
        assert!(report.stale.iter().all(|(_, why)| *why == Stale::Missing));

        let built = build(root, &headers).unwrap();
        assert_eq!(built.written, 2);
        let one = fs::read_to_string(root.join(GENERATED_DIR).join("one.glsl")).unwrap();
        assert!(
            one.starts_with(
                "// generated by cargo xtask codegen from xtask/src/codegen.rs; do not edit\n"
            ),
            "{one}"
        );
        assert!(one.contains("#ifndef GENERATED_ONE_GLSL") && one.contains("#define FLAG_A 1u"));
        assert!(check(root, &headers).unwrap().is_clean());

        // A hand edit, and a file no header produces, are stale and named.
        fs::write(
            root.join(GENERATED_DIR).join("one.glsl"),
            one.replace("1u", "2u"),
        )
        .unwrap();
        fs::write(root.join(GENERATED_DIR).join("old.glsl"), "x").unwrap();
        let report = check(root, &headers).unwrap();
        assert_eq!(
            report.stale,
            vec![
                (PathBuf::from(GENERATED_DIR).join("old.glsl"), Stale::Orphan),
                (
                    PathBuf::from(GENERATED_DIR).join("one.glsl"),
                    Stale::Differs
                ),
            ]
        );
        let text = report.to_string();
        assert!(text.contains("one.glsl") && text.contains(FIX), "{text}");

        let built = build(root, &headers).unwrap();
        assert_eq!(
            built.removed,
            vec![PathBuf::from(GENERATED_DIR).join("old.glsl")]
        );
        assert!(check(root, &headers).unwrap().is_clean());
    }

    #[test]
    fn two_headers_with_one_path_are_refused() {
        let err = render_all(&[header("one"), header("one")]).unwrap_err();
        assert!(err.contains("one.glsl"), "{err}");
    }

    /// The committed headers are what the declarations give, and glslang lays every
    /// declared struct out as Rust does (as `cargo xtask codegen --check` checks in CI).
    #[test]
    fn committed_headers_are_current() {
        let root = crate::root_dir();
        let report = check(&root, &headers()).unwrap();
        assert!(report.is_clean(), "{report}");
        let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
        assert!(report.probed.is_some() || !in_ci, "CI=true but {report}");
    }

    /// The glslang probe finds a layout whose Rust offsets are not std430's: two `vec3`s in a
    /// row, as `[f32; 3]` fields would lay them out (the macros refuse such a struct at
    /// compile time, so it is written out by hand), and a record whose size is short.
    #[test]
    fn glslang_probe_finds_mismatches() {
        let glslang = match crate::shaders::find_glslang() {
            Ok(g) => g,
            Err(e) => {
                let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
                assert!(!in_ci, "CI=true but {e}");
                eprintln!("skipping glslang_probe_finds_mismatches: {e}");
                return;
            }
        };
        use caustics_core::gpu_layout::{Field, GlslType, glsl};
        const FIELDS: &[Field] = &[
            Field {
                name: "a",
                ty: glsl::vec3,
                offset: 0,
                rust_size: 12,
                attrs: &[],
            },
            Field {
                name: "b",
                ty: glsl::vec3,
                offset: 12,
                rust_size: 12,
                attrs: &[],
            },
            Field {
                name: "src",
                ty: GlslType::reference("DenoiseIn"),
                offset: 24,
                rust_size: 8,
                attrs: &[],
            },
        ];
        const BAD: StructLayout = StructLayout {
            name: "Bad",
            kind: StructKind::Record,
            source: file!(),
            attrs: &[],
            fields: FIELDS,
            size: 32,
        };
        const HEADER: Header = Header {
            name: "bad",
            doc: "",
            items: &[Item::Struct(&BAD)],
        };
        let (probed, mismatches) = glslang_mismatches(&glslang, &[HEADER]).unwrap();
        assert_eq!(probed, 1);
        assert_eq!(
            mismatches,
            [
                "Bad.b is at byte 12 in Rust but glslang puts it at byte 16",
                "Bad.src is at byte 24 in Rust but glslang puts it at byte 32",
                "Bad is 32 bytes in Rust but glslang makes it Some(48)",
            ]
        );
        // The declared structs themselves agree.
        let (probed, mismatches) = glslang_mismatches(&glslang, &headers()).unwrap();
        assert!(probed > 40, "{probed}");
        assert!(mismatches.is_empty(), "{mismatches:?}");
    }
}
