//! The one error type of the library. Every failure a user can cause (bad shapes, missing
//! driver, GPU out of memory, bad files) becomes a variant that names what went wrong.
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// A kernel was given tensors whose shapes do not fit together.
    #[error("shape mismatch in {op}: {detail}")]
    Shape { op: &'static str, detail: String },

    /// No Vulkan adapter could be opened.
    #[error("{0}")]
    NoAdapter(String),

    /// The GPU reported a validation error or an internal error while running kernels.
    #[error("GPU error in {context}: {detail}")]
    Gpu { context: String, detail: String },

    /// The GPU could not allocate memory.
    #[error("GPU out of memory while {context} ({bytes} bytes requested); try a smaller --batch or model")]
    OutOfMemory { context: String, bytes: u64 },

    /// A value became NaN or infinite.
    #[error("non-finite value: {0}")]
    NonFinite(String),

    /// The I/O error's text is part of the message and not a separate source, so that error
    /// chains (`{:#}`) do not print it twice.
    #[error("{path}: {cause}")]
    Io { path: String, cause: std::io::Error },

    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub fn shape(op: &'static str, detail: impl Into<String>) -> Self {
        Error::Shape { op, detail: detail.into() }
    }
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        Error::Io { path: path.as_ref().display().to_string(), cause: source }
    }
}
