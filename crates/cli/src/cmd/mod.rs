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

use anyhow::Context as _;

/// The first 4 KiB of `path` (all of a shorter file): enough to tell what an existing output is
/// before writing over it, without reading all of it.
pub(crate) fn file_head(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Read as _;
    let mut head = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(4096).read_to_end(&mut head))
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(head)
}
