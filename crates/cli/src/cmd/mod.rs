//! One module per subcommand: its clap arguments and a `run` that calls the library.

pub mod busy;
pub mod coco;
pub mod eval;
pub mod generate;
pub mod gradation;
pub mod morph;
pub mod pile;
pub mod render;
pub mod report;
pub mod shapes;
