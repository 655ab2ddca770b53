//! Errors of the grading stage; each names the gradation, sieve or value at fault.

use ballast_core::text::compact_numbers as c;

/// Why a gradation could not be built, parsed or sampled. Numbers of absurd length (a sieve
/// of 1e300 mm, printed in full) are shown in scientific form.
#[derive(Debug, thiserror::Error)]
pub enum GradingError {
    /// No preset of that name.
    #[error("unknown gradation '{name}' (known: {known})")]
    UnknownPreset {
        /// What was asked for.
        name: String,
        /// The names that exist.
        known: String,
    },
    /// A table that is not a valid cumulative distribution.
    #[error("gradation '{}': {}", c(.name), c(.problem))]
    Invalid {
        /// The gradation's name.
        name: String,
        /// What is wrong, with the values.
        problem: String,
    },
    /// The gradation has no mass above 3/8 in., so there is nothing to place.
    #[error("gradation '{name}' has no coarse part: {passing:.2}% passes 9.5 mm, so no particle is larger")]
    NoCoarsePart {
        /// The gradation's name.
        name: String,
        /// Percent passing the coarse limit.
        passing: f64,
    },
    /// The requested fouling cannot be reached with these components.
    #[error("cannot foul '{clean}' to FI = {}: {}", c(&.target.to_string()), c(.reason))]
    Unreachable {
        /// The clean gradation.
        clean: String,
        /// The requested fouling index.
        target: f64,
        /// Why not.
        reason: String,
    },
    /// A bad sampling parameter (count range, density, empty library).
    #[error("particle sampling: {}", c(.0))]
    Sampling(String),
    /// A TOML gradation file could not be read or parsed.
    #[error("{file}: {message}")]
    File {
        /// The file.
        file: String,
        /// What went wrong (with line and column for parse errors).
        message: String,
    },
}
