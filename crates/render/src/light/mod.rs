//! Lighting conditions: what a scene is rendered under.
//!
//! A [`LightingSpec`] is the user-facing description (serde, and parsed from the CLI list
//! `sun,overcast,shade,hdr:FILE`); [`LightSetup::build`] turns it into the two lights the
//! integrator samples: an environment map ([`envmap::EnvMap`], importance-sampled) and an
//! optional [`sun::Sun`]. Absolute scale is irrelevant for the 8-bit images (exposure is set
//! from the horizontal irradiance, see [`crate::tonemap`]), so the analytic lightings put the
//! sun's normal irradiance at 1 and size the sky relative to it.

pub mod distribution;
pub mod envmap;
pub mod sky;
pub mod sun;

use std::path::PathBuf;

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::{RenderError, Result};
pub use envmap::EnvMap;
pub use sun::Sun;

/// The sun's mean angular diameter seen from Earth, degrees.
pub const SUN_DIAMETER_DEG: f32 = 0.533;

/// One lighting condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LightingSpec {
    /// Direct sun (finite disc) plus the analytic clear sky.
    Sun {
        /// Sun elevation above the horizon, degrees.
        elevation_deg: f32,
        /// Sun azimuth from +x towards +y, degrees.
        azimuth_deg: f32,
        /// Atmospheric turbidity (2 clear .. 10 hazy).
        turbidity: f32,
    },
    /// CIE standard overcast sky.
    Overcast,
    /// Shade: the clear sky only, the sun occluded (bluish, soft light).
    Shade {
        /// Atmospheric turbidity.
        turbidity: f32,
    },
    /// A user equirectangular HDR environment (.hdr or .exr, z-up lat-long, row 0 = zenith).
    Hdr {
        /// The file.
        path: PathBuf,
        /// Rotation about +z, degrees.
        rotation_deg: f32,
        /// Radiance multiplier.
        intensity: f32,
    },
    /// A uniform environment of one radiance (tests: the white furnace).
    Uniform {
        /// Linear RGB radiance.
        radiance: [f32; 3],
    },
    /// The sun alone under a black sky, with a given normal irradiance (tests: analytic plane).
    SunOnly {
        /// Elevation, degrees.
        elevation_deg: f32,
        /// Azimuth, degrees.
        azimuth_deg: f32,
        /// Irradiance on a surface facing the sun (per channel).
        irradiance: f32,
    },
}

impl LightingSpec {
    /// The default sunny condition: sun at 50° elevation from the south-east, turbidity 3.
    pub fn default_sun() -> Self {
        LightingSpec::Sun {
            elevation_deg: 50.0,
            azimuth_deg: 135.0,
            turbidity: 3.0,
        }
    }

    /// A short name for file names (`rgb_<name>.png`).
    pub fn name(&self) -> String {
        match self {
            LightingSpec::Sun { .. } => "sun".into(),
            LightingSpec::Overcast => "overcast".into(),
            LightingSpec::Shade { .. } => "shade".into(),
            LightingSpec::Hdr { path, .. } => format!(
                "hdr_{}",
                path.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default()
            ),
            LightingSpec::Uniform { .. } => "uniform".into(),
            LightingSpec::SunOnly { .. } => "sun_only".into(),
        }
    }

    /// Parses a comma-separated list of [`LightingName`]s, each with its fixed defaults
    /// ([`LightingName::default_spec`]).
    pub fn parse_list(s: &str) -> Result<Vec<Self>> {
        Ok(LightingName::parse_list(s)?
            .iter()
            .map(LightingName::default_spec)
            .collect())
    }
}

/// A lighting as a user names it, in a config's `render.lightings` or `render --lighting`:
/// `sun`, `sun:ELEVATION_DEG:AZIMUTH_DEG`, `overcast`, `shade`, `uniform` or `hdr:FILE`.
/// The one parser of these names; what is not named (a sun's place, a sky's turbidity, an
/// HDR map's rotation) is filled in by the caller: fixed defaults on the command line
/// ([`LightingName::default_spec`]), draws of the scene's recipe in a dataset.
#[derive(Debug, Clone, PartialEq)]
pub enum LightingName {
    /// Sun and clear sky, at a given (elevation, azimuth) in degrees or anywhere.
    Sun {
        /// Elevation and azimuth, degrees, when named.
        at: Option<(f32, f32)>,
    },
    /// CIE overcast sky.
    Overcast,
    /// Clear sky, sun occluded.
    Shade,
    /// A uniform white environment.
    Uniform,
    /// An equirectangular HDR environment file.
    Hdr(PathBuf),
}

impl LightingName {
    /// Parses one name; the error names it and lists what is accepted.
    pub fn parse(item: &str) -> Result<Self> {
        if item == "sun" {
            Ok(LightingName::Sun { at: None })
        } else if let Some(rest) = item.strip_prefix("sun:") {
            let parts: Vec<&str> = rest.split(':').collect();
            let num = |k: usize| -> Result<f32> {
                parts
                    .get(k)
                    .and_then(|p| p.parse::<f32>().ok())
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        RenderError::InvalidSetting(format!(
                            "lighting '{item}': expected sun:ELEVATION_DEG:AZIMUTH_DEG"
                        ))
                    })
            };
            if parts.len() != 2 {
                return Err(RenderError::InvalidSetting(format!(
                    "lighting '{item}': expected sun:ELEVATION_DEG:AZIMUTH_DEG"
                )));
            }
            let el = num(0)?;
            if !(0.0..=90.0).contains(&el) {
                return Err(RenderError::InvalidSetting(format!(
                    "lighting '{item}': elevation {el} not in 0..90"
                )));
            }
            Ok(LightingName::Sun {
                at: Some((el, num(1)?)),
            })
        } else if item == "overcast" {
            Ok(LightingName::Overcast)
        } else if item == "shade" {
            Ok(LightingName::Shade)
        } else if item == "uniform" {
            Ok(LightingName::Uniform)
        } else if let Some(p) = item.strip_prefix("hdr:").filter(|p| !p.is_empty()) {
            Ok(LightingName::Hdr(PathBuf::from(p)))
        } else {
            Err(RenderError::InvalidSetting(format!(
                "unknown lighting '{item}' (expected sun, sun:EL:AZ, overcast, shade, uniform or hdr:FILE)"
            )))
        }
    }

    /// Parses a comma-separated list of names. An empty list, or an empty name in it (`sun,`,
    /// `sun,,shade`: a name likely lost in editing), is an error.
    pub fn parse_list(s: &str) -> Result<Vec<Self>> {
        if s.trim().is_empty() {
            return Err(RenderError::InvalidSetting("empty lighting list".into()));
        }
        s.split(',')
            .map(str::trim)
            .map(|x| {
                if x.is_empty() {
                    Err(RenderError::InvalidSetting(format!(
                        "lighting list '{s}' has an empty name"
                    )))
                } else {
                    LightingName::parse(x)
                }
            })
            .collect()
    }

    /// The lighting with fixed defaults for what the name leaves open: the sun of
    /// [`LightingSpec::default_sun`], turbidity 3, an HDR map unrotated at intensity 1.
    pub fn default_spec(&self) -> LightingSpec {
        match self {
            LightingName::Sun { at: None } => LightingSpec::default_sun(),
            LightingName::Sun { at: Some((el, az)) } => LightingSpec::Sun {
                elevation_deg: *el,
                azimuth_deg: *az,
                turbidity: 3.0,
            },
            LightingName::Overcast => LightingSpec::Overcast,
            LightingName::Shade => LightingSpec::Shade { turbidity: 3.0 },
            LightingName::Uniform => LightingSpec::Uniform { radiance: [1.0; 3] },
            LightingName::Hdr(p) => LightingSpec::Hdr {
                path: p.clone(),
                rotation_deg: 0.0,
                intensity: 1.0,
            },
        }
    }
}

impl std::fmt::Display for LightingName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LightingName::Sun { at: None } => f.write_str("sun"),
            LightingName::Sun { at: Some((el, az)) } => write!(f, "sun:{el}:{az}"),
            LightingName::Overcast => f.write_str("overcast"),
            LightingName::Shade => f.write_str("shade"),
            LightingName::Uniform => f.write_str("uniform"),
            LightingName::Hdr(p) => write!(f, "hdr:{}", p.display()),
        }
    }
}

impl std::str::FromStr for LightingName {
    type Err = RenderError;
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s)
    }
}

// Configs hold lighting names as strings: read through the parser, written back as named.
impl Serialize for LightingName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for LightingName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::parse(&s).map_err(|e| match e {
            RenderError::InvalidSetting(m) => serde::de::Error::custom(m),
            e => serde::de::Error::custom(e),
        })
    }
}

/// A lighting ready to sample.
#[derive(Debug, Clone)]
pub struct LightSetup {
    /// File-name label.
    pub name: String,
    /// The environment (sky or HDR map); may be black.
    pub env: EnvMap,
    /// The sun, if direct sun is part of this lighting.
    pub sun: Option<Sun>,
    /// Probability of sampling the sun (rather than the environment) for a vertex's shadow ray:
    /// the sun's share of the horizontal irradiance, kept in [0.1, 0.9] when both lights exist
    /// (so neither is starved); 1 with a black sky, 0 without a sun.
    pub sun_probability: f32,
}

impl LightSetup {
    /// Builds the lights of every spec, naming them uniquely for their image files: several
    /// lightings of one kind (two suns at different places) become `sun`, `sun_2`, ...
    pub fn build_all(specs: &[LightingSpec]) -> Result<Vec<Self>> {
        let mut setups = specs.iter().map(Self::build).collect::<Result<Vec<_>>>()?;
        let mut seen: std::collections::BTreeMap<String, usize> = Default::default();
        for s in &mut setups {
            let n = seen.entry(s.name.clone()).or_insert(0);
            *n += 1;
            if *n > 1 {
                s.name = format!("{}_{n}", s.name);
            }
        }
        Ok(setups)
    }

    /// Builds the lights of `spec` (loads HDR files).
    pub fn build(spec: &LightingSpec) -> Result<Self> {
        let rad = |deg: f32| deg.to_radians();
        let (env, sun) = match spec {
            LightingSpec::Sun {
                elevation_deg,
                azimuth_deg,
                turbidity,
            } => {
                let sun = Sun::new(
                    rad(*elevation_deg),
                    rad(*azimuth_deg),
                    rad(SUN_DIAMETER_DEG),
                    Vec3::new(1.0, 0.97, 0.92),
                );
                // Diffuse share of global horizontal irradiance rises with haze: ~0.15 at T = 3.
                let sky_e = 0.05 * turbidity * sun.horizontal_irradiance().max(0.05);
                (sky::clear_sky(sun.dir, *turbidity, sky_e), Some(sun))
            }
            LightingSpec::Overcast => (sky::overcast(1.0), None),
            LightingSpec::Shade { turbidity } => {
                let sun_dir = Sun::new(rad(50.0), rad(135.0), rad(SUN_DIAMETER_DEG), Vec3::ONE).dir;
                (sky::clear_sky(sun_dir, *turbidity, 1.0), None)
            }
            LightingSpec::Hdr {
                path,
                rotation_deg,
                intensity,
            } => (EnvMap::load(path, rad(*rotation_deg), *intensity)?, None),
            LightingSpec::Uniform { radiance } => (EnvMap::uniform(Vec3::from(*radiance)), None),
            LightingSpec::SunOnly {
                elevation_deg,
                azimuth_deg,
                irradiance,
            } => (
                EnvMap::black(),
                Some(Sun::new(
                    rad(*elevation_deg),
                    rad(*azimuth_deg),
                    rad(SUN_DIAMETER_DEG),
                    Vec3::splat(*irradiance),
                )),
            ),
        };
        let sun_probability = match &sun {
            None => 0.0,
            Some(_) if env.is_black() => 1.0,
            Some(s) => {
                let es = s.horizontal_irradiance();
                (es / (es + env.horizontal_irradiance()).max(1e-12)).clamp(0.1, 0.9)
            }
        };
        Ok(LightSetup {
            name: spec.name(),
            env,
            sun,
            sun_probability,
        })
    }

    /// Irradiance (luminance) on a horizontal surface: sets the exposure.
    pub fn horizontal_irradiance(&self) -> f32 {
        self.env.horizontal_irradiance()
            + self.sun.as_ref().map_or(0.0, |s| s.horizontal_irradiance())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lighting_names_round_trip_and_bad_ones_are_named() {
        for s in [
            "sun",
            "sun:50:135",
            "sun:12.5:-30",
            "overcast",
            "shade",
            "uniform",
            "hdr:a/b.exr",
        ] {
            let n = LightingName::parse(s).unwrap();
            assert_eq!(n.to_string(), s);
            assert_eq!(LightingName::parse(&n.to_string()).unwrap(), n);
        }
        for s in [
            "disco",
            "sun:95:0",
            "sun:40",
            "sun:40:x",
            "sun:40:10:5",
            "hdr:",
            "Sun",
        ] {
            let e = LightingName::parse(s).unwrap_err().to_string();
            assert!(e.contains(&format!("'{s}'")), "{s}: {e}");
        }
        // The command line's list takes each name's fixed defaults.
        let l = LightingSpec::parse_list("sun, shade,sun:30:90").unwrap();
        assert_eq!(l[0], LightingSpec::default_sun());
        assert_eq!(l[1], LightingSpec::Shade { turbidity: 3.0 });
        assert_eq!(
            l[2],
            LightingSpec::Sun {
                elevation_deg: 30.0,
                azimuth_deg: 90.0,
                turbidity: 3.0
            }
        );
        assert!(LightingSpec::parse_list(" , ").is_err());
        for bad in ["sun,", "sun,,shade", ",overcast"] {
            let e = LightingSpec::parse_list(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains("empty name"), "{bad}: {e}");
        }
    }
}
