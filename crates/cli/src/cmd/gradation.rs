//! `ballast-synth gradation show NAME [--json] [--plot FILE.png|svg]`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ballast_grading::{spec::resolve_name, Gradation, SIEVES};

/// Inspect gradations.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand)]
enum Action {
    /// Print the sieve table and fouling indices of a gradation: a preset (fi7, fi14, fi23,
    /// fi30, fi39, arema24, arema25, arema3, arema4a, arema4, arema5), a fouled mix
    /// (`arema4a+fi25`, `arema4a+fi25+talbot0.4`) or a TOML file.
    Show {
        /// Preset, mix expression or path to a .toml gradation.
        name: String,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Also draw the curve to this .png or .svg file.
        #[arg(long, value_name = "FILE")]
        plot: Option<PathBuf>,
    },
    /// List the built-in gradations with their fouling indices.
    List,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.action {
        Action::Show { name, json, plot } => {
            let g = resolve_name(&name, Path::new("."))?;
            if let Some(p) = &plot {
                ballast_grading::plot::plot_curves(p, &g.name, &[&g])
                    .with_context(|| format!("drawing gradation '{}'", g.name))?;
            }
            if json {
                outln!("{}", serde_json::to_string_pretty(&g.to_json())?)?;
            } else {
                print_table(&g)?;
            }
            Ok(())
        }
        Action::List => {
            outln!("{:<10} {:>8} {:>8}  class", "name", "FI", "FI(9.5)")?;
            for n in ballast_grading::presets::names() {
                let i = ballast_grading::presets::preset(n)?.indices();
                outln!(
                    "{n:<10} {:>8.2} {:>8.2}  {}",
                    i.fi,
                    i.fi_9_5,
                    i.class.label()
                )?;
            }
            Ok(())
        }
    }
}

fn print_table(g: &Gradation) -> anyhow::Result<()> {
    outln!("gradation {}", g.name)?;
    outln!(
        "{:<10} {:>9} {:>10} {:>10}",
        "sieve",
        "size mm",
        "% passing",
        "% retained"
    )?;
    let mut above = 100.0;
    for s in SIEVES {
        let p = g.passing(s.size);
        outln!(
            "{:<10} {:>9.3} {:>10.2} {:>10.2}",
            s.label,
            s.size * 1e3,
            p,
            above - p
        )?;
        above = p;
    }
    outln!("{:<10} {:>9} {:>10} {:>10.2}", "pan", "", "", above)?;
    let i = g.indices();
    outln!()?;
    outln!(
        "fouling index FI = P4.75 + P0.075     {:>7.2}  ({})",
        i.fi,
        i.class.label()
    )?;
    outln!("3/8 in. variant  = P9.5 + P0.075      {:>7.2}", i.fi_9_5)?;
    outln!(
        "void contamination, solid volume      {:>7.2} %",
        i.void_contamination_solid
    )?;
    outln!(
        "void contamination, bulk / voids      {:>7.2} %  (fines porosity {}, coarse porosity {})",
        i.void_contamination_bulk,
        i.fines_porosity,
        i.coarse_porosity
    )?;
    if let Some(d) = g.coarse_median() {
        outln!("median coarse size                    {:>7.2} mm", d * 1e3)?;
    }
    Ok(())
}
