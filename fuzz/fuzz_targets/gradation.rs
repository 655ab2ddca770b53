//! Gradation TOML files (`from_file`), and the same text as a command-line gradation name
//! (preset or `clean+fi<F>+talbot<n>` mix expression).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = ballast_fuzz::put("gradation.toml", data);
    if let Ok(g) = ballast_grading::spec::from_file(&path) {
        let _ = (g.indices(), g.at_sieves(), g.coarse_median());
    }
    if let Ok(name) = std::str::from_utf8(data) {
        // A name ending in .toml would read a file; the file form is covered just above.
        if !name.trim().to_ascii_lowercase().ends_with(".toml") {
            let _ = ballast_grading::spec::resolve_name(name, ballast_fuzz::scratch());
        }
    }
});
