//! The one error type of the safe core. The C layer maps each kind to a
//! `citra_status` value and keeps the message as the thread's last error.

use std::fmt;

/// What went wrong, coarse enough for a C status code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// An argument is out of range, not finite, or inconsistent.
    InvalidArgument,
    /// An agent id or light id that the scene does not know.
    NotFound,
    /// A file could not be read or written.
    Io,
    /// A map file (or geometry) is malformed.
    MapFormat,
    /// A model file is not a usable ONNX model.
    ModelFormat,
    /// A model whose inputs, outputs or metadata differ from what the runtime expects.
    ModelMismatch,
    /// ONNX Runtime is not loaded, not found, or too old.
    Runtime,
    /// ONNX Runtime failed while running the model.
    Inference,
    /// The model produced NaN or infinite numbers; nothing was changed.
    NonFiniteOutput,
    /// The operation needs a model but the scene has none.
    NoModel,
    /// An output buffer is smaller than what the call must write.
    BufferTooSmall,
}

/// An error with a human-readable message that names the culprit
/// (file, field, agent id ...).
#[derive(Debug, Clone, PartialEq)]
pub struct Error {
    pub kind: ErrorKind,
    pub message: String,
}

impl Error {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Error { kind, message: message.into() }
    }
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidArgument, message)
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::NotFound, message)
    }
    pub fn map_format(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::MapFormat, message)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;

/// Refuses NaN and infinity with a message naming the value.
pub fn check_finite(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(Error::invalid(format!("{name} must be a finite number, got {value}")))
    }
}
