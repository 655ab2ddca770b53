//! Deserialising values that come without source text to point into (a config dict or a list
//! of detections handed over from Python): a parser's line and column mean nothing there, so
//! errors are led by the key path instead.

use std::fmt::Display;

/// `T` from `d`, or the error led by the key path where it happened
/// (`render.spp: invalid type: string "a", expected u32`); at the top level, the error alone.
pub fn with_path<'de, D, T>(d: D) -> Result<T, String>
where
    D: serde::Deserializer<'de>,
    D::Error: Display,
    T: serde::Deserialize<'de>,
{
    serde_path_to_error::deserialize(d).map_err(|e| {
        let path = e.path().to_string();
        if path == "." {
            e.inner().to_string()
        } else {
            format!("{path}: {}", e.inner())
        }
    })
}
