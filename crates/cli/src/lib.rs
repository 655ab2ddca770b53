//! The `ballast-synth` command line: it parses arguments and calls the stage crates; every
//! error reaches the user as one line naming the file, field or value, with a non-zero exit.
//! A library so that the binary and the Python wheel's `ballast-synth` script run the very
//! same command line.

use clap::{Parser, Subcommand};

/// `println!` that hands a failed write to stdout (a full disk, a closed pipe) back as an
/// error, where `println!` panics.
macro_rules! outln {
    () => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock()).map_err(|e| anyhow::Error::new($crate::StdoutError(e)))
    }};
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| anyhow::Error::new($crate::StdoutError(e)))
    }};
}

mod cmd;

/// Writing the command's output to stdout failed.
#[derive(Debug)]
struct StdoutError(std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing to stdout: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

#[derive(Parser)]
#[command(
    name = "ballast-synth",
    version,
    about = "Synthetic, fully annotated datasets of railroad ballast"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate a dataset: piles, renders and every label (no arguments: a small built-in one).
    Generate(cmd::generate::Args),
    /// Morphology of mesh files (table or JSON).
    Morph(cmd::morph::Args),
    /// Build, import or inspect a particle library.
    Shapes(cmd::shapes::Args),
    /// Show a gradation (preset, AREMA, fouled mix or TOML table) with its fouling indices.
    Gradation(cmd::gradation::Args),
    /// COCO datasets: import VIA projects or label maps, merge, split, export YOLO, statistics.
    Coco(cmd::coco::Args),
    /// COCO mAP, mAR and F1 of detection files against ground truth (pycocotools-exact).
    Eval(cmd::eval::Args),
    /// Self-contained HTML report of a generated dataset folder.
    Report(cmd::report::Args),
    /// Build one settled physics pile with its fines surface, small particles and grains.
    Pile(cmd::pile::Args),
    /// Path-trace a scene file under several lightings, with exact instance-id, depth and normal passes.
    Render(cmd::render::Args),
}

/// Runs the command line `args` (the program name first) and returns the exit status: 0 on
/// success, 1 after printing `error: ...` on stderr, 75 (`EX_TEMPFAIL`) when `generate` left
/// scenes to another live process ([`cmd::generate::ScenesBusy`]), clap's status for usage
/// errors and help.
pub fn run<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return e.exit_code();
        }
    };
    let result = match cli.command {
        Command::Generate(a) => cmd::generate::run(a),
        Command::Morph(a) => cmd::morph::run(a),
        Command::Shapes(a) => cmd::shapes::run(a),
        Command::Gradation(a) => cmd::gradation::run(a),
        Command::Coco(a) => cmd::coco::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Report(a) => cmd::report::run(a),
        Command::Render(a) => cmd::render::run(a),
        Command::Pile(a) => cmd::pile::run(a),
    };
    if let Err(e) = result {
        // A reader that stopped reading (`| head`) is not an error of ours.
        let closed = e.chain().any(|c| {
            c.downcast_ref::<StdoutError>()
                .is_some_and(|s| s.0.kind() == std::io::ErrorKind::BrokenPipe)
        });
        if closed {
            return 0;
        }
        // One line: the outermost context first, then each cause.
        eprintln!("error: {e:#}");
        if e.downcast_ref::<cmd::generate::ScenesBusy>().is_some() {
            return cmd::generate::ScenesBusy::EXIT;
        }
        return 1;
    }
    0
}
