//! The dataset config: one TOML file holding every knob of `generate`. Unknown keys and bad
//! values are errors naming the file, the key and the line; every field has a default, so an
//! empty file (or none) is the built-in small dataset.
//!
//! ```toml
//! seed = 1
//! gradations = ["fi7", "fi23", "fi39"]   # presets, mixes ("arema4a+fi25") or tables
//! scenes_per_gradation = 1
//!
//! [library]
//! source = "builtin"        # or a library folder written by `shapes build` / `shapes import`
//! count = 120               # builtin only
//! seed = 2024               # builtin only
//!
//! [pile]
//! layout = "dense"          # "paper" (the published runner) or "sparse" (the text's 1 m x 1 m)
//! count_min = 400           # paper / sparse: coarse count range (default: by layout)
//! count_max = 600
//! depth_layers = 2.0        # dense: target depth in median coarse sizes
//! density_kg_m3 = 2650.0
//! fines_displacement_rms_m = 0.003   # fines surface relief (layout default when absent)
//! fines_displacement_modes = 12
//! fines_displacement_max_wave = 8    # waves across the floor: 8 = relief of 6 cm and up
//!
//! [render]
//! resolution = 512
//! spp = 16                  # with noise_threshold: the most samples a pixel takes
//! lightings = ["sun", "overcast"]   # also "shade", "sun:EL:AZ", "uniform", "hdr:FILE"
//! camera = "pinhole"        # or "orthographic" (line scan)
//! noise_threshold = 0.1     # adaptive sampling (default: off, every pixel takes spp)
//! min_spp = 8               # adaptive: samples before the first test (default 16; below
//!                           # spp, or no pixel can stop early)
//!
//! [render.trajectory]       # optional camera path: more frames per lighting, see Trajectory
//! frames = 8
//! start_m = [0.0, -0.1]     # floor x, y (m); or direction_deg + length_m through the centre
//! end_m = [0.0, 0.1]
//! height_m = 0.7            # default: the top camera's height
//!
//! [annotate]
//! min_pixels = 30
//! min_visible_fraction = 0.2
//! min_largest_piece_share = 0.8
//! pointcloud_points = 3000000
//! oblique_views = 4
//!
//! [appearance]             # all keys: crates/dataset/src/appearance.rs
//! looks_per_scene = [1, 4]
//! value_jitter = 0.4
//!
//! [photo]                  # each key turns one step on: crates/dataset/src/photo.rs
//! exposure_ev = [-0.7, 0.7]
//! jpeg_quality = [75, 95]
//!
//! [outputs]
//! pointcloud = true
//! meshes = "world"          # or "compact" (library shape + pose)
//! denoised = false          # also rgb_<lighting>_denoised.png (opt-in; the raw render stays)
//! ```

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::Path;

use ballast_core::text::compact_numbers;
use ballast_grading::GradationSpec;
use ballast_render::camera::{CameraKind, Trajectory};
use ballast_render::light::LightingName;
use serde::{Deserialize, Serialize};

/// Most scenes one dataset may plan. Every count below bounds what a config from a stranger
/// can make `generate` allocate or loop over before any real work (issue 17); each is far
/// above any real use (the paper's datasets have hundreds of scenes and 400-600 particles).
pub const MAX_SCENES: u64 = 1_000_000;
/// Most shapes of a procedural library.
pub const MAX_LIBRARY_SHAPES: usize = 100_000;
/// Most coarse particles in one pile.
pub const MAX_PILE_PARTICLES: usize = 1_000_000;
/// Most lightings (images per view) of one scene.
pub const MAX_LIGHTINGS: usize = 99;
/// Samples every pixel takes before adaptive sampling may stop it, where `render.min_spp`
/// (or `render --min-spp`) is left out.
pub const DEFAULT_MIN_SPP: u32 = 16;

/// Most samples a pixel (the paper renders 64; references for relMSE take a few thousand).
pub const MAX_SPP: u32 = 65_536;
/// Pixels a side of every rendered grid: the images, the oblique views, the heightmap.
const PIXELS: std::ops::RangeInclusive<u32> = 8..=16384;
/// Deepest dense pile, in median coarse sizes (the paper's piles are about 2 deep).
pub use ballast_pile::scene::MAX_DEPTH_LAYERS;

/// Why a config could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Reading or parsing failed (with line and column from the TOML parser).
    #[error("{file}: {message}")]
    Parse {
        /// The config file.
        file: String,
        /// The parser's message, which names the key and the line.
        message: String,
    },
    /// A value is out of range.
    #[error("config: `{key}` = {}: {reason}", compact_numbers(.value))]
    Value {
        /// Dotted key, e.g. `render.spp`.
        key: String,
        /// The value given.
        value: String,
        /// What a valid value looks like.
        reason: String,
    },
    /// A value out of range, with where it is written: `FILE: line N` or a dict's name.
    #[error("{at}: `{key}` = {}: {reason}", compact_numbers(.value))]
    ValueAt {
        /// The file and line, or the dict's name.
        at: String,
        /// Dotted key, e.g. `render.spp`.
        key: String,
        /// The value given.
        value: String,
        /// What a valid value looks like.
        reason: String,
    },
}

impl ConfigError {
    /// A [`ConfigError::Value`] of the config `file` (whose text is `text`, when it has one)
    /// as a [`ConfigError::ValueAt`] naming the file and the key's line; other errors as
    /// they are.
    pub fn located(self, file: &str, text: Option<&str>) -> ConfigError {
        match self {
            ConfigError::Value { key, value, reason } => {
                let at = match text.and_then(|t| line_of(t, &key)) {
                    Some(n) => format!("{file}: line {n}"),
                    None => file.to_string(),
                };
                ConfigError::ValueAt {
                    at,
                    key,
                    value,
                    reason,
                }
            }
            e => e,
        }
    }
}

/// The 1-based line where dotted `key` (`render.spp`, `pile.container_m[1]`) is written in
/// the TOML `text`, if it is: its value's line, or for a section its header's.
pub(crate) fn line_of(text: &str, key: &str) -> Option<usize> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let mut start = None;
    for part in key.split('.') {
        let name = part.split('[').next()?;
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == name)?;
        start = Some(k.span().start);
        match v.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => {
                start = Some(v.span().start);
                break;
            }
        }
    }
    let start = start?;
    Some(text.get(..start)?.matches('\n').count() + 1)
}

/// A config section, read from a table only. serde's derived structs also take a sequence and
/// fill their fields in order, so `render = [96, 2]` set the resolution and the spp without a
/// word; a section given as anything but a table is an error naming it.
fn table<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
    struct Table<T>(std::marker::PhantomData<T>);
    impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Table<T> {
        type Value = T;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a table of keys")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
            T::deserialize(serde::de::value::MapAccessDeserializer::new(map))
        }
    }
    d.deserialize_map(Table(std::marker::PhantomData))
}

/// [`table`] for an optional section (present: a table).
fn some_table<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    table(d).map(Some)
}

/// Every knob of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Dataset seed: every random choice derives from (seed, scene, stage, item).
    pub seed: u64,
    /// Target gradations, in order; each gets `scenes_per_gradation` scenes.
    pub gradations: Vec<GradationSpec>,
    /// Scenes per gradation.
    pub scenes_per_gradation: u32,
    /// The particle library.
    #[serde(deserialize_with = "table")]
    pub library: LibraryConfig,
    /// Physics pile and fines.
    #[serde(deserialize_with = "table")]
    pub pile: PileSection,
    /// Rendering.
    #[serde(deserialize_with = "table")]
    pub render: RenderSection,
    /// Labels.
    #[serde(deserialize_with = "table")]
    pub annotate: AnnotateSection,
    /// Which optional outputs to write.
    #[serde(deserialize_with = "table")]
    pub outputs: OutputsSection,
    /// Looks of stones and fines, per-stone variation, fouling on the surface.
    #[serde(deserialize_with = "table")]
    pub appearance: crate::appearance::AppearanceSection,
    /// Photographic variation of the colour images (all off by default).
    #[serde(deserialize_with = "table")]
    pub photo: crate::photo::PhotoSection,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 1,
            gradations: ["fi7", "fi23", "fi39"]
                .iter()
                .map(|s| GradationSpec::Named(s.to_string()))
                .collect(),
            scenes_per_gradation: 1,
            library: LibraryConfig::default(),
            pile: PileSection::default(),
            render: RenderSection::default(),
            annotate: AnnotateSection::default(),
            outputs: OutputsSection::default(),
            appearance: Default::default(),
            photo: Default::default(),
        }
    }
}

/// Where the particle shapes come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LibraryConfig {
    /// `"builtin"` (procedural, generated at run time) or a library folder.
    pub source: String,
    /// Number of procedural shapes.
    pub count: usize,
    /// Seed of the procedural shapes.
    pub seed: u64,
}

impl Default for LibraryConfig {
    fn default() -> Self {
        LibraryConfig {
            source: "builtin".into(),
            count: ballast_shapes::DEFAULT_COUNT,
            seed: ballast_shapes::BUILTIN_SEED,
        }
    }
}

/// Container layout (docs/paper-fidelity.md: which to pick for what).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LayoutName {
    /// 0.5 m x 0.5 m, count from a target depth (stones touching stones).
    Dense,
    /// The published runner behind Table 2: 0.5 m x 0.5 m, 600-450 coarse and 100-400 small
    /// particles by FI, a base terrain at high FI, a 0.7 m camera, labels by burial in fines.
    Paper,
    /// The paper's text: 1 m x 1 m, 400-600 particles in a sparse layer.
    Sparse,
}

impl LayoutName {
    /// The pile crate's layout.
    pub fn pile_layout(self) -> ballast_pile::Layout {
        match self {
            LayoutName::Dense => ballast_pile::Layout::Dense,
            LayoutName::Paper => ballast_pile::Layout::Paper,
            LayoutName::Sparse => ballast_pile::Layout::Sparse,
        }
    }
}

/// Physics pile and fines settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PileSection {
    /// Layout.
    pub layout: LayoutName,
    /// Paper and sparse layouts: fewest coarse particles (default: the runner's count for the
    /// FI in `paper`, 400 in `sparse`).
    pub count_min: Option<usize>,
    /// Paper and sparse layouts: most coarse particles (default as `count_min`, 600 sparse).
    pub count_max: Option<usize>,
    /// Dense layout: target depth in median coarse sizes.
    pub depth_layers: f64,
    /// Rock density, kg/m^3.
    pub density_kg_m3: f64,
    /// Rock-on-rock friction coefficient (layout default when absent).
    pub friction: Option<f64>,
    /// Restitution (layout default when absent).
    pub restitution: Option<f64>,
    /// Number of gravity tilts while settling (layout default when absent).
    pub shakes: Option<u32>,
    /// Porosity of the fines' bulk volume.
    pub fines_porosity: Option<f64>,
    /// RMS of the fines surface relief, m (layout default when absent: 3 mm).
    pub fines_displacement_rms_m: Option<f64>,
    /// Number of sine modes in the fines surface relief (layout default when absent: 12).
    pub fines_displacement_modes: Option<u32>,
    /// Highest wave number of the relief, waves across the floor (layout default: 8, relief of
    /// 6 cm and longer on 0.5 m; 128 gives millimetre detail like the runner's displacement map).
    pub fines_displacement_max_wave: Option<u32>,
    /// Floor size `[x, y]` in metres (layout default when absent: 0.5 x 0.5 dense and paper, 1 x 1 sparse).
    pub container_m: Option<[f64; 2]>,
}

impl Default for PileSection {
    fn default() -> Self {
        PileSection {
            layout: LayoutName::Dense,
            count_min: None,
            count_max: None,
            depth_layers: 2.0,
            density_kg_m3: 2650.0,
            friction: None,
            restitution: None,
            shakes: None,
            fines_porosity: None,
            fines_displacement_rms_m: None,
            fines_displacement_modes: None,
            fines_displacement_max_wave: None,
            container_m: None,
        }
    }
}

/// Rendering settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// Image width and height, pixels (square top-down view of the container).
    pub resolution: u32,
    /// Samples per pixel; with `noise_threshold`, the most a pixel takes.
    pub spp: u32,
    /// Adaptive sampling: a pixel stops once its estimated relative standard error is below
    /// this (see `ballast_render::Adaptive`); `None` = every pixel takes `spp`. Left out of
    /// the written config when unset, so configs and manifests of fixed-spp datasets stay as
    /// they were (a dataset made before the key existed still resumes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_threshold: Option<f32>,
    /// Adaptive sampling: samples every pixel takes before it may stop (default 16).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_spp: Option<u32>,
    /// Lighting conditions, one image each: `sun`, `sun:EL:AZ`, `overcast`, `shade`,
    /// `uniform`, `hdr:FILE` (parsed by [`LightingName`]; what a name leaves open is drawn
    /// per scene by the recipe).
    pub lightings: Vec<LightingName>,
    /// `pinhole` (default) or `orthographic` (line-scan).
    pub camera: CameraKind,
    /// A camera path: `frames` more images per lighting, taken by the top camera moved along
    /// a straight path (see [`Trajectory`]). Absent by default.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_table"
    )]
    pub trajectory: Option<Trajectory>,
}

impl Default for RenderSection {
    fn default() -> Self {
        RenderSection {
            resolution: 512,
            spp: 16,
            noise_threshold: None,
            min_spp: None,
            lightings: vec![LightingName::Sun { at: None }, LightingName::Overcast],
            camera: CameraKind::Pinhole,
            trajectory: None,
        }
    }
}

impl RenderSection {
    /// `min_spp`, or its default 16.
    pub fn adaptive_min_spp(&self) -> u32 {
        self.min_spp.unwrap_or(DEFAULT_MIN_SPP)
    }
}

/// Label settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnnotateSection {
    /// Fewest visible pixels of an annotated mask.
    pub min_pixels: u64,
    /// Lowest visible fraction (visible / unoccluded pixels) of an annotated mask.
    pub min_visible_fraction: f64,
    /// Lowest share of a mask its largest piece must hold.
    pub min_largest_piece_share: f64,
    /// Target size of the fused point cloud.
    pub pointcloud_points: usize,
    /// Oblique views in the ring fused into the point cloud (plus the top view).
    pub oblique_views: u32,
    /// Resolution of each oblique view, pixels.
    pub oblique_resolution: u32,
    /// Heightmap grid size, cells per side.
    pub heightmap_resolution: u32,
}

impl Default for AnnotateSection {
    fn default() -> Self {
        AnnotateSection {
            min_pixels: 30,
            min_visible_fraction: 0.2,
            min_largest_piece_share: 0.8,
            pointcloud_points: 3_000_000,
            oblique_views: 4,
            oblique_resolution: 384,
            heightmap_resolution: 512,
        }
    }
}

/// Optional outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputsSection {
    /// Write `pointcloud.ply`.
    pub pointcloud: bool,
    /// `world` (a PLY per particle in world coordinates) or `compact` (shape id + pose only).
    pub meshes: String,
    /// Also write linear EXR renders.
    pub rgb_exr: bool,
    /// Also write `normal.exr`.
    pub normal_exr: bool,
    /// Also write a denoised copy of each image, `rgb_<lighting>_denoised.png` (and `.exr` with
    /// `rgb_exr`), by [`ballast_render::denoise`]: opt-in, beside the raw render, never instead
    /// of it. Left out of the written config when off, so earlier datasets still resume.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub denoised: bool,
}

impl Default for OutputsSection {
    fn default() -> Self {
        OutputsSection {
            pointcloud: true,
            meshes: "world".into(),
            rgb_exr: false,
            normal_exr: false,
            denoised: false,
        }
    }
}

impl Config {
    /// The container's floor, `[x, y]` metres: `pile.container_m`, or the layout's own.
    pub fn container_m(&self) -> [f64; 2] {
        self.pile.container_m.unwrap_or_else(|| {
            let c = self.pile.layout.pile_layout().container();
            [c.width, c.depth]
        })
    }

    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Parse {
            file: file.clone(),
            message: e.to_string(),
        })?;
        Self::parse(&text, &file)
    }

    /// Parses and validates config text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Config, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: file.to_string(),
            message: one_line(&e.to_string()),
        })?;
        c.validate().map_err(|e| e.located(file, Some(text)))?;
        Ok(c)
    }

    /// The resolved config as TOML (written into every dataset).
    #[allow(clippy::expect_used)] // writes our own plain struct; reads nothing
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Checks value ranges the types cannot express.
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn bad(key: &str, value: impl std::fmt::Display, reason: &str) -> ConfigError {
            ConfigError::Value {
                key: key.into(),
                value: value.to_string(),
                reason: reason.into(),
            }
        }
        if self.gradations.is_empty() {
            return Err(bad("gradations", "[]", "name at least one gradation"));
        }
        if self.scenes_per_gradation == 0 {
            return Err(bad("scenes_per_gradation", 0, "must be at least 1"));
        }
        let scenes = self.gradations.len() as u64 * self.scenes_per_gradation as u64;
        if scenes > MAX_SCENES {
            return Err(bad(
                "scenes_per_gradation",
                format!(
                    "{} ({} gradations)",
                    self.scenes_per_gradation,
                    self.gradations.len()
                ),
                &format!("at most {MAX_SCENES} scenes in one dataset ({scenes} asked)"),
            ));
        }
        if self.library.source == "builtin" && self.library.count == 0 {
            return Err(bad("library.count", 0, "must be at least 1"));
        }
        if self.library.source == "builtin" && self.library.count > MAX_LIBRARY_SHAPES {
            return Err(bad(
                "library.count",
                self.library.count,
                &format!("at most {MAX_LIBRARY_SHAPES} procedural shapes"),
            ));
        }
        let p = &self.pile;
        let (lo, hi) = (p.count_min.unwrap_or(1), p.count_max.unwrap_or(usize::MAX));
        if lo == 0 || lo > hi {
            return Err(bad(
                "pile.count_min",
                format!("{lo} (count_max {hi})"),
                "need 1 <= count_min <= count_max",
            ));
        }
        if let Some(max) = p.count_max.filter(|&m| m > MAX_PILE_PARTICLES) {
            return Err(bad(
                "pile.count_max",
                max,
                &format!("at most {MAX_PILE_PARTICLES} particles in one pile"),
            ));
        }
        if !ballast_pile::scene::depth_layers_ok(p.depth_layers) {
            return Err(bad(
                "pile.depth_layers",
                p.depth_layers,
                &format!("must be more than 0 and at most {MAX_DEPTH_LAYERS}"),
            ));
        }
        if !ballast_pile::DENSITY_KG_M3.contains(&p.density_kg_m3) {
            return Err(bad(
                "pile.density_kg_m3",
                p.density_kg_m3,
                ballast_pile::DENSITY_LIMIT,
            ));
        }
        if let Some(f) = p.friction.filter(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(bad("pile.friction", f, "must be a finite number >= 0"));
        }
        if let Some(r) = p
            .restitution
            .filter(|r| !(r.is_finite() && (0.0..=1.0).contains(r)))
        {
            return Err(bad("pile.restitution", r, "must be in [0, 1]"));
        }
        if let Some(n) = p
            .fines_porosity
            .filter(|n| !(n.is_finite() && (0.0..1.0).contains(n)))
        {
            return Err(bad("pile.fines_porosity", n, "must be in [0, 1)"));
        }
        if let Some(r) = p
            .fines_displacement_rms_m
            .filter(|r| !(r.is_finite() && (0.0..=0.1).contains(r)))
        {
            return Err(bad(
                "pile.fines_displacement_rms_m",
                r,
                "must be 0 to 0.1 m",
            ));
        }
        if let Some(m) = p.fines_displacement_modes.filter(|&m| m > 100_000) {
            return Err(bad("pile.fines_displacement_modes", m, "at most 100000"));
        }
        if let Some(k) = p
            .fines_displacement_max_wave
            .filter(|k| !(1..=4096).contains(k))
        {
            return Err(bad(
                "pile.fines_displacement_max_wave",
                k,
                "must be 1..4096 waves across the floor",
            ));
        }
        if let Some([x, y]) = p.container_m {
            if !(x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0) {
                return Err(bad(
                    "pile.container_m",
                    format!("[{x}, {y}]"),
                    "both sides must be positive",
                ));
            }
            if x.max(y) > ballast_pile::MAX_CONTAINER_M {
                return Err(bad(
                    "pile.container_m",
                    format!("[{x}, {y}]"),
                    &format!("each side {}", ballast_pile::CONTAINER_LIMIT),
                ));
            }
        }
        let r = &self.render;
        if !PIXELS.contains(&r.resolution) {
            return Err(bad(
                "render.resolution",
                r.resolution,
                "must be 8..16384 pixels",
            ));
        }
        if !(1..=MAX_SPP).contains(&r.spp) {
            return Err(bad(
                "render.spp",
                r.spp,
                &format!("must be 1..{MAX_SPP} samples a pixel"),
            ));
        }
        if let Some(t) = r.noise_threshold {
            if !(t > 0.0 && t.is_finite()) {
                return Err(bad(
                    "render.noise_threshold",
                    t,
                    "must be a positive number",
                ));
            }
            if r.adaptive_min_spp() < 2 {
                return Err(bad(
                    "render.min_spp",
                    r.adaptive_min_spp(),
                    "must be at least 2 (a variance needs two samples)",
                ));
            }
        }
        if r.lightings.is_empty() {
            return Err(bad("render.lightings", "[]", "name at least one lighting"));
        }
        // COCO image ids hold 100 images per scene and view (crate::scene::image_id).
        if r.lightings.len() > MAX_LIGHTINGS {
            return Err(bad(
                "render.lightings",
                format!("{} lightings", r.lightings.len()),
                &format!("at most {MAX_LIGHTINGS}"),
            ));
        }
        if let Some(t) = &r.trajectory {
            t.validate().map_err(|e| {
                bad(
                    &format!("render.trajectory.{}", e.field),
                    &e.value,
                    &e.reason,
                )
            })?;
        }
        let a = &self.annotate;
        if a.oblique_views > ballast_render::job::MAX_RING_VIEWS {
            return Err(bad(
                "annotate.oblique_views",
                a.oblique_views,
                &format!("at most {}", ballast_render::job::MAX_RING_VIEWS),
            ));
        }
        for (key, px) in [
            ("annotate.oblique_resolution", a.oblique_resolution),
            ("annotate.heightmap_resolution", a.heightmap_resolution),
        ] {
            if !PIXELS.contains(&px) {
                return Err(bad(key, px, "must be 8..16384 pixels"));
            }
        }
        if !(0.0..=1.0).contains(&a.min_visible_fraction) {
            return Err(bad(
                "annotate.min_visible_fraction",
                a.min_visible_fraction,
                "must be in 0..1",
            ));
        }
        if !(0.0..=1.0).contains(&a.min_largest_piece_share) {
            return Err(bad(
                "annotate.min_largest_piece_share",
                a.min_largest_piece_share,
                "must be in 0..1",
            ));
        }
        self.appearance.validate()?;
        self.photo.validate()?;
        if !matches!(self.outputs.meshes.as_str(), "world" | "compact") {
            return Err(bad(
                "outputs.meshes",
                format!("\"{}\"", self.outputs.meshes),
                "expected world or compact",
            ));
        }
        Ok(())
    }

    /// Scene ids in plan order: `s00000-fi7`, ...; index i belongs to gradation
    /// i / scenes_per_gradation.
    pub fn scene_ids(&self) -> Vec<String> {
        let mut ids = Vec::new();
        for g in &self.gradations {
            let label = slug(&match g {
                GradationSpec::Named(n) => n.clone(),
                GradationSpec::Table(t) => t.name.clone().unwrap_or_else(|| "custom".into()),
            });
            for _ in 0..self.scenes_per_gradation {
                ids.push(format!("s{:05}-{label}", ids.len()));
            }
        }
        ids
    }
}

/// A gradation name usable in a folder name.
fn slug(s: &str) -> String {
    let stem = Path::new(s)
        .file_stem()
        .map(|x| x.to_string_lossy().into_owned())
        .unwrap_or_default();
    let out: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() {
        "custom".into()
    } else {
        out
    }
}

fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && *l != "|")
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_config_is_the_builtin_small_dataset_and_round_trips() {
        let c = Config::parse("", "empty.toml").unwrap();
        assert_eq!(c, Config::default());
        assert_eq!(c.scene_ids(), ["s00000-fi7", "s00001-fi23", "s00002-fi39"]);
        assert_eq!(Config::parse(&c.to_toml(), "rt.toml").unwrap(), c);
    }

    #[test]
    fn adaptive_sampling_keys_are_checked_and_left_out_when_unset() {
        let c = Config::parse("[render]\nnoise_threshold = 0.1\nmin_spp = 8\n", "a.toml").unwrap();
        assert_eq!(c.render.noise_threshold, Some(0.1));
        assert_eq!(c.render.adaptive_min_spp(), 8);
        assert_eq!(Config::parse(&c.to_toml(), "rt.toml").unwrap(), c);
        // A fixed-spp config writes exactly what it wrote before the keys existed, so its
        // datasets still resume.
        let plain = Config::default().to_toml();
        assert!(
            !plain.contains("noise_threshold") && !plain.contains("min_spp"),
            "{plain}"
        );
        for (text, key, value) in [
            ("noise_threshold = 0.0", "render.noise_threshold", "0"),
            ("noise_threshold = -0.5", "render.noise_threshold", "-0.5"),
            ("noise_threshold = 0.1\nmin_spp = 1", "render.min_spp", "1"),
        ] {
            let e = Config::parse(&format!("[render]\n{text}\n"), "a.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains(value), "{text}: {e}");
        }
    }

    #[test]
    fn a_value_out_of_range_names_the_file_and_its_line() {
        let e = Config::parse("seed = 3\n\n[render]\nresolution = 96\nspp = 0\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "c.toml: line 5: `render.spp` = 0: must be 1..65536 samples a pixel"
        );
        let e = Config::parse("[pile]\ncontainer_m = [0.5,\n  -1]\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("c.toml: line 2: `pile.container_m`"), "{e}");
        // A key checked from two others names the file at least.
        let e = Config::parse("scenes_per_gradation = 0\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("c.toml: line 1: `scenes_per_gradation` = 0"),
            "{e}"
        );
        assert_eq!(line_of("[render]\nspp = 1\n", "render"), Some(1));
        assert_eq!(line_of("[render]\nspp = 1\n", "render.resolution"), None);
    }

    #[test]
    fn a_section_is_a_table_not_an_array_of_its_fields_in_order() {
        for (text, line) in [
            ("render = [96, 2]\n", "line 1"),
            ("seed = 2\npile = []\n", "line 2"),
            ("[render]\ntrajectory = [\"x\"]\n", "line 2"),
        ] {
            let e = Config::parse(text, "c.toml").unwrap_err().to_string();
            assert!(
                e.contains("c.toml") && e.contains(line) && e.contains("expected a table"),
                "{text}: {e}"
            );
        }
        // Tables, inline or not, still read, and an inline table is the same config.
        let a = Config::parse("render = { resolution = 96, spp = 2 }\n", "c.toml").unwrap();
        let b = Config::parse("[render]\nresolution = 96\nspp = 2\n", "c.toml").unwrap();
        assert_eq!(a, b);
        assert_eq!((a.render.resolution, a.render.spp), (96, 2));
        // The error of a key inside a section still names its line.
        let e = Config::parse("[annotate]\n\nmin_pixel = 3\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("min_pixel") && e.contains("line 3"), "{e}");
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key_and_line() {
        let e = Config::parse("seed = 1\n[render]\nspp = 4\nresolutoin = 64\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.toml") && e.contains("resolutoin") && e.contains("line 4"),
            "{e}"
        );
        let e = Config::parse("[render]\nspp = 0\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("render.spp"), "{e}");
        let e = Config::parse("[render]\nlightings = [\"disco\"]\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("disco"), "{e}");
        let e = Config::parse("seed = \"one\"\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("seed") && e.contains("line 1"), "{e}");
        let e = Config::parse("[pile]\ndensity_kg_m3 = -3\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("pile.density_kg_m3") && e.contains("-3"), "{e}");
        // A density whose masses overflow is refused, and a huge value is shown as written,
        // not as 301 digits that bury the message.
        for (text, shown) in [
            (
                "[pile]\ndensity_kg_m3 = 1e300\n",
                "= 1e300: must be 1 to 100000",
            ),
            (
                "[pile]\ncontainer_m = [-1e300, 0.3]\n",
                "= [-1e300, 0.3]: both sides",
            ),
            (
                "[appearance]\nwet = -1e-300\n",
                "`appearance.wet` = -1e-300",
            ),
        ] {
            let e = Config::parse(text, "c.toml").unwrap_err().to_string();
            assert!(e.contains(shown) && e.len() < 200, "{e}");
        }
        for (line, key) in [
            ("fines_porosity = 1.0", "pile.fines_porosity"),
            (
                "fines_displacement_rms_m = -0.001",
                "pile.fines_displacement_rms_m",
            ),
            (
                "fines_displacement_modes = 1000000",
                "pile.fines_displacement_modes",
            ),
            (
                "fines_displacement_max_wave = 0",
                "pile.fines_displacement_max_wave",
            ),
        ] {
            let e = Config::parse(&format!("[pile]\n{line}\n"), "c.toml")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{line}: {e}");
        }
    }

    #[test]
    fn camera_path_lightings_and_camera_kind_round_trip_through_the_written_config() {
        let c = Config::parse(
            "[render]\ncamera = \"orthographic\"\nlightings = [\"sun:40:100\", \"shade\", \"hdr:sky.exr\"]\n[render.trajectory]\nframes = 4\ndirection_deg = 0.0\nlength_m = 0.2\n",
            "p.toml",
        )
        .unwrap();
        assert_eq!(c.render.camera, CameraKind::Orthographic);
        assert_eq!(c.render.trajectory.as_ref().map(|t| t.frames), Some(4));
        assert_eq!(Config::parse(&c.to_toml(), "rt.toml").unwrap(), c);
        // Configs without the new keys write what they wrote before.
        let plain = Config::default().to_toml();
        assert!(!plain.contains("trajectory"), "{plain}");
        assert!(plain.contains("camera = \"pinhole\""), "{plain}");
        assert!(
            plain.contains("lightings = [\"sun\", \"overcast\"]"),
            "{plain}"
        );
        let e = Config::parse("[render]\ncamera = \"fisheye\"\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fisheye") && e.contains("line 2"), "{e}");
        let many = vec!["\"overcast\""; MAX_LIGHTINGS + 1].join(", ");
        let e = Config::parse(&format!("[render]\nlightings = [{many}]\n"), "c.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("render.lightings"), "{e}");
    }

    #[test]
    fn scene_ids_follow_gradations_and_counts() {
        let c = Config::parse(
            "gradations = [\"fi14\", \"arema4a+fi25\", { name = \"Site A\", sieves_mm = [50.8, 9.5], passing = [100, 0] }]\nscenes_per_gradation = 2\n",
            "c.toml",
        )
        .unwrap();
        let ids = c.scene_ids();
        assert_eq!(ids.len(), 6);
        assert_eq!(ids[2], "s00002-arema4a_fi25");
        assert_eq!(ids[5], "s00005-site_a");
    }
}
