//! Text of values shown in error messages.

/// `s` with every stand-alone decimal number longer than 20 characters written in shortest
/// scientific form: Rust prints an `f64` of 1e300 as 301 digits and 1e-300 as 302, which
/// buries the rest of a one-line error. A number of ordinary length is left as it was
/// written, and so is a digit run inside a word or name (`site_20240612083015123456789`,
/// `w123...`): only runs with no letter, digit or `_` on either side are rewritten.
pub fn compact_numbers(s: &str) -> String {
    const LONG: usize = 20;
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = String::with_capacity(s.len().min(256));
    let mut rest = s;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        let (before, from) = rest.split_at(start);
        out.push_str(before);
        // The run: digits with at most one '.' between digits.
        let mut len = 0;
        let mut dot = false;
        let bytes = from.as_bytes();
        while let Some(&b) = bytes.get(len) {
            let more = match b {
                b'0'..=b'9' => true,
                b'.' if !dot && bytes.get(len + 1).is_some_and(u8::is_ascii_digit) => {
                    dot = true;
                    true
                }
                _ => false,
            };
            if !more {
                break;
            }
            len += 1;
        }
        let (number, after) = from.split_at(len);
        // What precedes the run is what has been written so far.
        let alone = !out.chars().next_back().is_some_and(|c| word(c) || c == '.')
            && !after.chars().next().is_some_and(word);
        match number.parse::<f64>() {
            Ok(x) if alone && number.len() > LONG => out.push_str(&format!("{x:e}")),
            _ => out.push_str(number),
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::compact_numbers;

    #[test]
    fn only_long_stand_alone_numbers_are_rewritten() {
        let big = format!("[{}, {}]", 1e300, -2.5e-300);
        assert_eq!(compact_numbers(&big), "[1e300, -2.5e-300]");
        assert_eq!(
            compact_numbers(&format!("sieve size {} mm.", 1e30)),
            "sieve size 1e30 mm."
        );
        assert_eq!(compact_numbers(&format!("size {}.", 1e30)), "size 1e30.");
        for same in [
            "[0.3, 5]",
            "spp 65536",
            "fi7 at 0.000123",
            "1.2.3",
            "",
            "s00001-fi39",
            "gradation 'site_20240612083015123456789'",
            "\"w123456789012345678901234\"",
            "v2.123456789012345678901234",
        ] {
            assert_eq!(compact_numbers(same), same);
        }
        assert_eq!(compact_numbers(&u64::MAX.to_string()), u64::MAX.to_string());
    }
}
