//! Length units of input files. Everything inside ballast-synth is SI (metres).

use std::fmt;
use std::str::FromStr;

/// A length unit a mesh or table may be stored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// Millimetres (laser scanners usually export these).
    Mm,
    /// Centimetres.
    Cm,
    /// Metres, the internal unit.
    M,
    /// Inches (sieve names are customary inch sizes).
    In,
}

impl Unit {
    /// Metres per one of this unit.
    pub fn metres(self) -> f64 {
        match self {
            Unit::Mm => 1e-3,
            Unit::Cm => 1e-2,
            Unit::M => 1.0,
            Unit::In => 0.0254,
        }
    }
}

/// A warning for a stone whose size suggests its file was read in the wrong unit, or `None`.
/// Ballast and its fines are 0.075-100 mm, so a volume-equivalent diameter `d_eq_m` (metres,
/// as read in `unit`) outside 0.1 mm-1 m most likely comes from a file in another unit: a scan
/// in metres read as millimetres is 1000x too small.
pub fn unit_doubt(d_eq_m: f64, unit: Unit) -> Option<String> {
    (!(1e-4..=1.0).contains(&d_eq_m)).then(|| {
        format!(
            "d_eq {:.4} mm read as {unit}; is the file in another unit (--unit)?",
            d_eq_m * 1e3
        )
    })
}

/// The string was not one of `mm`, `cm`, `m`, `in`.
#[derive(Debug, thiserror::Error)]
#[error("unknown unit '{0}' (expected mm, cm, m or in)")]
pub struct UnknownUnit(pub String);

impl FromStr for Unit {
    type Err = UnknownUnit;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        // Symbols, and names singular or plural in either spelling, as other tools' mesh
        // headers write them (`Units: millimeters`).
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimetre" | "millimetres" | "millimeter" | "millimeters" => Ok(Unit::Mm),
            "cm" | "centimetre" | "centimetres" | "centimeter" | "centimeters" => Ok(Unit::Cm),
            "m" | "metre" | "metres" | "meter" | "meters" => Ok(Unit::M),
            "in" | "inch" | "inches" => Ok(Unit::In),
            other => Err(UnknownUnit(other.to_string())),
        }
    }
}

impl fmt::Display for Unit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Unit::Mm => "mm",
            Unit::Cm => "cm",
            Unit::M => "m",
            Unit::In => "in",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_unit_and_rejects_others() {
        assert_eq!("mm".parse::<Unit>().unwrap().metres(), 1e-3);
        assert_eq!("IN".parse::<Unit>().unwrap().metres(), 0.0254);
        assert!("ft".parse::<Unit>().is_err());
    }

    #[test]
    fn only_stones_far_outside_ballast_sizes_are_doubted() {
        assert!(unit_doubt(0.04, Unit::Mm).is_none());
        assert!(unit_doubt(0.0002, Unit::Mm).is_none());
        let w = unit_doubt(0.04e-3, Unit::Mm).unwrap();
        assert!(
            w.contains("0.0400 mm read as mm") && w.contains("--unit"),
            "{w}"
        );
        assert!(unit_doubt(41.8, Unit::M).is_some());
    }
}
