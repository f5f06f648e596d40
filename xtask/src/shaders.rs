//! `cargo xtask shaders [--check]`: GLSL sources to committed SPIR-V.
//!
//! Inputs: every file under `shaders/` whose extension names a shader stage (see
//! [`STAGE_EXTENSIONS`]), except those under `shaders/spirv/`. Files ending in `.glsl` are
//! includes only and live in `shaders/common/`, which is on the include path.
//! Outputs: `shaders/spirv/<path relative to shaders/>.spv`, e.g. `shaders/denoise/blur.comp`
//! becomes `shaders/spirv/denoise/blur.comp.spv`. Each source is compiled with
//! `glslangValidator -V --target-env vulkan1.2 -Ishaders/common -o OUT SRC`, run from the
//! folder above `shaders/` with relative paths so nothing machine-specific reaches the
//! output.
//!
//! `build` writes the outputs and deletes `.spv` files whose source is gone. `check` compiles
//! into a temporary folder and compares bytes with the committed files; it reports outputs
//! that differ, are missing, or have no source, and changes nothing.

use std::collections::BTreeSet;
use std::ffi::OsString;
use std::fmt;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// File extensions glslangValidator maps to a shader stage.
pub const STAGE_EXTENSIONS: &[&str] = &[
    "vert", "frag", "comp", "geom", "tesc", "tese", "rgen", "rchit", "rmiss", "rahit", "rint",
    "mesh", "task",
];

/// The compiler's executable name; `GLSLANG_VALIDATOR` may name another path.
const GLSLANG: &str = "glslangValidator";

const FIX: &str = "run `cargo xtask shaders` and commit the result";

/// What `build` did.
#[derive(Debug)]
pub struct BuildReport {
    pub compiled: Vec<PathBuf>,
    pub removed: Vec<PathBuf>,
}

impl fmt::Display for BuildReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for p in &self.removed {
            writeln!(f, "removed {} (its source is gone)", p.display())?;
        }
        match self.compiled.len() {
            0 => write!(f, "0 shaders found under shaders/, nothing to compile"),
            n => write!(f, "{n} shader(s) found, compiled to shaders/spirv/"),
        }
    }
}

/// Why a committed SPIR-V file is not what the sources give.
#[derive(Debug, PartialEq, Eq)]
pub enum Stale {
    /// The committed file's bytes differ from a fresh compile.
    Differs,
    /// The source exists but no SPIR-V was committed for it.
    Missing,
    /// A committed `.spv` file whose source does not exist.
    NoSource,
}

/// What `check` found.
#[derive(Debug)]
pub struct CheckReport {
    pub checked: usize,
    /// Paths relative to `shaders/spirv/`, sorted.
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
                "{} shader(s) found, committed SPIR-V is up to date",
                self.checked
            );
        }
        writeln!(f, "stale SPIR-V in shaders/spirv/:")?;
        for (p, why) in &self.stale {
            let why = match why {
                Stale::Differs => "differs from a fresh compile",
                Stale::Missing => "not committed",
                Stale::NoSource => "has no source",
            };
            writeln!(f, "  {}: {why}", p.display())?;
        }
        write!(f, "{FIX}")
    }
}

/// Compiles every shader under `shaders` into `shaders/spirv/` and deletes orphaned outputs.
pub fn build(shaders: &Path) -> Result<BuildReport, String> {
    let sources = find_sources(shaders)?;
    let spirv = shaders.join("spirv");
    if !sources.is_empty() {
        compile_all(&find_glslang()?, shaders, &sources, &spirv)?;
    }
    let expected = expected_outputs(&sources);
    let mut removed = Vec::new();
    for rel in find_spirv(&spirv)? {
        if !expected.contains(&rel) {
            let path = spirv.join(&rel);
            fs::remove_file(&path).map_err(|e| format!("cannot delete {}: {e}", path.display()))?;
            removed.push(Path::new("shaders/spirv").join(rel));
        }
    }
    Ok(BuildReport {
        compiled: sources,
        removed,
    })
}

/// Compiles every shader under `shaders` into a temporary folder and compares the results
/// with the committed files in `shaders/spirv/`.
pub fn check(shaders: &Path) -> Result<CheckReport, String> {
    let sources = find_sources(shaders)?;
    let spirv = shaders.join("spirv");
    let expected = expected_outputs(&sources);
    let mut stale = Vec::new();
    if !sources.is_empty() {
        let glslang = find_glslang()?;
        let tmp = TempDir::new("caustics-xtask-shaders")?;
        compile_all(&glslang, shaders, &sources, tmp.path())?;
        for rel in &expected {
            let fresh = read(&tmp.path().join(rel))?;
            match fs::read(spirv.join(rel)) {
                Ok(committed) if committed == fresh => {}
                Ok(_) => stale.push((rel.clone(), Stale::Differs)),
                Err(_) => stale.push((rel.clone(), Stale::Missing)),
            }
        }
    }
    for rel in find_spirv(&spirv)? {
        if !expected.contains(&rel) {
            stale.push((rel, Stale::NoSource));
        }
    }
    stale.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(CheckReport {
        checked: sources.len(),
        stale,
    })
}

/// Shader sources under `shaders`, relative to it and sorted; `shaders/spirv/` is skipped.
/// A missing `shaders` folder holds no shaders.
pub fn find_sources(shaders: &Path) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    walk(shaders, shaders, &mut |rel| {
        let is_stage = rel
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| STAGE_EXTENSIONS.contains(&e));
        if is_stage && !rel.starts_with("spirv") {
            out.push(rel.to_path_buf());
        }
    })?;
    out.sort();
    Ok(out)
}

/// Committed `.spv` files under `spirv`, relative to it.
fn find_spirv(spirv: &Path) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    walk(spirv, spirv, &mut |rel| {
        if rel.extension().is_some_and(|e| e == "spv") {
            out.push(rel.to_path_buf());
        }
    })?;
    out.sort();
    Ok(out)
}

/// `<source>.spv` for each source, relative to `shaders/spirv/`.
fn expected_outputs(sources: &[PathBuf]) -> BTreeSet<PathBuf> {
    sources.iter().map(|s| spv_name(s)).collect()
}

fn spv_name(source: &Path) -> PathBuf {
    let mut name = source.as_os_str().to_owned();
    name.push(".spv");
    PathBuf::from(name)
}

/// Calls `f` with the path (relative to `root`) of every file below `dir`.
fn walk(root: &Path, dir: &Path, f: &mut dyn FnMut(&Path)) -> Result<(), String> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("cannot list {}: {e}", dir.display())),
    };
    for entry in entries {
        let entry = entry.map_err(|e| format!("cannot list {}: {e}", dir.display()))?;
        let path = entry.path();
        let kind = entry
            .file_type()
            .map_err(|e| format!("cannot stat {}: {e}", path.display()))?;
        if kind.is_dir() {
            walk(root, &path, f)?;
        } else if kind.is_file() {
            f(path.strip_prefix(root).expect("walk stays below its root"));
        }
    }
    Ok(())
}

/// Compiles each source (relative to `shaders`) to `out/<source>.spv`, reporting every
/// failure rather than only the first.
fn compile_all(
    glslang: &Path,
    shaders: &Path,
    sources: &[PathBuf],
    out: &Path,
) -> Result<(), String> {
    // glslang runs from the folder holding `shaders/`, given relative paths, so that the
    // SPIR-V does not depend on where the checkout or the temporary folder lives.
    let cwd = shaders.parent().unwrap_or(Path::new("."));
    let base = PathBuf::from(shaders.file_name().unwrap_or(shaders.as_os_str()));
    let mut include = OsString::from("-I");
    include.push(base.join("common"));
    let mut failures = Vec::new();
    for rel in sources {
        let dst = out.join(spv_name(rel));
        if let Some(parent) = dst.parent() {
            fs::create_dir_all(parent)
                .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
        }
        let result = Command::new(glslang)
            .current_dir(cwd)
            .args(["-V", "--target-env", "vulkan1.2"])
            .arg(&include)
            .arg("-o")
            .arg(&dst)
            .arg(base.join(rel))
            .output()
            .map_err(|e| format!("cannot run {}: {e}", glslang.display()))?;
        if !result.status.success() {
            // glslangValidator prints its diagnostics on stdout.
            let mut log = String::from_utf8_lossy(&result.stdout).into_owned();
            log.push_str(&String::from_utf8_lossy(&result.stderr));
            failures.push(format!("{}:\n{}", base.join(rel).display(), log.trim_end()));
        }
    }
    if failures.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} of {} shader(s) failed to compile:\n{}",
            failures.len(),
            sources.len(),
            failures.join("\n")
        ))
    }
}

/// The glslangValidator to run: `$GLSLANG_VALIDATOR` when set, else the first on `PATH`.
pub fn find_glslang() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("GLSLANG_VALIDATOR") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!(
                "GLSLANG_VALIDATOR={} is not a file. {}",
                p.display(),
                missing_glslang_help()
            ))
        };
    }
    find_in_path(GLSLANG, std::env::var_os("PATH")).ok_or_else(|| {
        format!(
            "{GLSLANG} was not found on PATH. {}",
            missing_glslang_help()
        )
    })
}

fn missing_glslang_help() -> &'static str {
    "Install it with the Debian package glslang-tools (`apt-get install glslang-tools`), \
     or run ci/test.sh, which installs everything the tests need; or set \
     GLSLANG_VALIDATOR to its path."
}

/// The first file named `name` in the folders of a `PATH`-style list.
pub fn find_in_path(name: &str, path_var: Option<OsString>) -> Option<PathBuf> {
    let path_var = path_var?;
    std::env::split_paths(&path_var)
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

fn read(path: &Path) -> Result<Vec<u8>, String> {
    fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

/// A folder under the system temporary folder, deleted on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(prefix: &str) -> Result<Self, String> {
        use std::sync::atomic::{AtomicU32, Ordering};
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("{prefix}-{}-{nanos}-{n}", std::process::id()));
        fs::create_dir_all(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        Ok(Self(path))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // Best effort: a leftover temporary folder is harmless.
        let _ = fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny but real compute shader: it includes a header from `common/` so the include
    /// path is exercised too.
    const TINY_COMP: &str = "#version 460
#extension GL_GOOGLE_include_directive : require
#include \"scale.glsl\"
layout(local_size_x = 64) in;
layout(set = 0, binding = 0) buffer Data { float values[]; };
void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < values.length()) values[i] *= SCALE;
}
";

    fn write(path: &Path, text: &str) {
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, text).unwrap();
    }

    /// A temporary project with `shaders/pass/tiny.comp`, `shaders/common/scale.glsl` and a
    /// file that is not a shader.
    fn project() -> (TempDir, PathBuf) {
        let tmp = TempDir::new("caustics-xtask-test").unwrap();
        let shaders = tmp.path().join("shaders");
        write(&shaders.join("pass/tiny.comp"), TINY_COMP);
        write(
            &shaders.join("common/scale.glsl"),
            "const float SCALE = 2.0;\n",
        );
        write(&shaders.join("README.md"), "not a shader\n");
        (tmp, shaders)
    }

    /// Whether glslangValidator can be run. Absent, the test is skipped with a printed reason,
    /// except under CI (`CI=true`), which installs it, so there its absence fails the test.
    fn have_glslang(test: &str) -> bool {
        match find_glslang() {
            Ok(_) => true,
            Err(e) => {
                let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
                assert!(!in_ci, "{test}: CI=true but {e}");
                eprintln!("skipping {test}: {e}");
                false
            }
        }
    }

    #[test]
    fn finds_stage_files_only() {
        let (_tmp, shaders) = project();
        write(&shaders.join("spirv/pass/tiny.comp.spv"), "x");
        write(&shaders.join("spirv/stray.comp"), "x");
        write(&shaders.join("rt/refract.rchit"), "x");
        let found = find_sources(&shaders).unwrap();
        assert_eq!(
            found,
            vec![
                PathBuf::from("pass/tiny.comp"),
                PathBuf::from("rt/refract.rchit")
            ]
        );
    }

    #[test]
    fn zero_shaders_succeed_without_glslang() {
        let tmp = TempDir::new("caustics-xtask-test").unwrap();
        let shaders = tmp.path().join("shaders");
        let report = check(&shaders).unwrap();
        assert!(report.is_clean());
        assert_eq!(report.checked, 0);
        assert!(report.to_string().contains("0 shader(s) found"));
        assert!(
            build(&shaders)
                .unwrap()
                .to_string()
                .contains("0 shaders found")
        );
        assert_eq!(build(&shaders).unwrap().compiled.len(), 0);
    }

    #[test]
    fn orphaned_spirv_is_stale_even_without_sources() {
        let tmp = TempDir::new("caustics-xtask-test").unwrap();
        let shaders = tmp.path().join("shaders");
        write(&shaders.join("spirv/old/gone.frag.spv"), "x");
        let report = check(&shaders).unwrap();
        assert_eq!(
            report.stale,
            vec![(PathBuf::from("old/gone.frag.spv"), Stale::NoSource)]
        );
        assert!(
            report
                .to_string()
                .contains("run `cargo xtask shaders` and commit the result")
        );
        let built = build(&shaders).unwrap();
        assert_eq!(
            built.removed,
            vec![PathBuf::from("shaders/spirv/old/gone.frag.spv")]
        );
        assert!(check(&shaders).unwrap().is_clean());
    }

    #[test]
    fn missing_glslang_names_the_package() {
        assert_eq!(find_in_path(GLSLANG, Some(OsString::new())), None);
        assert_eq!(find_in_path(GLSLANG, None), None);
        let help = missing_glslang_help();
        assert!(
            help.contains("glslang-tools") && help.contains("ci/test.sh"),
            "{help}"
        );
    }

    #[test]
    fn compile_then_check_round_trip() {
        if !have_glslang("compile_then_check_round_trip") {
            return;
        }
        let (_tmp, shaders) = project();

        // Before any build the output is missing.
        let report = check(&shaders).unwrap();
        assert_eq!(
            report.stale,
            vec![(PathBuf::from("pass/tiny.comp.spv"), Stale::Missing)]
        );

        let built = build(&shaders).unwrap();
        assert_eq!(built.compiled, vec![PathBuf::from("pass/tiny.comp")]);
        let spv = fs::read(shaders.join("spirv/pass/tiny.comp.spv")).unwrap();
        assert!(
            spv.len() > 20 && spv.len() % 4 == 0,
            "SPIR-V is whole 32-bit words"
        );
        assert_eq!(
            u32::from_le_bytes(spv[..4].try_into().unwrap()),
            0x0723_0203,
            "SPIR-V magic"
        );

        // A fresh compile gives the same bytes, so the committed file is up to date.
        let report = check(&shaders).unwrap();
        assert!(report.is_clean(), "{report}");

        // Editing the source makes the committed file stale.
        write(
            &shaders.join("pass/tiny.comp"),
            &TINY_COMP.replace("*= SCALE", "+= SCALE"),
        );
        let report = check(&shaders).unwrap();
        assert_eq!(
            report.stale,
            vec![(PathBuf::from("pass/tiny.comp.spv"), Stale::Differs)]
        );
        let text = report.to_string();
        assert!(
            text.contains("pass/tiny.comp.spv") && text.contains(FIX),
            "{text}"
        );
    }

    #[test]
    fn compile_errors_name_the_file() {
        if !have_glslang("compile_errors_name_the_file") {
            return;
        }
        let (_tmp, shaders) = project();
        write(
            &shaders.join("bad/broken.comp"),
            "#version 460\nvoid main() { undefined_thing(); }\n",
        );
        let err = build(&shaders).unwrap_err();
        assert!(
            err.contains("1 of 2 shader(s) failed") && err.contains("shaders/bad/broken.comp"),
            "{err}"
        );
    }
}
