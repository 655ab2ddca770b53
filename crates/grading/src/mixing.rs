//! Fouled mixes: "clean gradation X fouled to FI = F with fines gradation G", mixed by mass.

use crate::error::GradingError;
use crate::gradation::Gradation;
use crate::sieve::{COARSE_LIMIT_M, SIEVES};

/// Default fines exponent: a Talbot curve P = (d / 9.5 mm)^0.5.
pub const DEFAULT_TALBOT_EXPONENT: f64 = 0.5;

/// The Talbot (Fuller) curve P = 100 (d / d_max)^n below `d_max`, sampled at the standard
/// sieves (the pan holds what passes 0.075 mm).
pub fn talbot(d_max: f64, n: f64) -> Result<Gradation, GradingError> {
    if !(n.is_finite() && n > 0.0) {
        return Err(GradingError::Invalid {
            name: format!("talbot{n}"),
            problem: format!("Talbot exponent must be a positive number, got {n}"),
        });
    }
    let points = SIEVES
        .iter()
        .filter(|s| s.size < d_max * 0.999)
        .map(|s| (s.size, 100.0 * (s.size / d_max).powf(n)))
        .chain(std::iter::once((d_max, 100.0)))
        .collect();
    Gradation::new(format!("talbot{n}"), points)
}

/// `clean` fouled with `fines` (a gradation of material passing 3/8 in.) to Selig FI `target`:
/// P = (1 - w) P_clean + w P_fines with the mass fraction w that gives FI = target exactly
/// (FI is linear in w).
pub fn fouled(
    clean: &Gradation,
    fines: &Gradation,
    target: f64,
) -> Result<Gradation, GradingError> {
    let unreachable = |reason: String| GradingError::Unreachable {
        clean: clean.name.clone(),
        target,
        reason,
    };
    if fines.top_size() > COARSE_LIMIT_M * 1.001 {
        return Err(unreachable(format!(
            "fines gradation '{}' reaches {} mm; fines must pass 9.5 mm",
            fines.name,
            fines.top_size() * 1e3
        )));
    }
    let fc = clean.indices().fi;
    let ff = fines.indices().fi;
    if !(target.is_finite()) || target < fc || target > ff {
        return Err(unreachable(format!(
            "FI must lie between the clean gradation's {fc:.2} and the pure fines' {ff:.2}"
        )));
    }
    let w = (target - fc) / (ff - fc);
    let mut sizes: Vec<f64> = clean
        .points
        .iter()
        .chain(fines.points.iter())
        .map(|p| p.0)
        .chain(SIEVES.iter().map(|s| s.size))
        .collect();
    sizes.sort_by(f64::total_cmp);
    sizes.dedup();
    let points = sizes
        .into_iter()
        .map(|s| {
            (
                s,
                ((1.0 - w) * clean.passing(s) + w * fines.passing(s)).min(100.0),
            )
        })
        .collect();
    Gradation::new(
        format!("{}+fi{}+{}", clean.name, fmt_num(target), fines.name),
        points,
    )
}

fn fmt_num(x: f64) -> String {
    if x.fract() == 0.0 {
        format!("{x:.0}")
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::preset;

    #[test]
    fn arema_fouled_to_fi25_reports_fi25() {
        for clean in ["arema4a", "arema24", "arema3", "arema5"] {
            let fines = talbot(COARSE_LIMIT_M, DEFAULT_TALBOT_EXPONENT).unwrap();
            let g = fouled(&preset(clean).unwrap(), &fines, 25.0).unwrap();
            assert!(
                (g.indices().fi - 25.0).abs() <= 0.5,
                "{clean}: {}",
                g.indices().fi
            );
        }
    }

    #[test]
    fn impossible_fouling_is_refused() {
        let fines = talbot(COARSE_LIMIT_M, 0.5).unwrap();
        let e = fouled(&preset("arema4a").unwrap(), &fines, 95.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("arema4a") && e.contains("95"), "{e}");
        assert!(talbot(COARSE_LIMIT_M, -1.0).is_err());
    }
}
