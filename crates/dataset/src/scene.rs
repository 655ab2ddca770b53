//! One scene, end to end: recipe, pile, render, labels, files. Everything is written into the
//! scene's partial folder; the driver renames it into place when this returns `Ok`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

use ballast_annotate::masks::{
    id_pixel_counts, instance_masks, unburied_fraction, visible_fraction, DropCounts, LabelRule,
    MaskFilter,
};
use ballast_annotate::pointcloud::{fuse, write_ply, ViewPasses};
use ballast_annotate::silhouette::silhouette;
use ballast_annotate::{exr_io, heightmap, overlay};
use ballast_coco::{Annotation, Image, Segmentation};
use ballast_grading::{Gradation, SIEVES};
use ballast_mesh::TriMesh;
use ballast_pile::{build_scene, Particle, SceneSpec};
use ballast_render::camera::{Camera, Projection};
use ballast_render::light::LightSetup;
use ballast_render::passes::render_passes;
use ballast_render::render::render_setups;
use ballast_render::{output, PreparedScene, RenderSettings};
use ballast_shapes::morphology::feret_box;
use ballast_shapes::Library;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::config::{Config, LayoutName};
use crate::document::{Cameras, LibraryRecord, RenderRecord, SceneDocument, Timings};
use crate::recipe::SceneRecipe;
use crate::render_scene;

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
    /// Images (one per lighting).
    pub images: usize,
    /// Annotated 2D instances over all images.
    pub instances_2d: usize,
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

fn default_rule() -> LabelRule {
    LabelRule::Silhouette
}

/// Height of the `paper` layout's camera over the floor centre, m (`--camera_height 0.7`).
pub const PAPER_CAMERA_HEIGHT_M: f64 = 0.7;

/// Half the field of view's tangent of the `paper` layout's camera: Blender's default lens,
/// 50 mm on a 36 mm sensor (39.6 degrees), which the runner never changes.
pub const PAPER_CAMERA_HALF_TAN: f64 = 18.0 / 50.0;

/// The `paper` layout's camera: straight down from [`PAPER_CAMERA_HEIGHT_M`], `res` px square.
pub fn paper_camera(res: u32) -> Camera {
    let f = res as f64 / 2.0 / PAPER_CAMERA_HALF_TAN;
    Camera::look_at(
        Projection::Pinhole,
        (res, res),
        (f, f),
        [0.0, 0.0, PAPER_CAMERA_HEIGHT_M],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
    )
}

/// Stable COCO image id of lighting `l` of scene `index`.
pub fn image_id(index: u64, l: usize) -> u64 {
    index * 100 + l as u64 + 1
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
/// the renderer's scene, the top camera, the lightings (named as their images will be) and the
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
    /// The top-down camera of the dataset images.
    pub top: Camera,
    /// One light setup per image, with unique names (rgb_<name>.png).
    pub setups: Vec<LightSetup>,
    /// Samples per pixel and the scene's render seed.
    pub settings: RenderSettings,
    /// Wall seconds spent on the pile stage.
    pub pile_seconds: f64,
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
    let res = config.render.resolution;
    let top = match (config.render.camera.as_str(), config.pile.layout) {
        ("orthographic", _) => {
            Camera::top_down_orthographic(&rs.container, res, res, rs.container.wall_height as f64)
        }
        (_, LayoutName::Paper) => paper_camera(res),
        _ => Camera::top_down_pinhole(&rs.container, res, res, 40.0),
    };
    let setups = LightSetup::build_all(&recipe.lightings).map_err(|e| format!("lighting: {e}"))?;
    let settings = RenderSettings {
        spp: config.render.spp,
        seed: ballast_render::job::view_seed(recipe.render_seed, 0),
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
        top,
        setups,
        settings,
        pile_seconds,
    })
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
        spec,
        scene,
        render: rs,
        top,
        setups,
        settings,
        ..
    } = plan;
    let pile = &scene.pile;
    let res = config.render.resolution;

    // Render: top view under every lighting, plus exact passes.
    stage("render");
    let t1 = Instant::now();
    let prepared = PreparedScene::build(&rs).map_err(|e| format!("render: {e}"))?;
    let out =
        render_setups(&prepared, &top, &setups, &settings).map_err(|e| format!("render: {e}"))?;
    let photos = crate::photo::photos_of(&recipe, out.images.len());
    output::write_all_photo(&out, &top, dir, "", config.outputs.rgb_exr, &photos)
        .map_err(|e| e.to_string())?;
    if !config.outputs.normal_exr {
        let _ = std::fs::remove_file(dir.join("normal.exr"));
    }
    let t_render = t1.elapsed().as_secs_f64();

    // Masks and COCO.
    stage("masks");
    let t2 = Instant::now();
    let passes = &out.passes;
    let masks =
        instance_masks(&passes.instance, passes.width, passes.height).map_err(|e| e.to_string())?;
    let filter = MaskFilter {
        min_pixels: config.annotate.min_pixels,
        min_visible_fraction: config.annotate.min_visible_fraction,
        min_largest_piece_share: config.annotate.min_largest_piece_share,
    };
    let rule = if config.pile.layout == LayoutName::Paper {
        LabelRule::FinesBurial
    } else {
        LabelRule::Silhouette
    };
    let labelled: Vec<&Particle> = match rule {
        LabelRule::FinesBurial => pile.particles.iter().chain(&pile.small).collect(),
        LabelRule::Silhouette => pile.particles.iter().collect(),
    };
    let by_id: BTreeMap<u32, &Particle> = labelled.iter().map(|p| (p.id, *p)).collect();
    let world: Vec<TriMesh> = pile.particles.iter().map(|p| world_mesh(p, lib)).collect();
    let without_fines = match rule {
        LabelRule::FinesBurial => {
            let bare = render_scene::without_fines(&rs, &pile.fines);
            let bare = PreparedScene::build(&bare).map_err(|e| format!("render: {e}"))?;
            id_pixel_counts(&render_passes(&bare, &top).instance)
        }
        LabelRule::Silhouette => BTreeMap::new(),
    };
    let mut dropped = DropCounts::default();
    let mut kept = Vec::new();
    for m in &masks {
        let Some(p) = by_id.get(&m.id) else {
            return Err(format!(
                "id pass holds particle {} that the pile does not have",
                m.id
            ));
        };
        let (verdict, vf) = match rule {
            LabelRule::FinesBurial => {
                let bare = without_fines.get(&m.id).copied().unwrap_or(0);
                (
                    filter.judge_burial(m, bare),
                    unburied_fraction(m.pixels, bare),
                )
            }
            LabelRule::Silhouette => {
                let wm = &world[(p.id - 1) as usize];
                let sil = silhouette(&top, &wm.vertices, &wm.triangles).pixels();
                (filter.judge(m, sil), visible_fraction(m.pixels, sil))
            }
        };
        match verdict {
            Some(r) => dropped.add(r),
            None => kept.push((m, *p, vf)),
        }
    }
    let instances_3d = match rule {
        LabelRule::FinesBurial => labelled
            .iter()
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
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (l, (name, _)) in out.images.iter().enumerate() {
        let iid = image_id(index, l);
        let mut extra = serde_json::Map::new();
        extra.insert("scene".into(), json!(id));
        extra.insert("lighting".into(), json!(name));
        extra.insert("gradation".into(), json!(gradation.name));
        images.push(Image {
            id: iid,
            // Relative to the dataset folder, the image root of `coco/annotations.json`
            // (ballast_coco::paths::image_root): no `..` for tools that refuse it.
            file_name: format!("scenes/{id}/rgb_{name}.png"),
            width: res,
            height: res,
            extra,
        });
        for (m, p, vf) in &kept {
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
    let n_images = images.len();
    let n_ann = annotations.len();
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
    let t_masks = t2.elapsed().as_secs_f64();

    // Heightmap from an orthographic top-down pass.
    stage("heightmap and point cloud");
    let t3 = Instant::now();
    let hres = config.annotate.heightmap_resolution;
    let hcam =
        Camera::top_down_orthographic(&rs.container, hres, hres, rs.container.wall_height as f64);
    let hp = render_passes(&prepared, &hcam);
    let heights = heightmap::from_top_down_depth(&hcam, &hp.depth).map_err(|e| e.to_string())?;
    exr_io::write_f32(&dir.join("heightmap.exr"), "Y", hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    heightmap::write_preview(&dir.join("heightmap.png"), hres, hres, &heights)
        .map_err(|e| e.to_string())?;
    output::write_camera_json(&dir.join("heightmap_camera.json"), &hcam)
        .map_err(|e| e.to_string())?;

    // Fused point cloud: the top view and an oblique ring.
    let mut points_3d = 0;
    if config.outputs.pointcloud {
        let ring = Camera::oblique_ring(
            &rs.container,
            config.annotate.oblique_views,
            config.annotate.oblique_resolution,
            config.annotate.oblique_resolution,
            45.0,
            40.0,
        );
        let ring_settings = RenderSettings {
            spp: config.render.spp.clamp(1, 4),
            ..settings.clone()
        };
        let mut ring_out = Vec::new();
        for (v, cam) in ring.iter().enumerate() {
            let o = render_setups(
                &prepared,
                cam,
                &setups[..1],
                &RenderSettings {
                    seed: settings.seed ^ (v as u64 + 1),
                    ..ring_settings.clone()
                },
            )
            .map_err(|e| format!("render: {e}"))?;
            output::write_camera_json(&dir.join(format!("camera_view{}.json", v + 1)), cam)
                .map_err(|e| e.to_string())?;
            ring_out.push((cam, o.passes, output::film_to_srgb8(&o.images[0].1, 0.0)));
        }
        let mut views = vec![ViewPasses {
            camera: &top,
            depth: &passes.depth,
            ids: &passes.instance,
            rgb: first_rgb.as_raw(),
        }];
        for (cam, p, rgb) in &ring_out {
            views.push(ViewPasses {
                camera: cam,
                depth: &p.depth,
                ids: &p.instance,
                rgb: rgb.as_raw(),
            });
        }
        let cloud = fuse(
            &views,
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
        labelled_small: labelled.len() - pile.particles.len(),
        instances_3d,
        label_rule: rule,
        images: n_images,
        instances_2d: n_ann,
        dropped,
        points_3d,
    };
    let library = LibraryRecord {
        source: config.library.source.clone(),
        shapes: lib.shapes.len(),
        seed: (config.library.source == "builtin").then_some(config.library.seed),
    };
    let mut doc = SceneDocument::of_pile(&spec, &scene, lib, library, None)?;
    doc.summary = Some(summary.clone());
    doc.recipe = Some(recipe);
    doc.cameras = Some(Cameras {
        top,
        heightmap: hcam,
    });
    doc.render = Some(RenderRecord {
        accel: prepared.backend().name().to_string(),
        // A GPU's bytes are reproducible only on the same adapter and driver: record them.
        device: prepared.device(),
    });
    doc.timings = Timings {
        pile_s: Some(t_pile),
        render_s: Some(t_render),
        masks_s: Some(t_masks),
        heightmap_pointcloud_s: Some(t_labels),
        export_s: Some(t_export),
        total_s: Some(t0.elapsed().as_secs_f64()),
        pile_detail: Some(pile.timings),
        render_stats: Some(out.stats),
        library_s: None,
    };
    doc.write(&dir.join("scene.json"))?;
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
