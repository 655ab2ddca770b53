//! `ballast-coco`: the COCO instance-segmentation format as ballast writes and reads it.
//!
//! - [`types`]: serde types keeping unknown fields ([`Dataset`], [`Annotation`], ...).
//! - [`rle`]: masks as run lengths, encoded, rasterised, merged and compared exactly as
//!   pycocotools' `maskApi.c` does (so `area`, `bbox` and IoU agree with the Python tools).
//! - [`eval`]: COCOeval (evaluate, accumulate, summarize) with the twelve standard numbers and F1.
//! - [`via`], [`labelmap`]: imports of VGG Image Annotator projects and instance label maps.
//! - [`ops`]: merge, split; [`yolo`]: Ultralytics export with a contour tracer; [`stats`].
//!
//! Conventions (DESIGN.md "Outputs"): bbox `[x, y, w, h]` with w = x_max - x_min + 1 (pixels),
//! `area` = mask pixel count, categories never use id 0.

pub mod eval;
pub mod labelmap;
pub mod ops;
pub mod paths;
pub mod photo;
pub mod rle;
pub mod stats;
pub mod types;
pub mod via;
pub mod yolo;

pub use rle::Rle;
pub use types::{Annotation, Category, Counts, Dataset, Image, RleJson, Segmentation};

use std::path::Path;

/// Errors of the COCO tools; each names the file and the offending item.
#[derive(Debug, thiserror::Error)]
pub enum CocoError {
    /// File could not be read or written.
    #[error("{path}: {err}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error (in the message, not the error chain, so it prints once).
        err: std::io::Error,
    },
    /// Malformed JSON (serde_json's message names line and column).
    #[error("{path}: {err}")]
    Json {
        /// The file.
        path: String,
        /// The parse error (names line and column).
        err: serde_json::Error,
    },
    /// Well-formed JSON with invalid content.
    #[error("{path}: {msg}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong, naming the image / annotation / region.
        msg: String,
    },
    /// A malformed run-length encoding.
    #[error("invalid RLE: {0}")]
    Rle(String),
    /// An image file could not be decoded.
    #[error("{path}: {msg}")]
    Image {
        /// The image file.
        path: String,
        /// The decoder's message.
        msg: String,
    },
}

impl CocoError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> CocoError {
        CocoError::Io {
            path: path.display().to_string(),
            err: source,
        }
    }
    pub(crate) fn json(path: &Path, source: serde_json::Error) -> CocoError {
        CocoError::Json {
            path: path.display().to_string(),
            err: source,
        }
    }
    pub(crate) fn invalid(path: &Path, msg: impl Into<String>) -> CocoError {
        CocoError::Invalid {
            path: path.display().to_string(),
            msg: msg.into(),
        }
    }
}
