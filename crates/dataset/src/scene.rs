//! One scene, end to end: recipe, pile, render, labels, files. Everything is written into the
//! scene's partial folder; the driver renames it into place when this returns `Ok`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use ballast_annotate::masks::{
    id_pixel_counts, instance_masks, unburied_fraction, visible_fraction, DropCounts, InstanceMask,
    LabelRule, MaskFilter,
};
use ballast_annotate::pointcloud::{fuse, write_ply, Keep, ViewPasses};
use ballast_annotate::silhouette::silhouette;
use ballast_annotate::{exr_io, heightmap, overlay};
use ballast_coco::{Annotation, Image, Segmentation};
use ballast_grading::{Gradation, SIEVES};
use ballast_mesh::{vec3, TriMesh};
use ballast_pile::{build_scene, Particle, PileError, SceneSpec};
use ballast_render::camera::{Camera, ViewRole};
use ballast_render::light::LightSetup;
use ballast_render::passes::{render_passes, Passes};
use ballast_render::render::{render_setups_with, Progress};
use ballast_render::{output, PreparedScene, RenderSettings, RenderStats};
use ballast_shapes::morphology::feret_box;
use ballast_shapes::Library;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::config::{Config, LayoutName};
use crate::document::{Cameras, LibraryRecord, RenderRecord, SceneDocument, Timings};
use crate::recipe::SceneRecipe;
use crate::render_scene;
use crate::views::{scene_views, SceneViews, View};

/// What the manifest keeps of one scene (also stored in its `scene.json` as `summary`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneSummary {
    /// Scene id.
    pub id: String,
    /// Plan index.
    pub index: u64,
    /// Target gradation name.
    pub gradation: String,
    /// Target Selig FI.
    pub target_fi: f64,
    /// Target 3/8 in. FI (the paper's naming).
    pub target_fi_9_5: f64,
    /// Realised Selig FI of placed particles plus fines.
    pub realised_fi: f64,
    /// Realised 3/8 in. FI.
    pub realised_fi_9_5: f64,
    /// Largest |realised - target| percent passing over the sieves.
    pub psd_max_deviation: f64,
    /// Coarse particles placed.
    pub particles: usize,
    /// Small particles labelled like the coarse ones (the `paper` layout; 0 elsewhere).
    #[serde(default)]
    pub labelled_small: usize,
    /// 3D instances: labelled particles with some part above the fines surface (in the dense
    /// and sparse layouts, the coarse particles placed, as before).
    #[serde(default)]
    pub instances_3d: usize,
    /// Which rule kept or dropped the 2D masks.
    #[serde(default = "default_rule")]
    pub label_rule: LabelRule,
    /// Top-view images (one per lighting).
    pub images: usize,
    /// Annotated 2D instances over the top-view images.
    pub instances_2d: usize,
    /// Camera-path frame images (frames x lightings; 0 without a path).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub frame_images: usize,
    /// Annotated 2D instances over the frame images.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub frame_instances_2d: usize,
    /// Masks dropped per top-view image, by reason (every lighting of the top view drops the
    /// same masks).
    pub dropped: DropCounts,
    /// Masks dropped over all annotated images (top view and frames, every lighting), by
    /// reason: the count beside `instances_2d + frame_instances_2d`. Absent in scenes made
    /// before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped_all_images: Option<DropCounts>,
    /// Points in the fused cloud (0 when not written).
    pub points_3d: usize,
}

impl SceneSummary {
    /// [`SceneSummary::instances_3d`], or the coarse count for summaries written before it.
    pub fn instances_3d_or_placed(&self) -> usize {
        if self.instances_3d > 0 {
            self.instances_3d
        } else {
            self.particles
        }
    }
}

/// A scene's COCO fragment, merged by finalize (written once per scene, never rewritten).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CocoFragment {
    /// One image per lighting.
    pub images: Vec<Image>,
    /// Annotations of every image.
    pub annotations: Vec<Annotation>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn default_rule() -> LabelRule {
    LabelRule::Silhouette
}

pub use crate::views::{PAPER_CAMERA_HALF_TAN, PAPER_CAMERA_HEIGHT_M};

/// Stable COCO image id of lighting `l` of scene `index`.
pub fn image_id(index: u64, l: usize) -> u64 {
    index * 100 + l as u64 + 1
}

/// First COCO image id of camera-path frames: above every top-view id
/// ([`image_id`] of the last of [`crate::config::MAX_SCENES`] scenes is at most 10^8).
pub const FRAME_IMAGE_ID_BASE: u64 = 1_000_000_000;

/// Stable COCO image id of lighting `l` of camera-path frame `frame` of scene `index`. With
/// at most [`ballast_render::camera::MAX_FRAMES`] frames and
/// [`crate::config::MAX_LIGHTINGS`] lightings the ids of two scenes never meet, and the
/// annotation ids stay below 2^53 (exact in JavaScript and in JSON readers using doubles).
pub fn frame_image_id(index: u64, frame: u32, l: usize) -> u64 {
    FRAME_IMAGE_ID_BASE + index * 10_000 + frame as u64 * 100 + l as u64 + 1
}

/// Stable COCO annotation id: unique over the dataset, identical across runs and shards.
pub fn annotation_id(image_id: u64, particle: u32) -> u64 {
    image_id * 100_000 + particle as u64
}

fn werr(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", path.display())
}

fn write_json(path: &Path, v: &impl Serialize) -> Result<(), String> {
    let mut s = serde_json::to_string_pretty(v).map_err(|e| werr(path, e))?;
    s.push('\n');
    std::fs::write(path, s).map_err(|e| werr(path, e))
}

/// Everything a scene's render needs, before any pixel is traced: the recipe, the settled pile,
/// the renderer's scene, every camera, the lightings (named as their images will be) and the
/// render settings. [`generate_scene`] renders exactly this; benchmarks and `ballast-synth
/// render` use it to trace the very scenes that `generate` makes.
pub struct ScenePlan {
    /// The scene's sampled recipe (looks, lightings, seeds).
    pub recipe: SceneRecipe,
    /// What the pile was built from (besides the library).
    pub spec: SceneSpec,
    /// The settled pile with its sampled and realised gradations.
    pub scene: ballast_pile::Scene,
    /// The renderer's input built from the pile.
    pub render: ballast_render::RenderScene,
    /// Every camera of the scene: the top view of the dataset images, the oblique ring, the
    /// camera-path frames and the heightmap's.
    pub views: SceneViews,
    /// One light setup per image, with unique names (rgb_<name>.png).
    pub setups: Vec<LightSetup>,
    /// Samples per pixel and the top view's render seed.
    pub settings: RenderSettings,
    /// Wall seconds spent on the pile stage.
    pub pile_seconds: f64,
}

impl ScenePlan {
    /// The top-down camera of the dataset images.
    pub fn top(&self) -> &Camera {
        &self.views.top.camera
    }
}

/// Plan: the pile's specification for scene `index` from the config and the layout's
/// defaults (counts, container, physics and fines overrides).
fn pile_spec(config: &Config, gradation: &Gradation, index: u64) -> SceneSpec {
    let layout = config.pile.layout.pile_layout();
    let mut spec = SceneSpec::new(gradation.clone(), layout, config.seed);
    spec.scene = index;
    let d = spec.count;
    spec.count = match (config.pile.count_min, config.pile.count_max) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => (a, d.1.max(a)),
        (None, Some(b)) => (d.0.min(b), b),
        (None, None) => d,
    };
    spec.depth_layers = config.pile.depth_layers;
    spec.config.density = config.pile.density_kg_m3;
    if let Some(f) = config.pile.friction {
        spec.config.friction = f;
    }
    if let Some(r) = config.pile.restitution {
        spec.config.restitution = r;
    }
    if let Some(n) = config.pile.shakes {
        spec.config.shake.count = n;
    }
    if let Some([x, y]) = config.pile.container_m {
        spec.config.container.width = x;
        spec.config.container.depth = y;
        if layout == ballast_pile::Layout::Paper {
            // The runner's terrain scales with the floor.
            spec.config.terrain_height =
                ballast_pile::PaperRun::for_gradation(gradation, x).terrain_height;
        }
    }
    if let Some(n) = config.pile.fines_porosity {
        spec.config.fines.porosity = n;
    }
    let f = &mut spec.config.fines;
    f.displacement_rms = config
        .pile
        .fines_displacement_rms_m
        .unwrap_or(f.displacement_rms);
    f.displacement_modes = config
        .pile
        .fines_displacement_modes
        .unwrap_or(f.displacement_modes);
    f.displacement_max_wave = config
        .pile
        .fines_displacement_max_wave
        .unwrap_or(f.displacement_max_wave);
    spec
}

/// Checks what the pile of any scene of `gradation` would refuse (settings, a coarse part),
/// without building one.
pub(crate) fn check_pile(config: &Config, gradation: &Gradation) -> Result<(), PileError> {
    pile_spec(config, gradation, 0).validate().map(|_| ())
}

/// Samples the recipe and the pile's specification (plan), builds and settles the pile
/// (pile) and prepares the render of scene `index`: its renderer input, every camera, the
/// lightings and the settings.
pub fn plan_scene(
    config: &Config,
    lib: &Library,
    gradation: &Gradation,
    index: u64,
    id: &str,
) -> Result<ScenePlan, String> {
    let t0 = Instant::now();
    let recipe = SceneRecipe::sample(config, index, id, gradation.clone())?;
    let spec = pile_spec(config, gradation, index);
    let scene = build_scene(lib, &spec).map_err(|e| format!("pile: {e}"))?;
    let pile_seconds = t0.elapsed().as_secs_f64();
    let label_small = config.pile.layout == LayoutName::Paper;
    let rs = render_scene::build(&scene.pile, lib, &recipe, label_small);
    let views = scene_views(config, &rs.container);
    let setups = LightSetup::build_all(&recipe.lightings).map_err(|e| format!("lighting: {e}"))?;
    let settings = RenderSettings {
        spp: config.render.spp,
        seed: views.top.seed(recipe.render_seed),
        adaptive: config
            .render
            .noise_threshold
            .map(|threshold| ballast_render::Adaptive {
                threshold,
                min_spp: config.render.adaptive_min_spp(),
            }),
        ..RenderSettings::default()
    };
    Ok(ScenePlan {
        recipe,
        spec,
        scene,
        render: rs,
        views,
        setups,
        settings,
        pile_seconds,
    })
}

/// One rendered view as the later stages read it (its files are already written).
struct RenderedView {
    view: View,
    /// Exact instance id, depth and normal passes.
    passes: Passes,
    /// The first lighting's image, 8-bit sRGB, row-major RGB (overlay, point-cloud colours).
    rgb: Vec<u8>,
    /// Render counters.
    stats: RenderStats,
}

/// What the render stage hands on: every view's passes (films are dropped once written, so a
/// long camera path holds passes only), the image names and the backend that traced them.
struct Renders {
    top: RenderedView,
    /// The camera-path frames, in path order.
    frames: Vec<RenderedView>,
    /// The oblique ring (empty without a point cloud).
    ring: Vec<RenderedView>,
    /// The heightmap camera's passes (depth only is read).
    heightmap: Passes,
    /// Image names, one per lighting (`rgb_<name>.png`).
    lightings: Vec<String>,
    /// The ray-tracing backend (backends round differently).
    accel: &'static str,
    /// The GPU adapter and driver, when a GPU traced the images.
    device: Option<ballast_render::DeviceInfo>,
    seconds: f64,
}

/// Renders `view` under `setups` with its own sampler stream and writes what the view
/// writes, with its file suffix: images, passes and camera for annotated views, the camera
/// alone for ring views (they feed the point cloud only).
fn render_view(
    prepared: &PreparedScene,
    view: &View,
    setups: &[LightSetup],
    settings: &RenderSettings,
    (plan, config, dir): (&ScenePlan, &Config, &Path),
    progress: Progress<'_>,
) -> Result<RenderedView, String> {
    let annotated = matches!(view.role, ViewRole::Top | ViewRole::Frame(_));
    let denoised = annotated && config.outputs.denoised;
    let mut out = render_setups_with(
        prepared,
        &view.camera,
        setups,
        &RenderSettings {
            seed: view.seed(plan.recipe.render_seed),
            guides: denoised,
            ..settings.clone()
        },
        progress,
    )
    .map_err(|e| format!("render: {e}"))?;
    let suffix = view.role.suffix();
    match view.role {
        ViewRole::Top | ViewRole::Frame(_) => {
            let photos: Vec<_> = crate::photo::photos_of(&plan.recipe, out.images.len())
                .iter()
                .map(|p| p.for_view(view.role))
                .collect();
            output::write_all_photo(
                &out,
                &view.camera,
                dir,
                &suffix,
                config.outputs.rgb_exr,
                &photos,
            )
            .map_err(|e| e.to_string())?;
            if denoised {
                output::write_denoised(
                    &mut out,
                    &view.camera,
                    dir,
                    &suffix,
                    config.outputs.rgb_exr,
                    &photos,
                )
                .map_err(|e| format!("outputs.denoised: {e}"))?;
            }
            if !config.outputs.normal_exr {
                let _ = std::fs::remove_file(dir.join(format!("normal{suffix}.exr")));
            }
        }
        ViewRole::Ring(_) => {
            output::write_camera_json(&dir.join(format!("camera{suffix}.json")), &view.camera)
                .map_err(|e| e.to_string())?
        }
    }
    Ok(RenderedView {
        view: view.clone(),
        rgb: output::film_to_srgb8(&out.images[0].1, 0.0).into_raw(),
        passes: out.passes,
        stats: out.stats,
    })
}

/// Render views: the top view and every camera-path frame under every lighting, the
/// oblique ring under the first lighting at low spp, and the heightmap's passes.
fn render_views(
    plan: &ScenePlan,
    config: &Config,
    dir: &Path,
    progress: Progress<'_>,
) -> Result<Renders, String> {
    let t = Instant::now();
    let prepared = PreparedScene::build(&plan.render).map_err(|e| format!("render: {e}"))?;
    let all = &plan.setups[..];
    let ring_settings = RenderSettings {
        spp: config.render.spp.clamp(1, 4),
        ..plan.settings.clone()
    };
    // A view's share of the render: its pixels times its samples and lightings, which is
    // roughly its rays (the lightings share each path but add their shadow rays).
    let weight = |v: &View, spp: u32, lightings: usize| {
        v.camera.width as f64 * v.camera.height as f64 * spp as f64 * lightings as f64
    };
    let (full, ring_spp) = (plan.settings.spp, ring_settings.spp);
    let total = weight(&plan.views.top, full, all.len())
        + plan
            .views
            .frames
            .iter()
            .map(|v| weight(v, full, all.len()))
            .sum::<f64>()
        + plan
            .views
            .ring
            .iter()
            .map(|v| weight(v, ring_spp, 1))
            .sum::<f64>();
    let before = std::cell::Cell::new(0.0);
    let render_one = |v: &View, setups: &[LightSetup], settings: &RenderSettings| {
        let share = weight(v, settings.spp, setups.len()) / total;
        let start = before.get();
        let shown = |f: f64| progress(start + f * share);
        let r = render_view(&prepared, v, setups, settings, (plan, config, dir), &shown);
        before.set(start + share);
        r
    };
    let top = render_one(&plan.views.top, all, &plan.settings)?;
    let frames = plan
        .views
        .frames
        .iter()
        .map(|v| render_one(v, all, &plan.settings))
        .collect::<Result<Vec<_>, _>>()?;
    let ring = plan
        .views
        .ring
        .iter()
        .map(|v| render_one(v, &all[..1], &ring_settings))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Renders {
        lightings: plan.setups.iter().map(|s| s.name.clone()).collect(),
        heightmap: render_passes(&prepared, &plan.views.heightmap),
        accel: prepared.backend().name(),
        device: prepared.device(),
        top,
        frames,
        ring,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// Which particles carry labels in a scene and how each view's masks are judged.
struct Labelling<'a> {
    rule: LabelRule,
    /// The labelled particles by id.
    by_id: BTreeMap<u32, &'a Particle>,
    /// World meshes of the coarse particles, in id order (silhouettes).
    world: Vec<TriMesh>,
    /// The scene without its fines surface (the burial rule's second label render).
    bare: Option<PreparedScene>,
    filter: MaskFilter,
}

/// The kept masks of one view (with their particle and visible fraction) and what was dropped.
struct ViewLabels<'a> {
    kept: Vec<(InstanceMask, &'a Particle, f64)>,
    dropped: DropCounts,
}

impl<'a> Labelling<'a> {
    fn new(config: &Config, plan: &'a ScenePlan, lib: &Library) -> Result<Self, String> {
        let pile = &plan.scene.pile;
        let rule = if config.pile.layout == LayoutName::Paper {
            LabelRule::FinesBurial
        } else {
            LabelRule::Silhouette
        };
        let labelled: Vec<&Particle> = match rule {
            LabelRule::FinesBurial => pile.particles.iter().chain(&pile.small).collect(),
            LabelRule::Silhouette => pile.particles.iter().collect(),
        };
        let bare = match rule {
            LabelRule::FinesBurial => {
                let bare = render_scene::without_fines(&plan.render, &pile.fines);
                Some(PreparedScene::build(&bare).map_err(|e| format!("render: {e}"))?)
            }
            LabelRule::Silhouette => None,
        };
        Ok(Labelling {
            rule,
            by_id: labelled.iter().map(|p| (p.id, *p)).collect(),
            world: pile.particles.iter().map(|p| p.world_mesh(lib)).collect(),
            bare,
            filter: MaskFilter {
                min_pixels: config.annotate.min_pixels,
                min_visible_fraction: config.annotate.min_visible_fraction,
                min_largest_piece_share: config.annotate.min_largest_piece_share,
            },
        })
    }

    /// The masks of the id pass `passes` seen from `camera`, judged by the scene's rule.
    fn annotate(&self, camera: &Camera, passes: &Passes) -> Result<ViewLabels<'a>, String> {
        let masks = instance_masks(&passes.instance, passes.width, passes.height)
            .map_err(|e| e.to_string())?;
        let without_fines = match &self.bare {
            Some(bare) => id_pixel_counts(&render_passes(bare, camera).instance),
            None => BTreeMap::new(),
        };
        let mut dropped = DropCounts::default();
        let mut kept = Vec::new();
        for m in masks {
            let Some(p) = self.by_id.get(&m.id).copied() else {
                return Err(format!(
                    "id pass holds particle {} that the pile does not have",
                    m.id
                ));
            };
            let (verdict, vf) = match self.rule {
                LabelRule::FinesBurial => {
                    let bare = without_fines.get(&m.id).copied().unwrap_or(0);
                    (
                        self.filter.judge_burial(&m, bare),
                        unburied_fraction(m.pixels, bare),
                    )
                }
                LabelRule::Silhouette => {
                    let wm = &self.world[(p.id - 1) as usize];
                    let sil = silhouette(camera, &wm.vertices, &wm.triangles).pixels();
                    (self.filter.judge(&m, sil), visible_fraction(m.pixels, sil))
                }
            };
            match verdict {
                Some(r) => dropped.add(r),
                None => kept.push((m, p, vf)),
            }
        }
        Ok(ViewLabels { kept, dropped })
    }
}

/// The COCO images (one per lighting) of an annotated view and their annotations.
fn coco_entries(
    recipe: &SceneRecipe,
    view: &View,
    lightings: &[String],
    labels: &ViewLabels,
) -> (Vec<Image>, Vec<Annotation>) {
    let (index, id) = (recipe.index, recipe.id.as_str());
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    let suffix = view.role.suffix();
    for (l, name) in lightings.iter().enumerate() {
        let mut extra = serde_json::Map::new();
        extra.insert("scene".into(), json!(id));
        extra.insert("lighting".into(), json!(name));
        extra.insert("gradation".into(), json!(recipe.gradation.name));
        let iid = match view.role {
            ViewRole::Frame(k) => {
                extra.insert("frame".into(), json!(k));
                frame_image_id(index, k, l)
            }
            ViewRole::Top | ViewRole::Ring(_) => image_id(index, l),
        };
        images.push(Image {
            id: iid,
            // Relative to the dataset folder, the image root of `coco/annotations.json`
            // (ballast_coco::paths::image_root): no `..` for tools that refuse it.
            file_name: format!("scenes/{id}/rgb_{name}{suffix}.png"),
            width: view.camera.width,
            height: view.camera.height,
            extra,
        });
        for (m, p, vf) in &labels.kept {
            let mut extra = serde_json::Map::new();
            extra.insert("particle_id".into(), json!(p.id));
            extra.insert("scene".into(), json!(id));
            extra.insert("size_mm".into(), json!(p.size * 1e3));
            extra.insert("visible_fraction".into(), json!(vf));
            annotations.push(Annotation {
                id: annotation_id(iid, p.id),
                image_id: iid,
                category_id: 1,
                segmentation: Some(Segmentation::from_rle(&m.rle)),
                area: Some(m.pixels as f64),
                bbox: Some(m.bbox()),
                iscrowd: 0,
                score: None,
                extra,
            });
        }
    }
    (images, annotations)
}

/// What the annotate stage hands on: the scene's COCO fragment and its counts.
struct Annotations {
    coco: CocoFragment,
    rule: LabelRule,
    /// Small particles labelled like the coarse ones.
    labelled_small: usize,
    /// Labelled particles with some part above the fines (see [`SceneSummary::instances_3d`]).
    instances_3d: usize,
    /// Top-view images and their annotations.
    images: usize,
    instances_2d: usize,
    /// Frame images and their annotations.
    frame_images: usize,
    frame_instances_2d: usize,
    /// Masks the top view dropped, by reason.
    dropped: DropCounts,
    /// Masks dropped over every annotated image.
    dropped_all: DropCounts,
    /// Ids of the particles the top view's images annotate (the overlay outlines these).
    top_kept: std::collections::BTreeSet<u32>,
    seconds: f64,
}

/// Annotate: masks of every annotated view (the top view, then the frames), judged by the
/// layout's label rule from that view's camera, as COCO images and annotations.
fn annotate(
    plan: &ScenePlan,
    renders: &Renders,
    config: &Config,
    lib: &Library,
) -> Result<Annotations, String> {
    let t = Instant::now();
    let pile = &plan.scene.pile;
    let labelling = Labelling::new(config, plan, lib)?;
    let mut coco = CocoFragment {
        images: Vec::new(),
        annotations: Vec::new(),
    };
    let (mut images, mut instances_2d, mut frame_images, mut frame_instances_2d) = (0, 0, 0, 0);
    let mut dropped = DropCounts::default();
    let mut dropped_all = DropCounts::default();
    let mut top_kept = std::collections::BTreeSet::new();
    for r in std::iter::once(&renders.top).chain(&renders.frames) {
        let labels = labelling.annotate(&r.view.camera, &r.passes)?;
        let (i, a) = coco_entries(&plan.recipe, &r.view, &renders.lightings, &labels);
        dropped_all.add_times(&labels.dropped, i.len() as u64);
        match r.view.role {
            ViewRole::Frame(_) => {
                frame_images += i.len();
                frame_instances_2d += a.len();
            }
            ViewRole::Top | ViewRole::Ring(_) => {
                images += i.len();
                instances_2d += a.len();
                dropped = labels.dropped;
                top_kept = labels.kept.iter().map(|(m, _, _)| m.id).collect();
            }
        }
        coco.images.extend(i);
        coco.annotations.extend(a);
    }
    let (labelled_small, instances_3d) = match labelling.rule {
        LabelRule::FinesBurial => (
            pile.small.len(),
            labelling
                .by_id
                .values()
                .filter(|p| {
                    let m = &lib.shapes[p.shape as usize].mesh;
                    m.vertices.iter().any(|&v| {
                        let w = p.to_world(v);
                        w[2] > pile.fines.surface_at(w[0], w[1])
                    })
                })
                .count(),
        ),
        LabelRule::Silhouette => (0, pile.particles.len()),
    };
    Ok(Annotations {
        coco,
        rule: labelling.rule,
        labelled_small,
        instances_3d,
        images,
        instances_2d,
        frame_images,
        frame_instances_2d,
        dropped,
        dropped_all,
        top_kept,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// What [`generate_scene`] tells its caller as it goes, for progress display. A closure
/// taking the stage's name is one that ignores the render's share.
pub trait SceneProgress: Sync {
    /// A stage starts: "pile", "render", "masks", ...
    fn stage(&self, name: &str);
    /// The render stage has done the share `done` (0 to 1) of its tracing, over all its views
    /// (each weighed by its pixels, samples and lightings); increasing, from any thread.
    fn rendered(&self, _done: f64) {}
}

impl<F: Fn(&str) + Sync> SceneProgress for F {
    fn stage(&self, name: &str) {
        self(name)
    }
}

/// Generates scene `index` (`id`) into `dir`, telling `progress` each stage as it starts and
/// how far the render has got: plan and pile, render views, annotate, export.
pub fn generate_scene(
    config: &Config,
    lib: &Library,
    gradation: &Gradation,
    index: u64,
    id: &str,
    dir: &Path,
    progress: &dyn SceneProgress,
) -> Result<SceneSummary, String> {
    let t0 = Instant::now();
    progress.stage("pile");
    let plan = plan_scene(config, lib, gradation, index, id)?;
    progress.stage(crate::generate::RENDER_STAGE);
    let renders = render_views(&plan, config, dir, &|f| progress.rendered(f))?;
    progress.stage("masks");
    let labels = annotate(&plan, &renders, config, lib)?;
    export(
        &plan,
        &renders,
        &labels,
        config,
        lib,
        dir,
        &|s| progress.stage(s),
        t0,
    )
}

/// Export: every file of the scene folder but the renders (written by their views): COCO
/// fragment, overlay, heightmap, point cloud, boxes, meshes, tables, grains and scene.json.
#[allow(clippy::too_many_arguments)]
fn export(
    plan: &ScenePlan,
    renders: &Renders,
    labels: &Annotations,
    config: &Config,
    lib: &Library,
    dir: &Path,
    stage: &dyn Fn(&str),
    t0: Instant,
) -> Result<SceneSummary, String> {
    let (recipe, scene) = (&plan.recipe, &plan.scene);
    let pile = &scene.pile;
    let top = &renders.top;
    let t2 = Instant::now();
    write_json(&dir.join("coco.json"), &labels.coco)?;
    // The preview shows what the COCO file labels: dropped masks get no outline.
    let annotated: Vec<u32> = top
        .passes
        .instance
        .iter()
        .map(|&id| if labels.top_kept.contains(&id) { id } else { 0 })
        .collect();
    overlay::write_overlay(
        &dir.join("overlay.png"),
        &top.rgb,
        &annotated,
        top.view.camera.width,
        top.view.camera.height,
    )
    .map_err(|e| e.to_string())?;
    let t_masks = labels.seconds + t2.elapsed().as_secs_f64();

    // Heightmap from the orthographic top-down pass.
    stage("heightmap and point cloud");
    let t3 = Instant::now();
    let hcam = &plan.views.heightmap;
    let hres = hcam.width;
    let heights = heightmap::from_top_down_depth(hcam, &renders.heightmap.depth)
        .map_err(|e| e.to_string())?;
    exr_io::write_f32(&dir.join("heightmap.exr"), "Y", hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    heightmap::write_preview(&dir.join("heightmap.png"), hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    output::write_camera_json(&dir.join("heightmap_camera.json"), hcam)
        .map_err(|e| e.to_string())?;

    // Fused point cloud: the top view and the oblique ring.
    let mut points_3d = 0;
    if config.outputs.pointcloud {
        let fused: Vec<ViewPasses> = std::iter::once(top)
            .chain(&renders.ring)
            .map(|r| ViewPasses {
                camera: &r.view.camera,
                depth: &r.passes.depth,
                ids: &r.passes.instance,
                normals: &r.passes.normal,
                rgb: &r.rgb,
            })
            .collect();
        // The sample only: the container's footprint, not the floor the ring sees beyond it,
        // and nothing the ring sees under the fines through the sample's open side.
        let size = plan.render.container.size;
        let fines = plan.render.fines.as_ref();
        let surface = |x: f64, y: f64| fines.and_then(|f| f.height_at(x, y));
        let cloud = fuse(
            &fused,
            config.annotate.pointcloud_points,
            recipe.render_seed,
            Keep {
                footprint: Some([size[0] / 2.0, size[1] / 2.0]),
                surface: Some(&surface),
            },
        )
        .map_err(|e| e.to_string())?;
        points_3d = cloud.len();
        write_ply(&dir.join("pointcloud.ply"), &cloud).map_err(|e| e.to_string())?;
    }
    let t_labels = t3.elapsed().as_secs_f64();

    // Geometry labels: boxes, meshes, tables.
    stage("boxes, meshes, tables");
    let t4 = Instant::now();
    // The particles the 2D labels are of get the 3D labels: the paper layout labels its
    // small particles too (`Labelling::new`).
    let labelled: Vec<&Particle> = if config.pile.layout == LayoutName::Paper {
        pile.particles.iter().chain(&pile.small).collect()
    } else {
        pile.particles.iter().collect()
    };
    write_json(&dir.join("boxes3d.json"), &boxes_3d(&labelled, lib)?)?;
    let mdir = dir.join("meshes");
    std::fs::create_dir_all(&mdir).map_err(|e| werr(&mdir, e))?;
    if config.outputs.meshes == "world" {
        for p in &labelled {
            let path = mdir.join(format!("particle_{:05}.ply", p.id));
            ballast_mesh::write_new(&path, &p.world_mesh(lib), Some(ballast_core::Unit::M))
                .map_err(|e| e.to_string())?;
        }
    } else {
        // Compact: each library shape a particle uses, once, in its d_eq = 1 frame; a
        // particle's world mesh is its pose in scene.json applied to it
        // (rotation * (scale * v) + translation, as `Particle::to_world`).
        let used: std::collections::BTreeSet<u32> = labelled.iter().map(|p| p.shape).collect();
        for s in used {
            let path = mdir.join(format!("shape_{s:05}.ply"));
            ballast_mesh::write_new(&path, &lib.shapes[s as usize].mesh, None)
                .map_err(|e| e.to_string())?;
        }
    }
    write_psd_csv(&dir.join("psd.csv"), &scene.target, &scene.realised)?;
    write_morphology_csv(&dir.join("morphology.csv"), &labelled, lib)?;
    let grains_path = dir.join("grains.bin");
    let f = std::fs::File::create(&grains_path).map_err(|e| werr(&grains_path, e))?;
    pile.grains
        .write(std::io::BufWriter::new(f))
        .map_err(|e| werr(&grains_path, e))?;
    let t_export = t4.elapsed().as_secs_f64();

    let summary = SceneSummary {
        id: recipe.id.clone(),
        index: recipe.index,
        gradation: recipe.gradation.name.clone(),
        target_fi: scene.target_indices.fi,
        target_fi_9_5: scene.target_indices.fi_9_5,
        realised_fi: scene.realised_indices.fi,
        realised_fi_9_5: scene.realised_indices.fi_9_5,
        psd_max_deviation: scene.psd_max_deviation.1,
        particles: pile.particles.len(),
        labelled_small: labels.labelled_small,
        instances_3d: labels.instances_3d,
        label_rule: labels.rule,
        images: labels.images,
        instances_2d: labels.instances_2d,
        frame_images: labels.frame_images,
        frame_instances_2d: labels.frame_instances_2d,
        dropped: labels.dropped,
        dropped_all_images: Some(labels.dropped_all),
        points_3d,
    };
    // scene.json: the recipe and everything the stages made of it.
    let library = LibraryRecord {
        source: config.library.source.clone(),
        shapes: lib.shapes.len(),
        seed: (config.library.source == "builtin").then_some(config.library.seed),
    };
    let mut doc = SceneDocument::of_pile(&plan.spec, scene, lib, library, None)?;
    doc.summary = Some(summary.clone());
    doc.recipe = Some(recipe.clone());
    doc.cameras = Some(Cameras {
        top: top.view.camera.clone(),
        heightmap: hcam.clone(),
        frames: renders
            .frames
            .iter()
            .map(|r| r.view.camera.clone())
            .collect(),
    });
    doc.render = Some(RenderRecord {
        accel: renders.accel.to_string(),
        // A GPU's bytes are reproducible only on the same adapter and driver: record them.
        device: renders.device.clone(),
    });
    doc.timings = Timings {
        pile_s: Some(plan.pile_seconds),
        render_s: Some(renders.seconds),
        masks_s: Some(t_masks),
        heightmap_pointcloud_s: Some(t_labels),
        export_s: Some(t_export),
        total_s: Some(t0.elapsed().as_secs_f64()),
        pile_detail: Some(pile.timings),
        render_stats: Some(top.stats),
        library_s: None,
    };
    doc.write(&dir.join("scene.json"))?;
    Ok(summary)
}

/// The oriented 3D box of every coarse particle (`boxes3d.json`).
fn boxes_3d(particles: &[&Particle], lib: &Library) -> Result<Value, String> {
    // Each shape's box in its own frame, from the render mesh's full convex hull (the
    // morphology's a, b, c come from it), not the simplified collision hull, which is built
    // within a tolerance and need not hold the mesh.
    type Frame = (ballast_shapes::morphology::FeretBox, [f64; 3], [f64; 3]);
    let mut frames: BTreeMap<u32, Frame> = BTreeMap::new();
    let mut boxes = Vec::new();
    for p in particles {
        let (fb, lo, hi) = match frames.entry(p.shape) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let shape = &lib.shapes[p.shape as usize];
                let full = ballast_shapes::hull::convex_hull(&shape.mesh.vertices)
                    .map_err(|e| format!("boxes3d: shape {}: {e}", shape.name))?;
                let fb = feret_box(&full);
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for v in &shape.mesh.vertices {
                    for k in 0..3 {
                        let d = fb.axes[k][0] * v[0] + fb.axes[k][1] * v[1] + fb.axes[k][2] * v[2];
                        lo[k] = lo[k].min(d);
                        hi[k] = hi[k].max(d);
                    }
                }
                e.insert((fb, lo, hi))
            }
        };
        let (fb, lo, hi) = (&*fb, &*lo, &*hi);
        let centre_local: [f64; 3] = (0..3).fold([0.0; 3], |acc, k| {
            let m = 0.5 * (lo[k] + hi[k]);
            [
                acc[0] + m * fb.axes[k][0],
                acc[1] + m * fb.axes[k][1],
                acc[2] + m * fb.axes[k][2],
            ]
        });
        let centre = p.to_world(centre_local);
        let origin = p.to_world([0.0; 3]);
        let mut axes: Vec<[f64; 3]> = fb
            .axes
            .iter()
            .map(|a| {
                let w = p.to_world(*a);
                let d = [w[0] - origin[0], w[1] - origin[1], w[2] - origin[2]];
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                [d[0] / n, d[1] / n, d[2] / n]
            })
            .collect();
        // The principal axes' signs are arbitrary, so a tenth of the frames came out
        // left-handed, which rotation libraries (scipy's from_matrix, quaternion and yaw
        // conversions) refuse. The box is symmetric: turning the third axis round changes
        // nothing else.
        if vec3::dot(vec3::cross(axes[0], axes[1]), axes[2]) < 0.0 {
            axes[2] = axes[2].map(|v| -v);
        }
        let size: Vec<f64> = (0..3).map(|k| (hi[k] - lo[k]) * p.scale).collect();
        boxes.push(json!({"particle_id": p.id, "center": centre, "axes": axes, "size": size}));
    }
    Ok(
        json!({"convention": "center (m, world); axes: unit vectors (rows) of a right-handed box frame (a rotation matrix's rows); size: full extents (m) along each axis", "boxes": boxes}),
    )
}

fn write_psd_csv(path: &Path, target: &Gradation, realised: &Gradation) -> Result<(), String> {
    let mut s = String::from("sieve,size_mm,target_passing_percent,realised_passing_percent\n");
    for sv in SIEVES {
        s.push_str(&format!(
            "{},{},{:.4},{:.4}\n",
            sv.label,
            // Whole micrometres: 2.36, not the 2.3600000000000003 of size * 1e3.
            (sv.size * 1e6).round() / 1e3,
            target.passing(sv.size),
            realised.passing(sv.size)
        ));
    }
    std::fs::write(path, s).map_err(|e| werr(path, e))
}

fn write_morphology_csv(path: &Path, particles: &[&Particle], lib: &Library) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| werr(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    // The report reads these columns as numbers, so one list names them for both.
    let mut rows = ballast_report::MORPHOLOGY_COLUMNS.join(",") + "\n";
    for p in particles {
        let m = lib.shapes[p.shape as usize].morphology.scaled(p.scale);
        rows.push_str(&format!(
            // mass_kg in full: six decimals of a kilogram are a 1e-3 error on a 1 g stone.
            "{},{},{:.4},{},{:.3},{:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
            p.id,
            p.shape,
            p.size * 1e3,
            p.mass,
            m.volume * 1e9,
            m.area * 1e6,
            m.d_eq * 1e3,
            m.a * 1e3,
            m.b * 1e3,
            m.c * 1e3,
            m.fer,
            m.sphericity,
            m.angularity,
            m.convexity
        ));
    }
    w.write_all(rows.as_bytes())
        .and_then(|_| w.flush())
        .map_err(|e| werr(path, e))
}
