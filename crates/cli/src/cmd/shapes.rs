//! `ballast-synth shapes build|import|stats`: the particle library.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ballast_core::Unit;
use ballast_shapes::library::{LibraryStats, Spread};
use ballast_shapes::Library;

/// Build, import or inspect a particle library.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand)]
enum Action {
    /// Generate procedural crushed-rock shapes into a library folder.
    Build {
        /// Number of shapes.
        #[arg(long, default_value_t = ballast_shapes::DEFAULT_COUNT)]
        count: usize,
        /// Seed (the built-in library uses 2024).
        #[arg(long, default_value_t = ballast_shapes::BUILTIN_SEED)]
        seed: u64,
        /// Output folder (library.json, meshes/, hulls/, histograms).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Normalise scanned meshes into a library folder (same layout as `build`).
    Import {
        /// Scan files (.obj, .ply, .stl).
        #[arg(required = true, value_name = "FILE")]
        files: Vec<PathBuf>,
        /// Unit of the scans' coordinates, where a file's header declares none (a PLY or OBJ
        /// that says `unit m`, as ballast-synth's own meshes do, is read in its unit).
        #[arg(long, default_value = "mm", value_name = "mm|cm|m|in")]
        unit: Unit,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Most triangles per collision hull (refinement stops earlier once no render vertex
        /// is more than 0.5% of d_eq outside; real scans need ~300 for that).
        #[arg(long, default_value_t = ballast_shapes::procedural::MAX_HULL_FACES, value_name = "N")]
        hull_faces: usize,
    },
    /// Summarise a library folder (validates every mesh).
    Stats {
        /// Library folder.
        dir: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.action {
        Action::Build { count, seed, out } => {
            anyhow::ensure!(count > 0, "--count must be at least 1");
            anyhow::ensure!(
                count <= ballast_dataset::config::MAX_LIBRARY_SHAPES,
                "--count {count}: at most {} procedural shapes",
                ballast_dataset::config::MAX_LIBRARY_SHAPES
            );
            let lib = Library::procedural(count, seed)
                .with_context(|| format!("building {count} shapes with seed {seed}"))?;
            lib.save(&out)
                .with_context(|| format!("writing library to {}", out.display()))?;
            report(&out, &lib.stats())?;
        }
        Action::Import {
            files,
            unit,
            out,
            hull_faces,
        } => {
            anyhow::ensure!(hull_faces >= 4, "--hull-faces must be at least 4");
            let (lib, sources) = ballast_shapes::import::import_with(&files, unit, hull_faces)?;
            for s in &sources {
                if let Some(w) = ballast_core::units::unit_doubt(s.d_eq_m, s.unit) {
                    eprintln!("warning: {}: {w}", s.file);
                }
            }
            ballast_shapes::library::save_with_sources(&lib, &sources, &out)
                .with_context(|| format!("writing library to {}", out.display()))?;
            report(&out, &lib.stats())?;
        }
        Action::Stats { dir, json } => {
            let lib = Library::load(&dir)
                .with_context(|| format!("reading library {}", dir.display()))?;
            let st = lib.stats();
            if json {
                outln!("{}", serde_json::to_string_pretty(&st)?)?;
            } else {
                print_stats(&st)?;
            }
        }
    }
    Ok(())
}

fn report(out: &Path, st: &LibraryStats) -> anyhow::Result<()> {
    outln!("wrote {} shapes to {}", st.count, out.display())?;
    print_stats(st)
}

fn print_stats(st: &LibraryStats) -> anyhow::Result<()> {
    outln!("{:<34} {:>9} {:>9} {:>9}", "metric", "median", "min", "max")?;
    let row = |name: &str, s: &Spread| {
        outln!("{name:<34} {:>9.4} {:>9.4} {:>9.4}", s.median, s.min, s.max)
    };
    row("sphericity", &st.sphericity)?;
    row("flat-and-elongated ratio c/a", &st.fer)?;
    row("angularity index", &st.angularity)?;
    row("convexity V/V_hull", &st.convexity)?;
    row("render triangles", &st.mesh_triangles)?;
    row("collision hull triangles", &st.hull_triangles)?;
    row("hull excess (fraction of d_eq)", &st.hull_excess)?;
    row("hull volume / convex hull volume", &st.hull_volume_ratio)
}
