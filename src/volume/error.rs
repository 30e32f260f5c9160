//! The error type of the volume layer: every variant names the file and, where there is one, the
//! header field, with what was expected and what was found.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },

    #[error("{}: field `{field}`: expected {expected}, found {found}", path.display())]
    Field {
        path: PathBuf,
        field: String,
        expected: String,
        found: String,
    },

    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },

    #[error("{}: {what} is not supported ({hint})", path.display())]
    Unsupported { path: PathBuf, what: String, hint: String },

    #[error("{}: cannot allocate {bytes} bytes for the samples", path.display())]
    OutOfMemory { path: PathBuf, bytes: u128 },
}

impl VolumeError {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        VolumeError::Io {
            path: path.into(),
            source,
        }
    }

    pub fn field(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        expected: impl Into<String>,
        found: impl std::fmt::Display,
    ) -> Self {
        VolumeError::Field {
            path: path.into(),
            field: field.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }

    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        VolumeError::Invalid {
            path: path.into(),
            message: message.into(),
        }
    }

    pub fn unsupported(path: impl Into<PathBuf>, what: impl Into<String>, hint: impl Into<String>) -> Self {
        VolumeError::Unsupported {
            path: path.into(),
            what: what.into(),
            hint: hint.into(),
        }
    }

    /// The file the error is about.
    pub fn path(&self) -> &std::path::Path {
        match self {
            VolumeError::Io { path, .. }
            | VolumeError::Field { path, .. }
            | VolumeError::Invalid { path, .. }
            | VolumeError::Unsupported { path, .. }
            | VolumeError::OutOfMemory { path, .. } => path,
        }
    }
}
