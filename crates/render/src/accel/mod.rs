//! Ray-scene intersection behind a small trait, so a faster backend (Embree as an optional
//! feature, a GPU later) can replace the pure-Rust default without touching the integrator.
//!
//! The default, [`two_level::TwoLevelBvh`], is a two-level BVH on obvhs 0.4 compressed wide
//! BVHs (built by obvhs, traversed by [`cwbvh`]): one BLAS per library shape, shared by all its
//! instances, and a TLAS over instance bounding boxes; rays are carried into a shape's frame by
//! the instance's inverse similarity.
//! With the cargo feature `embree`, [`embree::EmbreeAccel`] implements the same layout on
//! Embree 3 and becomes the default; with the feature `gpu`, `BALLAST_ACCEL=gpu` renders the
//! radiance on a GPU (`crate::gpu`); [`Backend`] picks one (environment `BALLAST_ACCEL`).
//! Both trace the fines height field with the same DDA, first.
//!
//! The backends intersect triangles with different arithmetic, so images differ between them in
//! the last bits (hits agree to ~1e-6 relative in t); each is deterministic on its own, whatever
//! the thread count. Render all shards of a dataset with the same backend.

pub mod cwbvh;
#[cfg(feature = "embree")]
pub mod embree;
pub mod height_field;
pub mod two_level;

use glam::Vec3A;

pub use two_level::{InstanceRecord, TwoLevelBvh};

use crate::{RenderError, Result};

/// The implementation of [`Accel`] a scene is traced with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// [`TwoLevelBvh`] on obvhs (pure Rust, always available).
    Obvhs,
    /// `embree::EmbreeAccel` (only in builds with the cargo feature `embree`).
    Embree,
    /// Radiance on a GPU through wgpu (`crate::gpu`, only in builds with the cargo feature
    /// `gpu`); the exact passes on [`TwoLevelBvh`]. Never the default: the CPU renderer is the
    /// reference.
    Gpu,
}

impl Backend {
    /// The environment variable that overrides [`Backend::default_for_build`].
    pub const ENV: &'static str = "BALLAST_ACCEL";

    /// Embree in builds with the `embree` feature (it is faster), obvhs otherwise.
    pub fn default_for_build() -> Backend {
        if cfg!(feature = "embree") {
            Backend::Embree
        } else {
            Backend::Obvhs
        }
    }

    /// `BALLAST_ACCEL` (`obvhs`, `embree` or `gpu`) if set, else [`Backend::default_for_build`].
    /// An unknown name, or `embree` / `gpu` in a build without the feature, is an error naming it.
    pub fn from_env() -> Result<Backend> {
        match std::env::var(Self::ENV) {
            Ok(v) => Backend::parse(&v),
            Err(std::env::VarError::NotPresent) => Ok(Backend::default_for_build()),
            Err(e) => Err(RenderError::InvalidSetting(format!("{}: {e}", Self::ENV))),
        }
    }

    /// A backend by name (`obvhs`, `embree` or `gpu`), checked against this build.
    pub fn parse(name: &str) -> Result<Backend> {
        match name.trim() {
            "obvhs" => Ok(Backend::Obvhs),
            "embree" if cfg!(feature = "embree") => Ok(Backend::Embree),
            "embree" => Err(Self::no_embree()),
            "gpu" if cfg!(feature = "gpu") => Ok(Backend::Gpu),
            "gpu" => Err(Self::no_gpu()),
            other => Err(RenderError::InvalidSetting(format!(
                "{}={other:?}: unknown ray-tracing backend (expected \"obvhs\", \"embree\" or \"gpu\")",
                Self::ENV
            ))),
        }
    }

    /// The error for asking a build without the `embree` feature for Embree.
    pub(crate) fn no_embree() -> RenderError {
        RenderError::InvalidSetting(format!(
            "{}=embree: this build has no Embree backend (build with `--features embree`, \
             which needs the system library libembree-dev)",
            Self::ENV
        ))
    }

    /// The error for asking a build without the `gpu` feature for the GPU.
    pub(crate) fn no_gpu() -> RenderError {
        RenderError::InvalidSetting(format!(
            "{}=gpu: this build has no GPU backend (build with `--features gpu`; it needs a \
             Vulkan, Metal or DX12 driver at run time, e.g. Debian's mesa-vulkan-drivers)",
            Self::ENV
        ))
    }

    /// The backend's name, as [`Backend::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Obvhs => "obvhs",
            Backend::Embree => "embree",
            Backend::Gpu => "gpu",
        }
    }
}

/// A ray `origin + t dir`, t in (0, tmax]. `dir` need not be unit length.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    /// Origin, metres.
    pub origin: Vec3A,
    /// Direction.
    pub dir: Vec3A,
    /// Largest t accepted.
    pub tmax: f32,
}

impl Ray {
    /// A ray.
    pub fn new(origin: Vec3A, dir: Vec3A, tmax: f32) -> Self {
        Ray { origin, dir, tmax }
    }
}

/// The closest hit of a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f32,
    /// Index of the instance record ([`Accel::instance`]).
    pub instance: u32,
    /// Triangle index within the instance's shape ([`Accel::triangle`]).
    pub triangle: u32,
}

/// What the integrator needs from an acceleration structure.
pub trait Accel: Send + Sync {
    /// The closest hit with t <= `ray.tmax`, if any.
    fn intersect(&self, ray: &Ray) -> Option<Hit>;
    /// Whether anything lies on the ray with t <= `ray.tmax` (shadow rays).
    fn occluded(&self, ray: &Ray) -> bool;
    /// The record of instance `i` (pose, particle id, material).
    fn instance(&self, i: u32) -> &InstanceRecord;
    /// The three vertices (shape frame) of triangle `tri` of instance `i`'s shape.
    fn triangle(&self, i: u32, tri: u32) -> [Vec3A; 3];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backend_names_parse_and_bad_ones_are_named_in_the_error() {
        assert_eq!(Backend::parse("obvhs").unwrap(), Backend::Obvhs);
        assert_eq!(
            Backend::parse(Backend::Obvhs.name()).unwrap(),
            Backend::Obvhs
        );
        let e = Backend::parse("optix").unwrap_err().to_string();
        assert!(e.contains("BALLAST_ACCEL") && e.contains("optix"), "{e}");
        let embree = Backend::parse("embree");
        if cfg!(feature = "embree") {
            assert_eq!(embree.unwrap(), Backend::Embree);
            assert_eq!(Backend::default_for_build(), Backend::Embree);
        } else {
            let e = embree.unwrap_err().to_string();
            assert!(e.contains("--features embree"), "{e}");
            assert_eq!(Backend::default_for_build(), Backend::Obvhs);
        }
        let gpu = Backend::parse("gpu");
        if cfg!(feature = "gpu") {
            assert_eq!(gpu.unwrap(), Backend::Gpu);
        } else {
            let e = gpu.unwrap_err().to_string();
            assert!(e.contains("--features gpu"), "{e}");
        }
        assert_ne!(Backend::default_for_build(), Backend::Gpu);
    }
}
