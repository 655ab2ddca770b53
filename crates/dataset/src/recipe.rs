//! The scene recipe: every random choice of one scene, sampled up front from
//! (dataset seed, scene index, stage) so that any shard can make any scene alone, and saved as
//! `scene.json`'s `recipe` so that re-running it gives the same bytes.

use ballast_core::SeedKey;
use ballast_grading::Gradation;
use ballast_render::light::{LightingName, LightingSpec};
use ballast_render::material::procedural::RockLook;
use ballast_render::photo::Photo;
use serde::{Deserialize, Serialize};

use crate::appearance::AppearanceRecipe;
use crate::config::Config;

/// Every choice that makes one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneRecipe {
    /// Scene id (folder name).
    pub id: String,
    /// Index in the dataset plan.
    pub index: u64,
    /// Dataset seed.
    pub seed: u64,
    /// Target gradation (resolved table).
    pub gradation: Gradation,
    /// Coarse rock look (the paper's lab materials).
    pub rock_look: RockLook,
    /// Fines look.
    pub fines_look: RockLook,
    /// Texture-mixing parameter r of paper Eq. (5), rising with FI.
    pub mix_r: f64,
    /// Looks of the scene and how its stones vary (absent in recipes before issue 18: one
    /// look, no variation).
    #[serde(default)]
    pub appearance: AppearanceRecipe,
    /// Lighting conditions, one image each.
    pub lightings: Vec<LightingSpec>,
    /// Seed of the per-pixel samplers.
    pub render_seed: u64,
    /// Photographic options of each lighting's image, in `lightings` order (empty in recipes
    /// before the `[photo]` section: plain renders).
    #[serde(default)]
    pub photo: Vec<Photo>,
}

/// Texture-mixing strength for a gradation: r grows linearly with the 3/8 in. fouling index,
/// from clean rock (r = 0) to r = 0.15 at FI 40. Eq. (5) covers at least the share r of every
/// point evenly, a veil that at r = 0.6 hid the stones' own colours; the patchy dust coating
/// of the appearance stage carries the rest of the visible fouling.
pub fn mix_r_for(fi_9_5: f64) -> f64 {
    (fi_9_5 / 40.0 * 0.15).clamp(0.0, 0.15)
}

/// The recipe's lighting for `name`: what the name leaves open is drawn from `rng` (a sun
/// 35-70 degrees up anywhere around, turbidity 2-4.5, an HDR map's rotation). A named sun
/// place still takes its draws, so the lightings after it keep their values.
fn sample_lighting(name: &LightingName, rng: &mut ballast_core::rng::Rng) -> LightingSpec {
    match name {
        LightingName::Sun { at } => {
            let elevation = rng.range(35.0, 70.0) as f32;
            let azimuth = rng.range(0.0, 360.0) as f32;
            let turbidity = rng.range(2.0, 4.5) as f32;
            let (elevation_deg, azimuth_deg) = at.unwrap_or((elevation, azimuth));
            LightingSpec::Sun {
                elevation_deg,
                azimuth_deg,
                turbidity,
            }
        }
        LightingName::Overcast => LightingSpec::Overcast,
        LightingName::Shade => LightingSpec::Shade {
            turbidity: rng.range(2.0, 4.5) as f32,
        },
        LightingName::Uniform => name.default_spec(),
        LightingName::Hdr(path) => LightingSpec::Hdr {
            path: path.clone(),
            rotation_deg: rng.range(0.0, 360.0) as f32,
            intensity: 1.0,
        },
    }
}

impl SceneRecipe {
    /// Samples the recipe of scene `index` (`id`) with target `gradation`.
    pub fn sample(
        config: &Config,
        index: u64,
        id: &str,
        gradation: Gradation,
    ) -> Result<Self, String> {
        let key = SeedKey::new(config.seed, index, "recipe");
        let mut rng = key.rng();
        let rocks = [
            RockLook::Limestone,
            RockLook::Quartzite,
            RockLook::Basalt,
            RockLook::Granite,
        ];
        let fines = [
            RockLook::FinesSoil,
            RockLook::FinesDust,
            RockLook::FinesClay,
            RockLook::FinesSand,
        ];
        // These two draws are superseded by the appearance stream below but still taken, so
        // the lightings that follow keep the values they had before per-stone looks.
        let _ = rocks[rng.index(rocks.len())];
        let _ = fines[rng.index(fines.len())];
        let fi = gradation.indices().fi_9_5;
        let (rock_look, fines_look, appearance) =
            config.appearance.sample_scene(config.seed, index, fi)?;
        let mix_r = mix_r_for(fi);
        let mut lightings = Vec::new();
        for name in &config.render.lightings {
            lightings.push(sample_lighting(name, &mut rng));
        }
        Ok(SceneRecipe {
            id: id.to_string(),
            index,
            seed: config.seed,
            gradation,
            rock_look,
            fines_look,
            mix_r,
            appearance,
            photo: (0..lightings.len() as u64)
                .map(|k| config.photo.sample(config.seed, index, k))
                .collect(),
            lightings,
            render_seed: SeedKey::new(config.seed, index, "render").rng().next_u64(),
        })
    }
}
