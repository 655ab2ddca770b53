//! `ballast-synth`: the thin binary over [`ballast_cli::run`].

fn main() {
    std::process::exit(ballast_cli::run(std::env::args_os()));
}
