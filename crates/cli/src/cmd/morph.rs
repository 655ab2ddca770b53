//! `ballast-synth morph FILE... [--json] [--unit mm]`: morphology of mesh files.

use std::path::PathBuf;

use anyhow::Context;
use ballast_core::Unit;
use ballast_shapes::Morphology;

/// Morphology of mesh files (OBJ, PLY, STL).
#[derive(clap::Args)]
pub struct Args {
    /// Mesh files (.obj, .ply, .stl); each is repaired and must be closed and manifold.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Print JSON (one object per file) instead of a table.
    #[arg(long)]
    json: bool,
    /// Unit of the coordinates of files whose header declares none (default mm), and of the
    /// lengths reported (default: the first file's unit). A PLY or OBJ file that declares its
    /// unit (`comment unit m`, as ballast-synth's particle meshes do) is read in that unit.
    #[arg(long, value_name = "mm|cm|m|in")]
    unit: Option<Unit>,
}

/// `x` with `decimals` places, or more where that would leave under five significant digits
/// (a volume in m^3 is ~1e-5).
fn fixed(x: f64, decimals: usize) -> String {
    let needed = if x != 0.0 && x.is_finite() {
        (4 - x.abs().log10().floor() as i64).max(0) as usize
    } else {
        0
    };
    format!("{x:.*}", decimals.max(needed))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut rows = Vec::with_capacity(args.files.len());
    let mut report_unit = args.unit;
    for f in &args.files {
        let (mesh, unit) = ballast_mesh::load_in_declared_unit(f, args.unit.unwrap_or(Unit::Mm))?;
        // Read in another unit than the one given: the file's header declared it.
        if let Some(u) = args.unit.filter(|&u| u != unit) {
            eprintln!(
                "warning: {}: its header declares {unit}: read in {unit}, reported in {u}",
                f.display()
            );
        }
        let u = *report_unit.get_or_insert(unit);
        let m = Morphology::of(&mesh).with_context(|| format!("{}: morphology", f.display()))?;
        if let Some(w) = ballast_core::units::unit_doubt(m.d_eq, unit) {
            eprintln!("warning: {}: {w}", f.display());
        }
        let m = m.scaled(1.0 / u.metres());
        rows.push((f, mesh.triangles.len(), m));
    }
    let u = report_unit.unwrap_or(Unit::Mm);
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|(f, n, m)| {
                serde_json::json!({
                    "file": f.display().to_string(),
                    "unit": u,
                    "triangles": n,
                    "morphology": m,
                })
            })
            .collect();
        outln!("{}", serde_json::to_string_pretty(&out)?)?;
        return Ok(());
    }
    outln!(
        "{:<24} {:>12} {:>11} {:>8} {:>8} {:>8} {:>8} {:>6} {:>6} {:>6} {:>6}",
        "file",
        format!("V ({u}^3)"),
        format!("S ({u}^2)"),
        format!("d_eq"),
        "a",
        "b",
        "c",
        "FER",
        "sph",
        "AI",
        "conv"
    )?;
    for (f, _, m) in &rows {
        let name = f
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        outln!(
            "{:<24} {:>12} {:>11} {:>8} {:>8} {:>8} {:>8} {:>6.3} {:>6.4} {:>6.4} {:>6.4}",
            name,
            fixed(m.volume, 6),
            fixed(m.area, 6),
            fixed(m.d_eq, 4),
            fixed(m.a, 4),
            fixed(m.b, 4),
            fixed(m.c, 4),
            m.fer,
            m.sphericity,
            m.angularity,
            m.convexity
        )?;
    }
    outln!("lengths in {u}; a <= b <= c: Feret box on the convex hull's principal axes")?;
    Ok(())
}
