//! Errors of the render crate: each names the file, field or value at fault.

use std::path::PathBuf;

/// Everything that can go wrong while building or rendering a scene.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The scene description is inconsistent (an index out of range, a NaN, ...).
    #[error("invalid render scene: {0}")]
    InvalidScene(String),
    /// A render setting is out of range.
    #[error("invalid render setting: {0}")]
    InvalidSetting(String),
    /// The scene file could not be read or parsed.
    #[error("cannot read render scene {path}: {reason}")]
    SceneRead {
        /// The file.
        path: PathBuf,
        /// Why (with line and column for JSON errors).
        reason: String,
    },
    /// An image (texture or environment map) could not be read.
    #[error("cannot read image {path}: {reason}")]
    ImageRead {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// An output file could not be written.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The GPU backend cannot run: no adapter, a device limit, or a scene feature it lacks.
    #[error("GPU backend: {0}")]
    Gpu(String),
    /// A particle id does not fit the 16-bit instance PNG.
    #[error(
        "particle id {id} does not fit a 16-bit instance PNG (ids must be <= 65535); \
         write the u32 pass another way or renumber the particles"
    )]
    IdTooLarge {
        /// The offending id.
        id: u32,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, RenderError>;
