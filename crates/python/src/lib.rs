//! `ballast_synth._native`: the Python binding, as thin as `crates/cli`. Every function turns
//! its arguments into a call of a library crate and hands back plain data (JSON text that the
//! Python side loads into dicts, or numpy arrays); errors become `ballast_synth.BallastError`
//! with the message the CLI prints. The Python API proper (`ballast_synth/*.py`) wraps this.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use ballast_coco::eval::{evaluate as coco_evaluate, stat_names, IouType, Params};
use ballast_coco::types::{load_results, parse_results};
use ballast_coco::{Dataset as CocoDataset, Segmentation};
use ballast_dataset::generate::{
    generate as run_generate, set_threads, ConfigSource, GenerateError, GenerateRequest,
    LogProgress, NoProgress, Overrides, Progress,
};
use ballast_dataset::Shard;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

// Named by its full module path so that pickle (DataLoader workers, process pools) can
// import it to carry the error back to the parent instead of failing there.
create_exception!(
    ballast_synth._native,
    BallastError,
    PyException,
    "An error of ballast-synth: one line naming the file, key or value at fault."
);

fn err(e: impl std::fmt::Display) -> PyErr {
    BallastError::new_err(e.to_string())
}

/// Runs the `ballast-synth` command line (`argv[0]` is the program name) with the GIL released
/// and returns its exit status; the wheel's `ballast-synth` script is this.
#[pyfunction]
fn run_cli(py: Python<'_>, argv: Vec<OsString>) -> i32 {
    py.detach(|| ballast_cli::run(argv))
}

/// The size this process gave the global rayon pool, if it did.
static POOL_SIZE: std::sync::OnceLock<usize> = std::sync::OnceLock::new();

/// The global pool's size: set on the first call that names `threads`, else rayon's default
/// (all cores, or `RAYON_NUM_THREADS`). A pool cannot be resized once started, so a later
/// call must ask for the size it has, or leave `threads` out.
fn size_pool(threads: Option<usize>) -> Result<usize, GenerateError> {
    // Checked here as well as in `set_threads`: a later call never reaches it.
    if let Some(t) = threads {
        ballast_dataset::generate::check_worker_threads(t)?;
    }
    let had = *POOL_SIZE.get_or_init(|| match threads {
        // Fails only when something else in the process already started the pool.
        Some(t) if set_threads(t).is_ok() => t,
        _ => rayon::current_num_threads(),
    });
    match threads {
        Some(t) if t != had => Err(GenerateError::Other(format!(
            "threads={t}: this process already runs {had} threads (a pool is sized once per process; \
             leave threads out, or pass threads={had})"
        ))),
        _ => Ok(had),
    }
}

/// Generates (or resumes) a dataset; returns the run report as JSON.
#[pyfunction]
#[pyo3(signature = (out, config_path=None, config_json=None, base=None, scenes=None, fi=None, seed=None, resolution=None, spp=None, noise_threshold=None, denoised=None, compact_meshes=None, shard=None, shards=None, threads=None, progress=true, finalize=false))]
#[allow(clippy::too_many_arguments)] // Python keyword arguments, one per option
fn generate(
    py: Python<'_>,
    out: PathBuf,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    base: Option<PathBuf>,
    scenes: Option<u32>,
    fi: Option<Vec<u32>>,
    seed: Option<u64>,
    resolution: Option<u32>,
    spp: Option<u32>,
    noise_threshold: Option<f32>,
    denoised: Option<bool>,
    compact_meshes: Option<bool>,
    shard: Option<String>,
    shards: Option<u64>,
    threads: Option<usize>,
    progress: bool,
    finalize: bool,
) -> PyResult<String> {
    let config = match (config_path, config_json) {
        (Some(p), _) => ConfigSource::File(p),
        (None, Some(text)) => ConfigSource::Value {
            value: serde_json::from_str(&text).map_err(err)?,
            name: "config dict".into(),
            base: base.unwrap_or_else(|| PathBuf::from(".")),
        },
        (None, None) => ConfigSource::Default,
    };
    // As the CLI: the argument, else the scheduler's (Slurm array, Kubernetes Indexed Job).
    let shard = Shard::resolve(shard.as_deref(), shards, |k| std::env::var(k).ok()).map_err(err)?;
    let request = GenerateRequest {
        config,
        overrides: Overrides {
            scenes,
            fi,
            seed,
            resolution,
            spp,
            noise_threshold,
            denoised,
            compact_meshes,
        },
        out,
        shard,
        workers: 1,
        finalize_only: finalize,
    };
    py.detach(|| {
        let mut request = request;
        request.workers = size_pool(threads)?;
        let p: &dyn Progress = if progress {
            &LogProgress::default()
        } else {
            &NoProgress
        };
        run_generate(&request, p)
    })
    .map_err(err)
    .and_then(|r| serde_json::to_string(&r).map_err(err))
}

/// Morphology of a mesh file as JSON, like one entry of `morph --json`: read in the unit its
/// header declares, else in `unit` (default m), and reported in `unit` (default: the unit read in).
#[pyfunction]
#[pyo3(signature = (path, unit=None))]
fn morph(py: Python<'_>, path: PathBuf, unit: Option<&str>) -> PyResult<String> {
    let given: Option<ballast_core::Unit> = unit
        .map(|u| u.parse().map_err(|e| err(format!("unit '{u}': {e}"))))
        .transpose()?;
    py.detach(|| {
        let (mesh, read_in) =
            ballast_mesh::load_in_declared_unit(&path, given.unwrap_or(ballast_core::Unit::M))
                .map_err(err)?;
        let u = given.unwrap_or(read_in);
        let m = ballast_shapes::Morphology::of(&mesh)
            .map_err(|e| err(format!("{}: morphology: {e}", path.display())))?
            .scaled(1.0 / u.metres());
        serde_json::to_string(&serde_json::json!({
            "file": path.display().to_string(),
            "unit": u,
            "triangles": mesh.triangles.len(),
            "morphology": m,
        }))
        .map_err(err)
    })
}

/// A gradation (preset, mix or TOML file relative to `base`) as JSON, like `gradation show --json`.
#[pyfunction]
#[pyo3(signature = (name, base=None))]
fn gradation(name: &str, base: Option<PathBuf>) -> PyResult<String> {
    let base = base.unwrap_or_else(|| PathBuf::from("."));
    let g = ballast_grading::spec::resolve_name(name, &base)
        .map_err(|e| err(format!("gradation '{name}': {e}")))?;
    serde_json::to_string(&g.to_json()).map_err(err)
}

/// COCO evaluation against `gt` (pycocotools-exact) as JSON, of the results file `dt` or of
/// `dt_json`, the JSON text of a list of results (errors then name the item: `detections: [3].bbox`).
#[pyfunction]
#[pyo3(signature = (gt, dt=None, iou_type="segm", max_dets=(1, 10, 100), area_rng=(1024.0, 9216.0), dt_json=None))]
fn evaluate(
    py: Python<'_>,
    gt: PathBuf,
    dt: Option<PathBuf>,
    iou_type: &str,
    max_dets: (usize, usize, usize),
    area_rng: (f64, f64),
    dt_json: Option<String>,
) -> PyResult<String> {
    let iou = match iou_type {
        "segm" => IouType::Segm,
        "bbox" => IouType::Bbox,
        other => {
            return Err(err(format!(
                "iou_type '{other}': expected 'segm' or 'bbox'"
            )))
        }
    };
    let md = ballast_coco::eval::sorted_max_dets(&[max_dets.0, max_dets.1, max_dets.2])
        .map_err(|e| err(format!("max_dets: {e}")))?;
    let (small, medium) = area_rng;
    // Finite too: an infinite boundary would come back in the report as JSON null.
    if !(small >= 0.0 && medium >= small && medium.is_finite()) {
        return Err(err(format!(
            "area_rng: boundaries must be finite and satisfy 0 <= {small} <= {medium}"
        )));
    }
    let params = Params {
        iou_type: iou,
        max_dets: md,
        area_rng: Params::area_ranges(small, medium),
    };
    py.detach(|| {
        let g = CocoDataset::load(&gt).map_err(|e| err(format!("reading ground truth: {e}")))?;
        let (d, dt_name) = match (&dt, &dt_json) {
            (Some(path), _) => (
                load_results(path).map_err(|e| err(format!("reading detections: {e}")))?,
                path.display().to_string(),
            ),
            (None, Some(text)) => (
                parse_results(text).map_err(|e| err(format!("detections: {e}")))?,
                "detections".to_string(),
            ),
            (None, None) => return Err(err("evaluate: give detections (a file or a list)")),
        };
        let s = coco_evaluate(&g, &gt.display().to_string(), &d, &dt_name, &params).map_err(err)?;
        // Pairs, not an object: a serde_json object sorts its keys, and Python makes the
        // dict in pycocotools' order from them.
        let stats: Vec<(String, f64)> = stat_names(&params.max_dets)
            .into_iter()
            .zip(s.stats)
            .collect();
        serde_json::to_string(&serde_json::json!({
            "gt": gt.display().to_string(), "dt": dt.map(|p| p.display().to_string()),
            "iou_type": iou_type, "max_dets": params.max_dets, "area_rng": params.area_rng,
            "stats": stats, "mAP": s.map(), "mAR": s.mar(), "F1": s.f1,
        }))
        .map_err(err)
    })
}

fn open_image(path: &Path) -> PyResult<image::DynamicImage> {
    image::open(path).map_err(|e| err(format!("{}: {e}", path.display())))
}

/// An 8-bit RGB image as a `(height, width, 3)` uint8 array.
#[pyfunction]
fn read_rgb<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let img = py.detach(|| open_image(&path))?.to_rgb8();
    let (w, h) = img.dimensions();
    PyArray1::from_vec(py, img.into_raw()).reshape([h as usize, w as usize, 3])
}

/// A 16-bit grey PNG (the instance-id pass; an 8-bit one's values as they are) as a
/// `(height, width)` uint16 array.
#[pyfunction]
fn read_gray16<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<u16>>> {
    let img = py.detach(|| open_image(&path))?;
    if !matches!(img.color(), image::ColorType::L16 | image::ColorType::L8) {
        return Err(err(format!(
            "{}: expected a grey PNG, found {:?}",
            path.display(),
            img.color()
        )));
    }
    let (w, h) = (img.width(), img.height());
    // An 8-bit map's values are ids as they are; `to_luma16` would scale them by 257.
    let ids: Vec<u16> = match img {
        image::DynamicImage::ImageLuma8(g) => g.into_raw().into_iter().map(u16::from).collect(),
        other => other.into_luma16().into_raw(),
    };
    PyArray1::from_vec(py, ids).reshape([h as usize, w as usize])
}

/// A one-channel f32 EXR (depth, heightmap) as a `(height, width)` float32 array.
#[pyfunction]
fn read_exr<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let (w, h, data) = py
        .detach(|| ballast_annotate::exr_io::read_f32(&path))
        .map_err(err)?;
    PyArray1::from_vec(py, data).reshape([h as usize, w as usize])
}

/// The R, G and B channels of an EXR (a linear render) as a `(height, width, 3)` float32 array.
#[pyfunction]
fn read_rgb_exr<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let (w, h, data) = py
        .detach(|| ballast_annotate::exr_io::read_rgb_f32(&path))
        .map_err(err)?;
    PyArray1::from_vec(py, data).reshape([h as usize, w as usize, 3])
}

/// A fused point cloud (`pointcloud.ply`) as a dict of columns: `xyz` (n, 3) float32, `rgb`
/// (n, 3) uint8, `normal` (n, 3) float32, `particle_id` (n,) int32.
#[pyfunction]
fn read_pointcloud<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let pts = py
        .detach(|| ballast_annotate::pointcloud::read_ply(&path))
        .map_err(err)?;
    let n = pts.len();
    let d = PyDict::new(py);
    let xyz: Vec<f32> = pts.iter().flat_map(|p| p.xyz).collect();
    let rgb: Vec<u8> = pts.iter().flat_map(|p| p.rgb).collect();
    let normal: Vec<f32> = pts.iter().flat_map(|p| p.normal).collect();
    let ids: Vec<i32> = pts.iter().map(|p| p.particle_id).collect();
    d.set_item("xyz", PyArray1::from_vec(py, xyz).reshape([n, 3])?)?;
    d.set_item("rgb", PyArray1::from_vec(py, rgb).reshape([n, 3])?)?;
    d.set_item("normal", PyArray1::from_vec(py, normal).reshape([n, 3])?)?;
    d.set_item("particle_id", PyArray1::from_vec(py, ids))?;
    Ok(d)
}

/// Vertices and faces of a mesh as numpy arrays.
type MeshArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<u32>>);

/// A mesh file (PLY, OBJ or STL, in metres) as it is stored: `(vertices, faces)`, an `(n, 3)`
/// float64 and an `(m, 3)` uint32 array.
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<MeshArrays<'py>> {
    let m = py
        .detach(|| ballast_mesh::read(&path, ballast_core::Unit::M))
        .map_err(err)?;
    mesh_arrays(py, m)
}

/// `m` as the `(vertices, faces)` arrays `read_mesh` and `pose_mesh` return.
fn mesh_arrays(py: Python<'_>, m: ballast_mesh::TriMesh) -> PyResult<MeshArrays<'_>> {
    let (n, t) = (m.vertices.len(), m.triangles.len());
    let v: Vec<f64> = m.vertices.into_iter().flatten().collect();
    let f: Vec<u32> = m.triangles.into_iter().flatten().collect();
    Ok((
        PyArray1::from_vec(py, v).reshape([n, 3])?,
        PyArray1::from_vec(py, f).reshape([t, 3])?,
    ))
}

/// A library shape file (`meshes/shape_<id>.ply` of a compact dataset) posed as the particle
/// `particle_json` (its record in `scene.json`: one of `particles`, or of
/// `pile.small_particles`, the pile's own records) places it: the world mesh, by the pile's
/// own `Particle::to_world`, as `read_mesh` gives it.
#[pyfunction]
fn pose_mesh<'py>(
    py: Python<'py>,
    path: PathBuf,
    particle_json: &str,
) -> PyResult<MeshArrays<'py>> {
    let p = match serde_json::from_str::<ballast_dataset::document::ParticleRecord>(particle_json) {
        Ok(record) => record.particle(),
        Err(e) => serde_json::from_str::<ballast_pile::Particle>(particle_json).map_err(|e2| {
            err(format!(
                "particle record: {e} (as one of particles); {e2} (as one of pile.small_particles)"
            ))
        })?,
    };
    let mut m = py
        .detach(|| ballast_mesh::read(&path, ballast_core::Unit::M))
        .map_err(err)?;
    for v in &mut m.vertices {
        *v = p.to_world(*v);
    }
    mesh_arrays(py, m)
}

/// The largest mask `decode_masks` makes: 2^30 pixels (32768 x 32768).
const MAX_MASK_PIXELS: usize = 1 << 30;

/// The masks of COCO segmentations (a JSON list of RLE or polygon objects) on a `width` x
/// `height` image, as an `(n, height, width)` uint8 array of 0 / 1.
#[pyfunction]
fn decode_masks<'py>(
    py: Python<'py>,
    segmentations_json: &str,
    width: u32,
    height: u32,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let segs: Vec<Segmentation> =
        serde_json::from_str(segmentations_json).map_err(|e| err(format!("segmentations: {e}")))?;
    let n = segs.len();
    // Sizes come from a COCO file: an absurd one is an error, not an overflow or an abort.
    let pixels = (width as usize)
        .checked_mul(height as usize)
        .filter(|&p| p <= MAX_MASK_PIXELS);
    let Some(pixels) = pixels else {
        return Err(err(format!(
            "image size {width}x{height}: at most {MAX_MASK_PIXELS} pixels a mask"
        )));
    };
    let mut out: Vec<u8> = Vec::new();
    let total = n.checked_mul(pixels);
    if total.is_none_or(|t| out.try_reserve_exact(t).is_err()) {
        return Err(err(format!(
            "{n} masks of {width}x{height}: more memory than this machine gives"
        )));
    }
    for (i, s) in segs.iter().enumerate() {
        let rle = s
            .to_rle(width, height)
            .map_err(|e| err(format!("segmentation {i}: {e}")))?;
        if (rle.w, rle.h) != (width, height) {
            return Err(err(format!(
                "segmentation {i}: mask is {}x{}, the image {width}x{height}",
                rle.w, rle.h
            )));
        }
        out.extend(rle.to_mask().into_iter().map(|v| u8::from(v != 0)));
    }
    PyArray1::from_vec(py, out).reshape([n, height as usize, width as usize])
}

/// The folder the `file_name`s of the COCO file `coco_file` are relative to
/// (`ballast_coco::paths::image_root`); a path, so a name that is not UTF-8 survives.
#[pyfunction]
fn image_root(coco_file: PathBuf) -> PathBuf {
    ballast_coco::paths::image_root(&coco_file)
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("BallastError", m.py().get_type::<BallastError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(run_cli, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(morph, m)?)?;
    m.add_function(wrap_pyfunction!(gradation, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(read_rgb, m)?)?;
    m.add_function(wrap_pyfunction!(read_gray16, m)?)?;
    m.add_function(wrap_pyfunction!(read_exr, m)?)?;
    m.add_function(wrap_pyfunction!(read_rgb_exr, m)?)?;
    m.add_function(wrap_pyfunction!(read_pointcloud, m)?)?;
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(pose_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(decode_masks, m)?)?;
    m.add_function(wrap_pyfunction!(image_root, m)?)?;
    Ok(())
}
