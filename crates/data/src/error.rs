//! The one error type of this crate: every failure names the file (or
//! folder) it is about and says what is wrong with it.

use std::path::{Path, PathBuf};

/// Why a dataset could not be read, validated or written.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file or folder could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The content is missing, malformed or inconsistent.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file or folder at fault.
        path: PathBuf,
        /// What is wrong, naming the frame or field where there is one.
        message: String,
    },
}

impl DataError {
    /// An I/O failure on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// Bad content in `path`.
    pub fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.into(),
            message: message.into(),
        }
    }

    /// A required file or folder that does not exist.
    pub fn missing(path: impl Into<PathBuf>, what: &str) -> Self {
        let path = path.into();
        // A dangling link exists as a name: say where it points.
        let message = match std::fs::read_link(&path) {
            Ok(target) => format!(
                "a symbolic link to {}, which does not exist ({what})",
                target.display()
            ),
            Err(_) => format!("not found ({what})"),
        };
        Self::invalid(path, message)
    }

    /// A JSON parse failure, keeping serde's line and column.
    pub fn json(path: impl Into<PathBuf>, e: &serde_json::Error) -> Self {
        let kind = match e.classify() {
            serde_json::error::Category::Syntax | serde_json::error::Category::Eof => {
                "invalid JSON"
            }
            _ => "unexpected JSON content",
        };
        Self::invalid(path, format!("{kind}: {e}"))
    }

    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. } | Self::Invalid { path, .. } => path,
        }
    }
}

/// Reads a whole file, turning "not found" into a clear message.
/// Writes `bytes` to `path` atomically and durably
/// ([`screwsplat_files::write_atomic`]): a dataset being written is never
/// left with half a file.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    screwsplat_files::write_atomic(path, bytes).map_err(|e| DataError::io(e.path, e.source))
}

pub(crate) fn read_file(path: &Path, what: &str) -> Result<Vec<u8>, DataError> {
    std::fs::read(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            DataError::missing(path, what)
        } else {
            DataError::io(path, e)
        }
    })
}

/// Reads and parses a JSON file into `T`.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &str,
) -> Result<T, DataError> {
    let bytes = read_file(path, what)?;
    serde_json::from_slice(&bytes).map_err(|e| DataError::json(path, &e))
}
