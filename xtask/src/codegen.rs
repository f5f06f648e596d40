//! `cargo xtask codegen [--check]`: the GLSL of the structs and constants declared in Rust.
//!
//! Inputs: the [`Header`]s each crate lists in its `glsl_headers()` (declared with
//! `caustics_core::gpu_layout`'s macros), and those of the caustics-gpu tests' shaders
//! (`crates/caustics-gpu/tests/support/layouts.rs`, compiled here by path).
//! Outputs: `shaders/common/generated/<name>.glsl`, one per header, committed like the SPIR-V.
//!
//! `build` writes every header and deletes `.glsl` files in that folder that no header
//! produces. `check` changes nothing and reports files that differ, are missing, or have no
//! declaration behind them.

use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};

use caustics_core::gpu_layout::{GENERATED_DIR, Header};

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
}

impl CheckReport {
    pub fn is_clean(&self) -> bool {
        self.stale.is_empty()
    }
}

impl fmt::Display for CheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_clean() {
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
    Ok(CheckReport {
        checked: files.len(),
        stale,
    })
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

    /// The committed headers are what the declarations give (as `cargo xtask codegen
    /// --check` checks in CI).
    #[test]
    fn committed_headers_are_current() {
        let root = crate::root_dir();
        let report = check(&root, &headers()).unwrap();
        assert!(report.is_clean(), "{report}");
    }
}
