//! The dataset driver (DESIGN.md "Outputs" and "Beyond one machine").
//!
//! A dataset is a plan of independent scenes. Each scene is written into a private partial
//! folder and renamed into `scenes/<scene-id>` only when complete, with a completion marker,
//! so an interrupted run loses at most the scenes in flight and a re-run skips what is done.
//! `--shard K/N` generates exactly the scenes whose index i has i mod N = K; any number of
//! shards may write into one shared folder, and [`finalize`] builds the manifest once every
//! scene is there.

pub mod appearance;
pub mod config;
pub mod document;
pub mod finalize;
pub mod generate;
pub mod layout;
pub mod photo;
pub mod pile_folder;
pub mod recipe;
pub mod render_scene;
pub mod run;
pub mod saved;
pub mod scene;
pub mod shard;
pub mod views;

pub use generate::{generate, GenerateError, GenerateReport, GenerateRequest, Progress};
pub use layout::{DatasetLayout, COMPLETE_MARKER};
pub use run::{run_scenes, RunReport, SceneOutcome};
pub use shard::Shard;

/// Errors of the driver; each names the folder, scene or value at fault.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or folder operation failed.
    #[error("{path}: {message}")]
    Io {
        /// The path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A shard specification is malformed.
    #[error("shard '{0}': expected K/N with 0 <= K < N")]
    BadShard(String),
    /// The scheduler's environment does not give a shard (worded in full).
    #[error("{0}")]
    ShardEnv(String),
    /// A scene failed; completed scenes are untouched.
    #[error("scene {scene}: {message}")]
    Scene {
        /// The scene id.
        scene: String,
        /// The error, with its causes.
        message: String,
    },
    /// Finalize found scenes missing.
    #[error("{count} of {total} scenes are not complete yet: {list}")]
    Incomplete {
        /// How many are missing.
        count: usize,
        /// How many the plan has.
        total: usize,
        /// Their ids (the first ones).
        list: String,
    },
}

pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}
