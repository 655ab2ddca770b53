//! How stones and fines look: the `[appearance]` config section, the per-scene choice of looks
//! (saved in the recipe) and the per-stone variation drawn when the render scene is built.
//!
//! The published pipeline assigns 1–4 of 25 photographed ballast textures per scene; real
//! gravel photos with per-stone masks show a spread of stone mean chromaticity of 0.012–0.018
//! and a between-stone luminance CV of 0.20–0.33 (issue 18). One look per scene gave 0.0005.
//! So a scene draws 1–4 looks of similar lightness (a quarry's stones differ, but not as
//! limestone from basalt), and every stone gets its own value, hue and grain scale within its
//! look from a keyed stream (seed, scene, "appearance", particle id): the same seed gives the
//! same stones whatever the thread count or shard.
//!
//! Fouling (paper Eq. 5–6) is per stone: the texture-mixing rate r grows with the fouling
//! index and with how deep the stone sits in the fines, and stones carry a dust coating on
//! their upward faces that grows with the fouling index, so fouling shows on the top layer.

use std::path::PathBuf;

use ballast_core::SeedKey;
use ballast_render::material::texture_file::list_texture_folder;
use ballast_render::material::{Look, Material, RockLook};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The `[appearance]` section.
///
/// ```toml
/// [appearance]
/// looks = ["limestone", "quartzite", "basalt", "granite", "dolomite", "greywacke",
///          "granite_pink", "gneiss"]      # or "folder:PATH" (PNG / JPEG, one image per stone)
/// fines_looks = ["fines_soil", "fines_dust", "fines_clay", "fines_sand"]   # or "folder:PATH"
/// looks_per_scene = [1, 4]
/// max_look_ratio = 1.6    # looks sharing a scene differ in mean luminance by at most this factor
/// max_chroma_difference = 0.06   # ... and in normalised r, g or b by at most this
/// value_jitter = 0.43     # std of ln(stone value factor)
/// hue_jitter = 0.15       # std of the warm tint shift (cool side: a third; green-magenta: a fifth)
/// grain_jitter = 0.25     # std of ln(stone grain-scale factor)
/// tile_m = 0.08           # repeat of image looks, metres
/// depth_gain = 0.8        # mixing rate r_i = r(FI) (1 + depth_gain (burial - 0.5))
/// dust_max = 0.5          # dust-covered share of top faces at FI 40 and above
/// wet = 0.0               # moisture 0..1: darker, more saturated
/// relief = 0.25           # slope of the fracture relief on stone faces (0 = flat facets)
/// relief_scale = 0.3      # its feature size over the stone's size
/// gap_fill_max = 0.9      # share of the deepest void surfaces under lodged fines at FI 19+
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AppearanceSection {
    /// Rock looks a scene draws from: built-in names or `folder:PATH`.
    pub looks: Vec<String>,
    /// Fines looks (one per scene): built-in names or `folder:PATH`.
    pub fines_looks: Vec<String>,
    /// Fewest and most looks in one scene.
    pub looks_per_scene: [u32; 2],
    /// Largest ratio of mean luminance between the looks of one scene (>= 1). Image looks
    /// count as compatible with every look.
    pub max_look_ratio: f64,
    /// Largest difference of mean normalised r, g or b (r / (r + g + b)) between the looks of
    /// one scene: red quartzite and grey granite do not come from one quarry.
    pub max_chroma_difference: f64,
    /// Standard deviation of the natural log of a stone's value (brightness) factor.
    pub value_jitter: f64,
    /// Standard deviation of a stone's warm tint shift (its cool side a third of it, the
    /// green-magenta axis a fifth).
    pub hue_jitter: f64,
    /// Standard deviation of the natural log of a stone's grain-scale factor.
    pub grain_jitter: f64,
    /// Tile size of image looks, metres.
    pub tile_m: f64,
    /// How strongly burial in the fines raises a stone's mixing rate (0 = the same r for all).
    pub depth_gain: f64,
    /// Dust-covered share of upward faces at FI >= 40 (linear in FI below).
    pub dust_max: f64,
    /// Moisture, 0 (dry) to 1.
    pub wet: f64,
    /// Slope of the fracture relief on stone faces (shading only; 0 = flat facets).
    pub relief: f64,
    /// Feature size of the fracture relief over the stone's size.
    pub relief_scale: f64,
    /// Share of surface covered by fines lodged in the voids below the top stones at
    /// FI >= 19 (linear from nothing at FI 7: clean ballast holds no fines in its voids).
    pub gap_fill_max: f64,
}

impl Default for AppearanceSection {
    fn default() -> Self {
        AppearanceSection {
            looks: RockLook::ROCKS.iter().map(|l| look_name(*l)).collect(),
            fines_looks: RockLook::FINES.iter().map(|l| look_name(*l)).collect(),
            looks_per_scene: [1, 4],
            max_look_ratio: 1.6,
            max_chroma_difference: 0.06,
            value_jitter: 0.43,
            hue_jitter: 0.15,
            grain_jitter: 0.25,
            tile_m: 0.08,
            depth_gain: 0.8,
            dust_max: 0.5,
            wet: 0.0,
            relief: 0.25,
            relief_scale: 0.3,
            gap_fill_max: 0.9,
        }
    }
}

/// The config name of a built-in look (`granite_pink`).
pub fn look_name(l: RockLook) -> String {
    serde_json::to_value(l)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .expect("looks serialise as strings")
}

/// One look of a scene: built in, or the images of a folder (sorted by name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SceneLook {
    /// A procedural look.
    Procedural(RockLook),
    /// Image files; each stone of this look takes one, drawn from its stream.
    Images(Vec<PathBuf>),
}

/// The appearance choices of one scene, saved in the recipe. The default (what recipes written
/// before issue 18 read as) is one look per scene, no per-stone variation, one mixing rate for
/// all stones and no dust.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct AppearanceRecipe {
    /// The scene's rock looks (empty: the recipe's `rock_look` alone).
    pub looks: Vec<SceneLook>,
    /// The fines look when it is a folder of images (else the recipe's `fines_look`).
    pub fines_images: Option<Vec<PathBuf>>,
    /// As [`AppearanceSection::value_jitter`].
    pub value_jitter: f64,
    /// As [`AppearanceSection::hue_jitter`].
    pub hue_jitter: f64,
    /// As [`AppearanceSection::grain_jitter`].
    pub grain_jitter: f64,
    /// As [`AppearanceSection::tile_m`].
    pub tile_m: f64,
    /// As [`AppearanceSection::depth_gain`].
    pub depth_gain: f64,
    /// Dust-covered share of upward faces for this scene's fouling index.
    pub dust: f64,
    /// Moisture.
    pub wet: f64,
    /// As [`AppearanceSection::relief`] (0 in recipes before the relief: flat facets).
    pub relief: f64,
    /// As [`AppearanceSection::relief_scale`].
    pub relief_scale: f64,
    /// Lodged-fines share for this scene's fouling index (0 in older recipes).
    pub gap_fill: f64,
}

enum Parsed {
    Builtin(RockLook),
    Folder(Vec<PathBuf>),
}

fn parse_look(key: &str, s: &str) -> Result<Parsed, String> {
    if let Some(dir) = s.strip_prefix("folder:") {
        let files = list_texture_folder(std::path::Path::new(dir))
            .map_err(|e| format!("appearance.{key}: {e}"))?;
        return Ok(Parsed::Folder(files));
    }
    serde_json::from_value::<RockLook>(serde_json::Value::String(s.to_string()))
        .map(Parsed::Builtin)
        .map_err(|_| {
            format!(
                "appearance.{key}: unknown look \"{s}\" (expected folder:PATH or one of {})",
                RockLook::ROCKS
                    .iter()
                    .chain(RockLook::FINES.iter())
                    .map(|l| look_name(*l))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
}

fn luminance(l: RockLook) -> f64 {
    let a = l.mean_albedo();
    (0.2126 * a.x + 0.7152 * a.y + 0.0722 * a.z) as f64
}

/// Mean luminance and normalised r, g, b of a built-in look.
fn character(l: RockLook) -> (f64, [f64; 3]) {
    let a = l.mean_albedo();
    let s = (a.x + a.y + a.z).max(1e-6) as f64;
    (
        luminance(l),
        [a.x as f64 / s, a.y as f64 / s, a.z as f64 / s],
    )
}

impl AppearanceSection {
    /// Checks ranges and names (folders are listed when a scene is planned).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &str, value: String, reason: &str| ConfigError::Value {
            key: format!("appearance.{key}"),
            value,
            reason: reason.into(),
        };
        for (key, list) in [("looks", &self.looks), ("fines_looks", &self.fines_looks)] {
            if list.is_empty() {
                return Err(bad(key, "[]".into(), "name at least one look"));
            }
            for s in list {
                if !s.starts_with("folder:") {
                    parse_look(key, s).map_err(|e| {
                        // The error's own key prefix is the one `bad` gives.
                        let prefix = format!("appearance.{key}: ");
                        bad(
                            key,
                            format!("\"{s}\""),
                            e.strip_prefix(&prefix).unwrap_or(&e),
                        )
                    })?;
                }
            }
        }
        let [lo, hi] = self.looks_per_scene;
        if lo == 0 || lo > hi {
            return Err(bad(
                "looks_per_scene",
                format!("[{lo}, {hi}]"),
                "need 1 <= fewest <= most",
            ));
        }
        if !(0.0..=1.0).contains(&self.max_chroma_difference) {
            return Err(bad(
                "max_chroma_difference",
                self.max_chroma_difference.to_string(),
                "must be in 0..1",
            ));
        }
        if !(self.max_look_ratio >= 1.0 && self.max_look_ratio.is_finite()) {
            return Err(bad(
                "max_look_ratio",
                self.max_look_ratio.to_string(),
                "must be >= 1",
            ));
        }
        for (key, v, max) in [
            ("value_jitter", self.value_jitter, 1.0),
            ("hue_jitter", self.hue_jitter, 0.3),
            ("grain_jitter", self.grain_jitter, 1.0),
            ("depth_gain", self.depth_gain, 4.0),
            ("dust_max", self.dust_max, 1.0),
            ("wet", self.wet, 1.0),
            ("relief", self.relief, 1.0),
            ("gap_fill_max", self.gap_fill_max, 1.0),
        ] {
            if !(0.0..=max).contains(&v) {
                return Err(bad(key, v.to_string(), &format!("must be in 0..{max}")));
            }
        }
        if !(self.relief_scale > 0.0 && self.relief_scale <= 4.0) {
            return Err(bad(
                "relief_scale",
                self.relief_scale.to_string(),
                "must be in (0, 4]",
            ));
        }
        if !(self.tile_m > 0.0 && self.tile_m.is_finite()) {
            return Err(bad("tile_m", self.tile_m.to_string(), "must be > 0"));
        }
        Ok(())
    }

    /// Draws the looks of one scene: the first uniformly from `looks`, then up to
    /// `looks_per_scene[1]` in all (at least `[0]` where enough are compatible) among those whose
    /// mean luminance is within `max_look_ratio` of the first. Returns (primary built-in look,
    /// all looks, fines look, fines images).
    #[allow(clippy::type_complexity)]
    pub fn sample_scene(
        &self,
        seed: u64,
        index: u64,
        fi_9_5: f64,
    ) -> Result<(RockLook, RockLook, AppearanceRecipe), String> {
        let mut rng = SeedKey::new(seed, index, "appearance-scene").rng();
        let mut pool: Vec<(Parsed, Option<(f64, [f64; 3])>)> = Vec::new();
        for s in &self.looks {
            let p = parse_look("looks", s)?;
            let c = match &p {
                Parsed::Builtin(l) => Some(character(*l)),
                Parsed::Folder(_) => None,
            };
            pool.push((p, c));
        }
        let [lo, hi] = self.looks_per_scene;
        let want = lo as usize + rng.index((hi - lo) as usize + 1);
        let first = pool.swap_remove(rng.index(pool.len()));
        let mut chosen = vec![first];
        // Compatible candidates in config order, then a keyed shuffle, so the choice does not
        // depend on anything but the seed and the config.
        let l0 = chosen[0].1;
        let mut candidates: Vec<(Parsed, Option<(f64, [f64; 3])>)> = pool
            .into_iter()
            .filter(|(_, l)| match (l0, *l) {
                (Some((a, ca)), Some((b, cb))) => {
                    a.max(b) / a.min(b).max(1e-6) <= self.max_look_ratio
                        && (0..3).all(|k| (ca[k] - cb[k]).abs() <= self.max_chroma_difference)
                }
                _ => true,
            })
            .collect();
        rng.shuffle(&mut candidates);
        chosen.extend(candidates.into_iter().take(want.saturating_sub(1)));
        let looks: Vec<SceneLook> = chosen
            .into_iter()
            .map(|(p, _)| match p {
                Parsed::Builtin(l) => SceneLook::Procedural(l),
                Parsed::Folder(f) => SceneLook::Images(f),
            })
            .collect();
        let primary = looks
            .iter()
            .find_map(|l| match l {
                SceneLook::Procedural(r) => Some(*r),
                SceneLook::Images(_) => None,
            })
            .unwrap_or(RockLook::Granite);
        let fines_spec = &self.fines_looks[rng.index(self.fines_looks.len())];
        let (fines_look, fines_images) = match parse_look("fines_looks", fines_spec)? {
            Parsed::Builtin(l) => (l, None),
            Parsed::Folder(f) => (RockLook::FinesSoil, Some(f)),
        };
        Ok((
            primary,
            fines_look,
            AppearanceRecipe {
                looks,
                fines_images,
                value_jitter: self.value_jitter,
                hue_jitter: self.hue_jitter,
                grain_jitter: self.grain_jitter,
                tile_m: self.tile_m,
                depth_gain: self.depth_gain,
                dust: self.dust_max * (fi_9_5 / 40.0).clamp(0.0, 1.0),
                wet: self.wet,
                relief: self.relief,
                relief_scale: self.relief_scale,
                gap_fill: self.gap_fill_max * ((fi_9_5 - 7.0) / 12.0).clamp(0.0, 1.0),
            },
        ))
    }
}

/// What one stone looks like: its material, from the scene's choices and its own stream.
pub struct StoneLook<'a> {
    /// The scene's appearance choices.
    pub appearance: &'a AppearanceRecipe,
    /// The scene's primary look (used when `appearance.looks` is empty).
    pub rock_look: RockLook,
    /// The fines look mixed onto stones.
    pub fines: Look,
    /// The scene's mixing rate r for its fouling index.
    pub mix_r: f64,
}

/// Where one stone sits relative to the fines.
#[derive(Debug, Clone, Copy)]
pub struct StonePlace {
    /// Share of its height below the fines surface, 0..1.
    pub burial: f64,
    /// Its size (volume-equivalent diameter), metres.
    pub size: f64,
    /// World height below which lodged fines cover their full share, metres.
    pub fines_level: f64,
    /// Height above `fines_level` over which lodged fines fade out, metres.
    pub gap_band: f64,
}

impl StoneLook<'_> {
    /// The material of one stone drawn from `key` (its own item of the scene's
    /// "appearance" stage), placed at `place`.
    pub fn material(&self, key: SeedKey, place: StonePlace) -> Material {
        let burial = place.burial;
        let a = self.appearance;
        let mut rng = key.rng();
        // Always the same number of draws, so one knob never shifts another's values.
        let pick = rng.uniform();
        let (zv, zh1, zh2, zg) = (rng.normal(), rng.normal(), rng.normal(), rng.normal());
        let pick_img = rng.next_u64();
        let dust_u = rng.uniform();
        let coarse = if a.looks.is_empty() {
            Look::Procedural(self.rock_look)
        } else {
            match &a.looks[((pick * a.looks.len() as f64) as usize).min(a.looks.len() - 1)] {
                SceneLook::Procedural(l) => Look::Procedural(*l),
                SceneLook::Images(files) => Look::Image {
                    path: files[(pick_img % files.len() as u64) as usize].clone(),
                    tile_m: a.tile_m as f32,
                },
            }
        };
        let value = (a.value_jitter * zv).exp();
        // Real ballast runs from neutral grey to warm (iron-stained) grey-brown, seldom to
        // blue: the warm side of the warm-cool shift gets its full spread and moves toward
        // brown (red up, green a little, blue down), the cool side a third of it. The
        // green-magenta axis gets a fifth: green, teal or purple stones read as paint.
        let w = a.hue_jitter * zh1;
        let h1 = if w < 0.0 { w / 3.0 } else { w };
        let h2 = 0.2 * a.hue_jitter * zh2;
        let tint = [
            (value * (1.0 + h1 - 0.5 * h2)).clamp(0.0, 4.0) as f32,
            (value * (1.0 + 0.3 * h1 + h2)).clamp(0.0, 4.0) as f32,
            (value * (1.0 - h1 - 0.5 * h2)).clamp(0.0, 4.0) as f32,
        ];
        let base = Material::default();
        let r = self.mix_r * (1.0 + a.depth_gain * (burial.clamp(0.0, 1.0) - 0.5));
        Material {
            coarse,
            fine: self.fines.clone(),
            mix_r: r.clamp(0.0, 1.0) as f32,
            feature_size: base.feature_size * (a.grain_jitter * zg).exp() as f32,
            tint,
            // Stones differ in how much dust they hold (shape of the top face, exposure, how
            // recently traffic or rain disturbed them): fouled ballast shows caked and nearly
            // clean stones side by side. (This does not raise the between-stone luminance CV
            // at fi39: measured 0.163 -> 0.158 on the paper scene of tests/appearance.rs.)
            dust: (a.dust * (0.15 + 1.7 * dust_u)).clamp(0.0, 1.0) as f32,
            wet: a.wet as f32,
            // Fracture steps a few per facet whatever the stone's size: a 60 mm stone at
            // 2500 px is hundreds of pixels across and its facets must not read as planes.
            relief: a.relief as f32,
            relief_size: (a.relief_scale * place.size).max(1e-4) as f32,
            gap_fill: a.gap_fill as f32,
            fines_level: place.fines_level as f32,
            gap_band: place.gap_band.max(1e-3) as f32,
            ..base
        }
    }
}

/// Between-stone colour statistics of one image, as issue 18 measures real gravel photos.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StoneStats {
    /// Stones counted (at least `min_pixels` in the instance mask).
    pub stones: usize,
    /// Spread of stone mean colours: the root mean square over r, g, b of the standard
    /// deviation over stones of the stone's mean normalised channel (r / (r + g + b), ...).
    pub colour_spread: f64,
    /// Between-stone luminance CV: standard deviation over mean of the stones' mean luma
    /// (Rec. 709 weights on the sRGB values, as an image file holds them).
    pub luminance_cv: f64,
}

/// [`StoneStats`] of an 8-bit sRGB image (`rgb`, 3 bytes per pixel) against its instance
/// mask (`instance`, one id per pixel, 0 = no stone).
pub fn stone_stats(rgb: &[u8], instance: &[u32], min_pixels: usize) -> StoneStats {
    assert_eq!(rgb.len(), 3 * instance.len(), "image and mask sizes differ");
    let mut acc: std::collections::BTreeMap<u32, ([f64; 3], usize)> = Default::default();
    for (k, &id) in instance.iter().enumerate() {
        if id == 0 {
            continue;
        }
        let e = acc.entry(id).or_default();
        for c in 0..3 {
            e.0[c] += rgb[3 * k + c] as f64 / 255.0;
        }
        e.1 += 1;
    }
    let means: Vec<[f64; 3]> = acc
        .values()
        .filter(|(_, n)| *n >= min_pixels)
        .map(|(s, n)| s.map(|v| v / *n as f64))
        .collect();
    let n = means.len();
    if n < 2 {
        return StoneStats {
            stones: n,
            colour_spread: 0.0,
            luminance_cv: 0.0,
        };
    }
    let mean_std = |xs: &[f64]| {
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64;
        (m, v.sqrt())
    };
    let mut var = 0.0;
    for c in 0..3 {
        let xs: Vec<f64> = means
            .iter()
            .map(|m| m[c] / (m[0] + m[1] + m[2]).max(1e-9))
            .collect();
        var += mean_std(&xs).1.powi(2) / 3.0;
    }
    let luma: Vec<f64> = means
        .iter()
        .map(|m| 0.2126 * m[0] + 0.7152 * m[1] + 0.0722 * m[2])
        .collect();
    let (lm, ls) = mean_std(&luma);
    StoneStats {
        stones: n,
        colour_spread: var.sqrt(),
        luminance_cv: ls / lm.max(1e-9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_draw_one_to_four_looks_of_similar_lightness() {
        let a = AppearanceSection::default();
        let mut counts = [0usize; 5];
        for index in 0..200 {
            let (primary, _, r) = a.sample_scene(3, index, 23.0).unwrap();
            counts[r.looks.len()] += 1;
            let lums: Vec<f64> = r
                .looks
                .iter()
                .map(|l| match l {
                    SceneLook::Procedural(l) => luminance(*l),
                    SceneLook::Images(_) => unreachable!(),
                })
                .collect();
            assert_eq!(r.looks[0], SceneLook::Procedural(primary));
            for l in &lums {
                let ratio = l.max(lums[0]) / l.min(lums[0]);
                assert!(ratio <= a.max_look_ratio, "scene {index}: {lums:?}");
            }
            assert_eq!(r, a.sample_scene(3, index, 23.0).unwrap().2);
        }
        assert_eq!(counts[0], 0);
        assert!(
            counts[1] > 0 && counts[2] > 0 && counts[3] > 0,
            "{counts:?}"
        );
    }

    #[test]
    fn stone_stats_measure_spread_and_cv_of_stone_means() {
        // Two stones of 4 pixels: grey 0.2 and a reddish 0.4; one stone of 1 pixel is ignored.
        let px = |r: u8, g: u8, b: u8| [r, g, b];
        let mut rgb = Vec::new();
        let mut ids = Vec::new();
        for _ in 0..4 {
            rgb.extend(px(51, 51, 51));
            ids.push(1);
            rgb.extend(px(122, 102, 82));
            ids.push(2);
        }
        rgb.extend(px(255, 0, 0));
        ids.push(3);
        let s = stone_stats(&rgb, &ids, 2);
        assert_eq!(s.stones, 2);
        let l1 = 0.2;
        let l2 = (0.2126 * 122.0 + 0.7152 * 102.0 + 0.0722 * 82.0) / 255.0;
        let cv = (l2 - l1) / 2f64.sqrt() / ((l1 + l2) / 2.0);
        assert!((s.luminance_cv - cv).abs() < 1e-9, "{s:?} vs {cv}");
        // Normalised red 1/3 vs 122/306: per channel std |a - b| / sqrt 2.
        let d = [
            122.0 / 306.0 - 1.0 / 3.0,
            102.0 / 306.0 - 1.0 / 3.0,
            82.0 / 306.0 - 1.0 / 3.0,
        ];
        let spread = (d.iter().map(|x| x * x / 2.0).sum::<f64>() / 3.0).sqrt();
        assert!((s.colour_spread - spread).abs() < 1e-9, "{s:?} vs {spread}");
    }

    #[test]
    fn bad_appearance_values_name_the_key() {
        let a = AppearanceSection {
            looks: vec!["granit".into()],
            ..Default::default()
        };
        let e = a.validate().unwrap_err().to_string();
        assert!(
            e.contains("appearance.looks") && e.contains("granit"),
            "{e}"
        );
        let a = AppearanceSection {
            looks_per_scene: [3, 2],
            ..Default::default()
        };
        assert!(a
            .validate()
            .unwrap_err()
            .to_string()
            .contains("looks_per_scene"));
        let a = AppearanceSection {
            looks: vec!["folder:/nonexistent/x".into()],
            ..Default::default()
        };
        let e = a.sample_scene(1, 0, 7.0).unwrap_err();
        assert!(e.contains("/nonexistent/x"), "{e}");
    }
}
