//! Shared vocabulary of ballast-synth: length units, reproducible randomness keyed by
//! (dataset seed, scene, stage, item), and the small plotting helpers every stage uses for
//! its PNG/SVG figures.

pub mod alloc_probe;
pub mod de;
pub mod files;
pub mod interop;
pub mod plot;
pub mod progress;
pub mod rng;
pub mod text;
pub mod units;

pub use rng::{Rng, SeedKey};
pub use units::Unit;
