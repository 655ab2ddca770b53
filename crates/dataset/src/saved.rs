//! Reading a generated scene back for re-rendering (`ballast-synth render scenes/<id>`): the
//! poses in its `scene.json`, the grains in its `grains.bin` and the library named by the
//! dataset's `config.toml` rebuild exactly the renderer's input that `generate` used, so a scene
//! can be rendered again under other lightings, resolutions or views without re-running physics
//! (and whatever version of the physics made it).

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::path::{Path, PathBuf};

use ballast_pile::{Grains, Particle};
use ballast_render::camera::{TopView, Trajectory};
use ballast_render::job::Views;
use ballast_render::light::{LightingName, LightingSpec};
use ballast_render::photo::Photo;
use ballast_render::RenderScene;
use ballast_shapes::Library;

use crate::config::Config;
use crate::document::SceneDocument;
use crate::recipe::SceneRecipe;
use crate::render_scene::{build_parts, PileParts};

/// A generated scene, ready to render.
pub struct SavedScene {
    /// The scene folder.
    pub dir: PathBuf,
    /// Its recipe (looks, lightings, seeds).
    pub recipe: SceneRecipe,
    /// The renderer's input, as `generate` built it.
    pub render: RenderScene,
    /// Its dataset's top view ([`crate::views::top_view`]).
    pub top: TopView,
    /// Its dataset's camera path, if the config has one.
    pub trajectory: Option<Trajectory>,
}

/// The shape library a config names: the built-in one, a procedural one or a folder (relative
/// to `base`, the folder of the config file).
pub fn library_for(config: &Config, base: &Path) -> Result<Library, String> {
    let l = &config.library;
    if l.source == "builtin" {
        if l.count == ballast_shapes::DEFAULT_COUNT && l.seed == ballast_shapes::BUILTIN_SEED {
            Ok(Library::builtin())
        } else {
            Library::procedural(l.count, l.seed).map_err(|e| format!("library: {e}"))
        }
    } else {
        let dir = base.join(&l.source);
        Library::load(&dir).map_err(|e| format!("library {}: {e}", dir.display()))
    }
}

/// Is `path` a scene folder: a folder holding a scene document (`scene.json`), or such a
/// file? A `pile` folder is one too, so that [`load_saved_scene`] can say why it cannot be
/// re-rendered.
pub fn is_saved_scene(path: &Path) -> bool {
    scene_json(path).is_some_and(|p| {
        std::fs::read_to_string(p)
            .ok()
            .is_some_and(|t| serde_json::from_str::<SceneDocument>(&t).is_ok())
    })
}

fn scene_json(path: &Path) -> Option<PathBuf> {
    if path.is_dir() {
        let p = path.join("scene.json");
        p.is_file().then_some(p)
    } else {
        path.is_file().then(|| path.to_path_buf())
    }
}

/// Loads the generated scene at `path` (its folder or its `scene.json`). The library comes
/// from the dataset's `config.toml` two folders up (`<dataset>/scenes/<id>/`); every error
/// names the file and what is wrong with it.
pub fn load_saved_scene(path: &Path) -> Result<SavedScene, String> {
    let json =
        scene_json(path).ok_or_else(|| format!("{}: no scene.json there", path.display()))?;
    let dir = json
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let file = SceneDocument::read(&json)?;
    let recipe = file.recipe.ok_or_else(|| {
        format!(
            "{}: a pile folder's scene (no render recipe: looks, lightings, seeds); only scenes made by `generate` can be re-rendered",
            json.display()
        )
    })?;
    if recipe
        .appearance
        .fines_images
        .as_ref()
        .is_some_and(|f| f.is_empty())
    {
        return Err(format!(
            "{}: recipe.appearance.fines_images is an empty list (leave it out for procedural fines)",
            json.display()
        ));
    }
    let root = dir
        .parent()
        .and_then(Path::parent)
        .ok_or_else(|| format!("{}: not inside a dataset's scenes/ folder", dir.display()))?;
    let config_path = root.join("config.toml");
    let config = Config::load(&config_path).map_err(|e| {
        format!(
            "{e} (a generated scene is read with its dataset's config.toml, which names the shape library of {})",
            json.display()
        )
    })?;
    let lib = library_for(&config, root)?;
    let grains_path = dir.join("grains.bin");
    let grains = match std::fs::File::open(&grains_path) {
        Ok(f) => Grains::read(std::io::BufReader::new(f))
            .map_err(|e| format!("{}: {e}", grains_path.display()))?,
        // `generate` writes it for every scene, empty or not: without it the fines would
        // render bare, and the images would silently differ from the dataset's.
        Err(e) => {
            return Err(format!(
                "{}: {e} (a generated scene's grains)",
                grains_path.display()
            ))
        }
    };
    let n = lib.shapes.len() as u32;
    let bad_shape = |what: &str, id: u32, shape: u32| {
        format!(
            "{}: {what} {id} uses shape {shape}, but the library of {} has {n} shapes",
            json.display(),
            config_path.display()
        )
    };
    let particles: Vec<Particle> = file.particles.iter().map(|p| p.particle()).collect();
    for p in particles.iter().chain(&file.pile.small_particles) {
        if p.shape >= n {
            return Err(bad_shape("particle", p.id, p.shape));
        }
    }
    if let Some(g) = grains.items.iter().find(|g| g.shape as u32 >= n) {
        return Err(format!(
            "{}: a grain uses shape {}, but the library has {n} shapes",
            grains_path.display(),
            g.shape
        ));
    }
    let render = build_parts(
        &PileParts {
            container: &file.pile.container,
            particles: &particles,
            small: &file.pile.small_particles,
            fines: &file.pile.fines,
            grains: &grains,
            label_small: config.pile.layout == crate::config::LayoutName::Paper,
        },
        &lib,
        &recipe,
    );
    Ok(SavedScene {
        dir,
        recipe,
        render,
        top: crate::views::top_view(&config),
        trajectory: config.render.trajectory.clone(),
    })
}

/// The lightings and sampler seed a render job uses when none are given: a generated scene's
/// own (so a re-render at its dataset's resolution and spp reproduces its images byte for
/// byte), else sun, overcast and shade with seed 0.
pub fn default_lightings_and_seed(
    saved: Option<&SavedScene>,
) -> (Vec<ballast_render::light::LightingSpec>, u64) {
    match saved {
        Some(s) => (s.recipe.lightings.clone(), s.recipe.render_seed),
        None => (
            ballast_render::light::LightingSpec::parse_list("sun,overcast,shade")
                .unwrap_or_default(),
            0,
        ),
    }
}

/// The lightings of a render job and each image's photographic options. Without `names`
/// (`render --lighting`), a generated scene's own lightings and photo options (so a re-render
/// at its dataset's resolution and spp reproduces its images byte for byte), else sun,
/// overcast and shade as plain renders. With names, a generated scene keeps what it drew for
/// each name that leaves something open: the k-th bare `sun` is the scene's k-th sun (its
/// place and turbidity), `shade` its shade, `hdr:FILE` its rotation of that map, each with
/// its image's photo options; a name the scene has no lighting for, and `sun:EL:AZ`, get the
/// fixed defaults ([`LightingName::default_spec`]) as a plain render.
pub fn lightings_for(
    saved: Option<&SavedScene>,
    names: Option<&str>,
) -> Result<(Vec<LightingSpec>, Vec<Photo>), String> {
    let own = saved.map(|s| {
        let n = s.recipe.lightings.len();
        (
            s.recipe.lightings.clone(),
            crate::photo::photos_of(&s.recipe, n),
        )
    });
    let Some(names) = names else {
        return Ok(own.unwrap_or_else(|| {
            let specs = default_lightings_and_seed(None).0;
            let photos = vec![Photo::default(); specs.len()];
            (specs, photos)
        }));
    };
    let parsed = LightingName::parse_list(names).map_err(|e| e.to_string())?;
    let Some((own_specs, own_photos)) = own else {
        let specs: Vec<LightingSpec> = parsed.iter().map(LightingName::default_spec).collect();
        let photos = vec![Photo::default(); specs.len()];
        return Ok((specs, photos));
    };
    // The scene's lightings, each taken by at most one name.
    let mut pool: Vec<(LightingSpec, Photo, bool)> = own_specs
        .into_iter()
        .zip(own_photos)
        .map(|(l, p)| (l, p, false))
        .collect();
    let mut out = (Vec::new(), Vec::new());
    for name in &parsed {
        let matches = |spec: &LightingSpec| match (name, spec) {
            (LightingName::Sun { at: None }, LightingSpec::Sun { .. }) => true,
            (LightingName::Shade, LightingSpec::Shade { .. }) => true,
            (LightingName::Overcast, LightingSpec::Overcast) => true,
            (LightingName::Uniform, LightingSpec::Uniform { .. }) => true,
            (LightingName::Hdr(p), LightingSpec::Hdr { path, .. }) => p == path,
            _ => false,
        };
        match pool.iter_mut().find(|(l, _, taken)| !*taken && matches(l)) {
            Some((l, p, taken)) => {
                *taken = true;
                out.0.push(l.clone());
                out.1.push(p.clone());
            }
            None => {
                out.0.push(name.default_spec());
                out.1.push(Photo::default());
            }
        }
    }
    Ok(out)
}

/// The views `render --camera CAMERA` traces: for a generated scene, `topdown` is its
/// dataset's own top camera (a pinhole covering the container, the `paper` layout's 0.7 m
/// camera, or orthographic) and `trajectory` its dataset's camera path, so a re-render
/// reproduces the dataset's images; otherwise as [`Views::parse`].
pub fn views_for(saved: Option<&SavedScene>, camera: &str) -> Result<Views, String> {
    match (camera, saved) {
        ("topdown", Some(s)) => Ok(Views::Top(s.top)),
        ("trajectory", Some(s)) => match &s.trajectory {
            Some(path) => Ok(Views::Trajectory {
                top: s.top,
                path: path.clone(),
            }),
            None => Err(format!(
                "camera 'trajectory': the dataset of {} has no [render.trajectory]",
                s.dir.display()
            )),
        },
        ("trajectory", None) => Err(
            "camera 'trajectory': only a generated scene whose config has a [render.trajectory] has a camera path"
                .into(),
        ),
        // A generated scene also has its camera path.
        (c, _) => Views::parse(c).map_err(|e| {
            format!("{e}, or trajectory (a generated scene's camera path)")
        }),
    }
}
