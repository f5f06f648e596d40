//! Errors of scene loading. Every message names the file, the key and the problem, and says
//! what to do about it, so a user can fix a scene file without reading the parser.

use std::path::PathBuf;

/// Why a scene could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file itself could not be read.
    #[error(
        "could not read scene file `{}`: {source}; check that the path is right and the file is readable",
        path.display()
    )]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The text is not valid TOML. `line` and `column` are 1-based; `column` counts characters.
    #[error("{file}:{line}:{column}: TOML syntax error: {message}; fix the text at that position")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },

    /// A key that the table does not have; `table` is a path such as `water.waves[1]`.
    #[error(
        "{file}: unknown key `{key}` in [{table}]{}",
        match suggestion {
            Some(s) => format!("; did you mean `{s}`?"),
            None => "; remove it (docs/scene-format.md lists the valid keys)".to_owned(),
        }
    )]
    UnknownKey {
        file: String,
        table: String,
        key: String,
        suggestion: Option<String>,
    },

    /// A value of the wrong TOML type.
    #[error("{file}: `{key}` must be {expected}, but it is {found}")]
    Type {
        file: String,
        key: String,
        expected: String,
        found: String,
    },

    /// A value of the right type that is not allowed (NaN, infinite, out of range, ...).
    /// `message` names the key and value and says which values are allowed.
    #[error("{file}: {message}")]
    Invalid {
        file: String,
        key: String,
        message: String,
    },

    /// A glTF file (object mesh or water mesh) that could not be used.
    #[error("glTF file `{}`: {message}", path.display())]
    Gltf { path: PathBuf, message: String },

    /// A required key or table is absent.
    #[error("{file}: missing required {what} `{key}`; add it (docs/scene-format.md describes it)")]
    MissingKey {
        file: String,
        key: String,
        what: &'static str,
    },
}
