//! Text of values shown in error messages.

/// `s` with every decimal number longer than 20 characters written in shortest scientific
/// form: Rust prints an `f64` of 1e300 as 301 digits and 1e-300 as 302, which buries the rest
/// of a one-line error. A number of ordinary length is left exactly as it was written.
pub fn compact_numbers(s: &str) -> String {
    const LONG: usize = 20;
    let mut out = String::with_capacity(s.len().min(256));
    let mut rest = s;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        let (before, from) = rest.split_at(start);
        out.push_str(before);
        let len = from
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(from.len());
        let (number, after) = from.split_at(len);
        match number.parse::<f64>() {
            Ok(x) if number.len() > LONG => out.push_str(&format!("{x:e}")),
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
    fn only_long_numbers_are_rewritten() {
        let big = format!("[{}, {}]", 1e300, -2.5e-300);
        assert_eq!(compact_numbers(&big), "[1e300, -2.5e-300]");
        for same in [
            "[0.3, 5]",
            "spp 65536",
            "fi7 at 0.000123",
            "1.2.3",
            "",
            "s00001-fi39",
        ] {
            assert_eq!(compact_numbers(same), same);
        }
        assert_eq!(compact_numbers(&u64::MAX.to_string()), u64::MAX.to_string());
    }
}
