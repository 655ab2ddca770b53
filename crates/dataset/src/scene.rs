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
use ballast_annotate::pointcloud::{fuse, write_ply, ViewPasses};
use ballast_annotate::silhouette::silhouette;
use ballast_annotate::{exr_io, heightmap, overlay};
use ballast_coco::{Annotation, Image, Segmentation};
use ballast_grading::{Gradation, SIEVES};
use ballast_mesh::TriMesh;
use ballast_pile::{build_scene, Particle, SceneSpec};
use ballast_render::camera::{Camera, ViewRole};
use ballast_render::light::LightSetup;
use ballast_render::passes::{render_passes, Passes};
use ballast_render::render::render_setups;
use ballast_render::{output, PreparedScene, RenderOutput, RenderSettings};
use ballast_shapes::morphology::feret_box;
use ballast_shapes::Library;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::config::{Config, LayoutName};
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
    /// Masks dropped per image, by reason.
    pub dropped: DropCounts,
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

/// The world-space mesh of a placed particle.
pub fn world_mesh(p: &Particle, lib: &Library) -> TriMesh {
    let m = &lib.shapes[p.shape as usize].mesh;
    TriMesh {
        vertices: m.vertices.iter().map(|&v| p.to_world(v)).collect(),
        triangles: m.triangles.clone(),
    }
}

/// Everything a scene's render needs, before any pixel is traced: the recipe, the settled pile,
/// the renderer's scene, every camera, the lightings (named as their images will be) and the
/// render settings. [`generate_scene`] renders exactly this; benchmarks and `ballast-synth
/// render` use it to trace the very scenes that `generate` makes.
pub struct ScenePlan {
    /// The scene's sampled recipe (looks, lightings, seeds).
    pub recipe: SceneRecipe,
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

/// Samples the recipe, builds and settles the pile and prepares the render of scene `index`.
pub fn plan_scene(
    config: &Config,
    lib: &Library,
    gradation: &Gradation,
    index: u64,
    id: &str,
) -> Result<ScenePlan, String> {
    let t0 = Instant::now();
    let recipe = SceneRecipe::sample(config, index, id, gradation.clone())?;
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
        scene,
        render: rs,
        views,
        setups,
        settings,
        pile_seconds,
    })
}

/// Renders `view` under every lighting with its own sampler stream and writes its images,
/// passes and camera with the view's file suffix.
#[allow(clippy::too_many_arguments)]
fn render_view(
    prepared: &PreparedScene,
    view: &View,
    setups: &[LightSetup],
    settings: &RenderSettings,
    recipe: &SceneRecipe,
    config: &Config,
    dir: &Path,
) -> Result<RenderOutput, String> {
    let out = render_setups(
        prepared,
        &view.camera,
        setups,
        &RenderSettings {
            seed: view.seed(recipe.render_seed),
            ..settings.clone()
        },
    )
    .map_err(|e| format!("render: {e}"))?;
    let photos = crate::photo::photos_of(recipe, out.images.len());
    let suffix = view.role.suffix();
    output::write_all_photo(
        &out,
        &view.camera,
        dir,
        &suffix,
        config.outputs.rgb_exr,
        &photos,
    )
    .map_err(|e| e.to_string())?;
    if !config.outputs.normal_exr {
        let _ = std::fs::remove_file(dir.join(format!("normal{suffix}.exr")));
    }
    Ok(out)
}

/// Which particles carry labels in a scene and how each view's masks are judged.
struct Labelling<'a> {
    rule: LabelRule,
    /// The labelled particles by id.
    by_id: BTreeMap<u32, &'a Particle>,
    /// World meshes of the coarse particles, in id order (silhouettes, mesh files).
    world: &'a [TriMesh],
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
    fn new(
        config: &Config,
        pile: &'a ballast_pile::Pile,
        rs: &ballast_render::RenderScene,
        world: &'a [TriMesh],
    ) -> Result<Self, String> {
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
                let bare = render_scene::without_fines(rs, &pile.fines);
                Some(PreparedScene::build(&bare).map_err(|e| format!("render: {e}"))?)
            }
            LabelRule::Silhouette => None,
        };
        Ok(Labelling {
            rule,
            by_id: labelled.iter().map(|p| (p.id, *p)).collect(),
            world,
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
    index: u64,
    id: &str,
    gradation: &str,
    view: &View,
    lightings: &[String],
    labels: &ViewLabels,
) -> (Vec<Image>, Vec<Annotation>) {
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    let suffix = view.role.suffix();
    for (l, name) in lightings.iter().enumerate() {
        let mut extra = serde_json::Map::new();
        extra.insert("scene".into(), json!(id));
        extra.insert("lighting".into(), json!(name));
        extra.insert("gradation".into(), json!(gradation));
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

/// Generates scene `index` (`id`) into `dir`, calling `stage` with the name of each stage as
/// it starts (for progress display).
pub fn generate_scene(
    config: &Config,
    lib: &Library,
    gradation: &Gradation,
    index: u64,
    id: &str,
    dir: &Path,
    stage: &dyn Fn(&str),
) -> Result<SceneSummary, String> {
    let t0 = Instant::now();
    stage("pile");
    let plan = plan_scene(config, lib, gradation, index, id)?;
    let t_pile = plan.pile_seconds;
    let ScenePlan {
        recipe,
        scene,
        render: rs,
        views,
        setups,
        settings,
        ..
    } = plan;
    let pile = &scene.pile;
    let res = config.render.resolution;
    let top = &views.top.camera;

    // Render: the top view under every lighting, plus exact passes.
    stage("render");
    let t1 = Instant::now();
    let prepared = PreparedScene::build(&rs).map_err(|e| format!("render: {e}"))?;
    let out = render_view(
        &prepared, &views.top, &setups, &settings, &recipe, config, dir,
    )?;
    let mut t_render = t1.elapsed().as_secs_f64();

    // Masks and COCO, for the top view and then each camera-path frame (rendered here, so
    // that only one frame's films are held at a time).
    stage("masks");
    let t2 = Instant::now();
    let world: Vec<TriMesh> = pile.particles.iter().map(|p| world_mesh(p, lib)).collect();
    let labelling = Labelling::new(config, pile, &rs, &world)?;
    let passes = &out.passes;
    let names: Vec<String> = out.images.iter().map(|(n, _)| n.clone()).collect();
    let top_labels = labelling.annotate(top, passes)?;
    let (mut images, mut annotations) =
        coco_entries(index, id, &gradation.name, &views.top, &names, &top_labels);
    let n_images = images.len();
    let n_ann = annotations.len();
    let dropped = top_labels.dropped;
    let mut t_masks = t2.elapsed().as_secs_f64();
    let (mut n_frame_images, mut n_frame_ann) = (0, 0);
    for frame in &views.frames {
        let t = Instant::now();
        let o = render_view(&prepared, frame, &setups, &settings, &recipe, config, dir)?;
        t_render += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let labels = labelling.annotate(&frame.camera, &o.passes)?;
        let (i, a) = coco_entries(index, id, &gradation.name, frame, &names, &labels);
        n_frame_images += i.len();
        n_frame_ann += a.len();
        images.extend(i);
        annotations.extend(a);
        t_masks += t.elapsed().as_secs_f64();
    }
    let t2 = Instant::now();
    write_json(
        &dir.join("coco.json"),
        &CocoFragment {
            images,
            annotations,
        },
    )?;
    let first_rgb = output::film_to_srgb8(&out.images[0].1, 0.0);
    overlay::write_overlay(
        &dir.join("overlay.png"),
        first_rgb.as_raw(),
        &passes.instance,
        res,
        res,
    )
    .map_err(|e| e.to_string())?;
    t_masks += t2.elapsed().as_secs_f64();
    let instances_3d = match labelling.rule {
        LabelRule::FinesBurial => labelling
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
        LabelRule::Silhouette => pile.particles.len(),
    };

    // Heightmap from an orthographic top-down pass.
    stage("heightmap and point cloud");
    let t3 = Instant::now();
    let hcam = &views.heightmap;
    let hres = hcam.width;
    let hp = render_passes(&prepared, hcam);
    let heights = heightmap::from_top_down_depth(hcam, &hp.depth).map_err(|e| e.to_string())?;
    exr_io::write_f32(&dir.join("heightmap.exr"), "Y", hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    heightmap::write_preview(&dir.join("heightmap.png"), hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    output::write_camera_json(&dir.join("heightmap_camera.json"), hcam)
        .map_err(|e| e.to_string())?;

    // Fused point cloud: the top view and an oblique ring.
    let mut points_3d = 0;
    if config.outputs.pointcloud {
        let ring_settings = RenderSettings {
            spp: config.render.spp.clamp(1, 4),
            ..settings.clone()
        };
        let mut ring_out = Vec::new();
        for view in &views.ring {
            let cam = &view.camera;
            let o = render_setups(
                &prepared,
                cam,
                &setups[..1],
                &RenderSettings {
                    seed: view.seed(recipe.render_seed),
                    ..ring_settings.clone()
                },
            )
            .map_err(|e| format!("render: {e}"))?;
            output::write_camera_json(&dir.join(format!("camera{}.json", view.role.suffix())), cam)
                .map_err(|e| e.to_string())?;
            ring_out.push((cam, o.passes, output::film_to_srgb8(&o.images[0].1, 0.0)));
        }
        let mut fused = vec![ViewPasses {
            camera: top,
            depth: &passes.depth,
            ids: &passes.instance,
            rgb: first_rgb.as_raw(),
        }];
        for (cam, p, rgb) in &ring_out {
            fused.push(ViewPasses {
                camera: cam,
                depth: &p.depth,
                ids: &p.instance,
                rgb: rgb.as_raw(),
            });
        }
        let cloud = fuse(
            &fused,
            config.annotate.pointcloud_points,
            recipe.render_seed,
        )
        .map_err(|e| e.to_string())?;
        points_3d = cloud.len();
        write_ply(&dir.join("pointcloud.ply"), &cloud).map_err(|e| e.to_string())?;
    }
    let t_labels = t3.elapsed().as_secs_f64();
    // Geometry labels: boxes, meshes, tables.
    stage("boxes, meshes, tables");
    let t4 = Instant::now();
    let mut boxes = Vec::new();
    for p in &pile.particles {
        let shape = &lib.shapes[p.shape as usize];
        let fb = feret_box(&shape.hull);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &shape.hull.vertices {
            for k in 0..3 {
                let d = fb.axes[k][0] * v[0] + fb.axes[k][1] * v[1] + fb.axes[k][2] * v[2];
                lo[k] = lo[k].min(d);
                hi[k] = hi[k].max(d);
            }
        }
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
        let axes: Vec<[f64; 3]> = fb
            .axes
            .iter()
            .map(|a| {
                let w = p.to_world(*a);
                let d = [w[0] - origin[0], w[1] - origin[1], w[2] - origin[2]];
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                [d[0] / n, d[1] / n, d[2] / n]
            })
            .collect();
        let size: Vec<f64> = (0..3).map(|k| (hi[k] - lo[k]) * p.scale).collect();
        boxes.push(json!({"particle_id": p.id, "center": centre, "axes": axes, "size": size}));
    }
    write_json(
        &dir.join("boxes3d.json"),
        &json!({"convention": "center (m, world); axes: unit vectors (rows) of the box frame; size: full extents (m) along each axis", "boxes": boxes}),
    )?;
    if config.outputs.meshes == "world" {
        let mdir = dir.join("meshes");
        std::fs::create_dir_all(&mdir).map_err(|e| werr(&mdir, e))?;
        for (p, wm) in pile.particles.iter().zip(&world) {
            let path = mdir.join(format!("particle_{:05}.ply", p.id));
            ballast_mesh::write(&path, wm).map_err(|e| e.to_string())?;
        }
    }
    write_psd_csv(&dir.join("psd.csv"), &scene.target, &scene.realised)?;
    write_morphology_csv(&dir.join("morphology.csv"), pile, lib)?;
    let grains_path = dir.join("grains.bin");
    let f = std::fs::File::create(&grains_path).map_err(|e| werr(&grains_path, e))?;
    pile.grains
        .write(std::io::BufWriter::new(f))
        .map_err(|e| werr(&grains_path, e))?;
    let t_export = t4.elapsed().as_secs_f64();

    let summary = SceneSummary {
        id: id.to_string(),
        index,
        gradation: gradation.name.clone(),
        target_fi: scene.target_indices.fi,
        target_fi_9_5: scene.target_indices.fi_9_5,
        realised_fi: scene.realised_indices.fi,
        realised_fi_9_5: scene.realised_indices.fi_9_5,
        psd_max_deviation: scene.psd_max_deviation.1,
        particles: pile.particles.len(),
        labelled_small: match labelling.rule {
            LabelRule::FinesBurial => pile.small.len(),
            LabelRule::Silhouette => 0,
        },
        instances_3d,
        label_rule: labelling.rule,
        images: n_images,
        instances_2d: n_ann,
        frame_images: n_frame_images,
        frame_instances_2d: n_frame_ann,
        dropped,
        points_3d,
    };
    let particles: Vec<Value> = pile
        .particles
        .iter()
        .map(|p| {
            let m = lib.shapes[p.shape as usize].morphology.scaled(p.scale);
            json!({
                "id": p.id, "shape": p.shape, "size_mm": p.size * 1e3, "mass_kg": p.mass,
                "translation": p.translation, "rotation": p.rotation, "scale": p.scale,
                "morphology": m,
            })
        })
        .collect();
    let mut cameras = json!({ "top": top, "heightmap": hcam });
    if !views.frames.is_empty() {
        let frames: Vec<&Camera> = views.frames.iter().map(|v| &v.camera).collect();
        cameras["frames"] = json!(frames);
    }
    let doc = json!({
        "summary": summary,
        "recipe": recipe,
        "pile": {
            "container": pile.container,
            "density": pile.density,
            "coverage": pile.coverage,
            "mean_top_height_m": pile.mean_top_height,
            "coarse_settle": pile.coarse_settle,
            "small_settle": pile.small_settle,
            "fines": pile.fines,
            "small_particles": pile.small,
            "grains": { "count": pile.grains.len(), "file": "grains.bin" },
        },
        "particles": particles,
        "psd": {
            "target": scene.target,
            "realised": scene.realised,
            "target_indices": scene.target_indices,
            "realised_indices": scene.realised_indices,
            "max_deviation": { "sieve_mm": scene.psd_max_deviation.0 * 1e3, "points": scene.psd_max_deviation.1 },
        },
        "cameras": cameras,
        // Backends round differently, so a dataset's scenes must all come from one of them.
        "render": { "accel": prepared.backend().name() },
        "timings": {
            "pile_s": t_pile, "render_s": t_render, "masks_s": t_masks,
            "heightmap_pointcloud_s": t_labels, "export_s": t_export,
            "total_s": t0.elapsed().as_secs_f64(), "pile_detail": pile.timings,
            // Ray counts sit with the timings: their seconds vary run to run.
            "render_stats": out.stats,
        },
    });
    write_json(&dir.join("scene.json"), &doc)?;
    Ok(summary)
}

fn write_psd_csv(path: &Path, target: &Gradation, realised: &Gradation) -> Result<(), String> {
    let mut s = String::from("sieve,size_mm,target_passing_percent,realised_passing_percent\n");
    for sv in SIEVES {
        s.push_str(&format!(
            "{},{},{:.4},{:.4}\n",
            sv.label,
            sv.size * 1e3,
            target.passing(sv.size),
            realised.passing(sv.size)
        ));
    }
    std::fs::write(path, s).map_err(|e| werr(path, e))
}

fn write_morphology_csv(
    path: &Path,
    pile: &ballast_pile::Pile,
    lib: &Library,
) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| werr(path, e))?;
    let mut w = std::io::BufWriter::new(f);
    let mut rows = String::from(
        "particle_id,shape,size_mm,mass_kg,volume_mm3,area_mm2,d_eq_mm,a_mm,b_mm,c_mm,fer,sphericity,angularity,convexity\n",
    );
    for p in &pile.particles {
        let m = lib.shapes[p.shape as usize].morphology.scaled(p.scale);
        rows.push_str(&format!(
            "{},{},{:.4},{:.6},{:.3},{:.3},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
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
