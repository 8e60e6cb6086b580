//! One error type for the library: every failure a user can cause names the file or field
//! at fault and what was expected, so the CLI can print it and exit non-zero.

use std::path::Path;

/// Everything that can go wrong in sef.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input in a file or a value: `what` names the file (and line/field), `message` the fault.
    #[error("{what}: {message}")]
    Invalid { what: String, message: String },
    /// An operating-system error while reading or writing `path`.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A NaN or infinity appeared during training.
    #[error("numerical fault: {0}")]
    Numerical(String),
}

impl Error {
    /// Bad input found in `what` (a file, a file and line, or a config field).
    pub fn invalid(what: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            message: message.into(),
        }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Reads a whole text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}
