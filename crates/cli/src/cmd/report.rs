//! `ballast-synth report DATASET [--out report.html]`: one self-contained HTML page (figures
//! embedded, and written as PNGs beside it) about a generated dataset folder.

use std::path::PathBuf;

use anyhow::Context;

/// Write the HTML report of a dataset.
#[derive(clap::Args)]
pub struct Args {
    /// The dataset folder (with dataset.json, scenes/, coco/).
    dataset: PathBuf,
    /// Output page; default DATASET/report.html. Figures go to <stem>_files/ beside it.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        !args.dataset.is_file(),
        "{}: a file, not a dataset folder (one with dataset.json, scenes/, coco/)",
        args.dataset.display()
    );
    let out = args.out.unwrap_or_else(|| args.dataset.join("report.html"));
    // Checked first: the figures are written before the page.
    anyhow::ensure!(
        !out.is_dir(),
        "--out {}: a folder; name the page's file (e.g. {})",
        out.display(),
        out.join("report.html").display()
    );
    // `--out DATASET/dataset.json` (or a scene's scene.json, a photo) replaced it with HTML and
    // ruined the dataset: only a page of its own kind is written over.
    let html = out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("html") || e.eq_ignore_ascii_case("htm"));
    anyhow::ensure!(
        html,
        "--out {}: the report is an HTML page; name a .html file",
        out.display()
    );
    if out.exists() {
        anyhow::ensure!(
            String::from_utf8_lossy(&super::file_head(&out)?).contains(ballast_report::TITLE_TAG),
            "--out {}: exists and is not a ballast-synth report; name another file (it is left \
             as it is)",
            out.display()
        );
    }
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let r = ballast_report::write_report(&args.dataset, &out)
        .with_context(|| format!("writing the report of {}", args.dataset.display()))?;
    eprintln!("{} ({} figures)", r.html.display(), r.figures.len());
    Ok(())
}
