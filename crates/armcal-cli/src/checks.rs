//! Option values checked as they are parsed: clap names the option in the error
//! (`invalid value 'nan' for '--sigma-mm <SIGMA_MM>': …`), so nothing absurd reaches a stage.

/// Largest number of simulated robots or demo arms: each is a full dataset and calibration.
pub const MAX_ROBOTS: usize = 1000;
/// Largest number of measurements per dataset (simulate, demo): a million rows is ~100 MB of CSV.
pub const MAX_MEASUREMENTS: usize = 1_000_000;
/// Largest number of planner candidates: each is a Jacobian held in memory.
pub const MAX_CANDIDATES: usize = 1_000_000;
/// Largest plan: more poses than any capture takes in a day (about 10 a minute).
pub const MAX_POSES: usize = 100_000;
/// Largest number of grasp placements (each is a full grasp, lift and park per model).
pub const MAX_ATTEMPTS: usize = 10_000;
/// Largest number of rendered demo frames per arm.
pub const MAX_FRAMES: usize = 100_000;
/// Most gradient steps of the seed's method (its curve keeps one entry a step).
pub const MAX_STEPS: usize = 10_000_000;
/// Largest distance or position given in millimetres (100 m: far beyond any bench).
pub const MAX_MM: f64 = 100_000.0;
/// Largest length tolerance or noise level, millimetres (a metre).
pub const MAX_TOL_MM: f64 = 1000.0;
/// Largest angle tolerance, degrees.
pub const MAX_TOL_DEG: f64 = 180.0;
/// Largest joint gain tolerance, percent (a gain must stay positive).
pub const MAX_GAIN_TOL_PERCENT: f64 = 50.0;

/// Largest image side, pixels (a 16K frame).
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// An image size `WxH` in pixels, each side 1 to [`MAX_IMAGE_SIDE_PX`].
pub fn image_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected WxH, e.g. 640x480"))?;
    let side = |v: &str| -> Result<u32, String> {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|p| (1..=MAX_IMAGE_SIDE_PX).contains(p))
            .ok_or_else(|| {
                format!("`{s}`: each side is a whole number of pixels, 1 to {MAX_IMAGE_SIDE_PX}")
            })
    };
    Ok((side(w)?, side(h)?))
}

fn number(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number"))
    }
}

/// A parser of finite numbers `v` with `ok(v, max)`; others are refused as out of `range(max)`.
fn ranged(
    max: f64,
    ok: fn(f64, f64) -> bool,
    range: fn(f64) -> String,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    move |s| {
        let v = number(s)?;
        if ok(v, max) {
            Ok(v)
        } else {
            Err(format!("{v} is out of range ({})", range(max)))
        }
    }
}

/// A finite number with magnitude at most `max`.
pub fn finite_within(max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    ranged(max, |v, m| v.abs() <= m, |m| format!("at most ±{m}"))
}

/// A number in `0..=max`.
pub fn non_negative(max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    ranged(max, |v, m| (0.0..=m).contains(&v), |m| format!("0 to {m}"))
}

/// A number in `0 < v <= max`.
pub fn positive(max: f64) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync {
    ranged(
        max,
        |v, m| v > 0.0 && v <= m,
        |m| format!("greater than 0, at most {m}"),
    )
}

/// A fraction in `0 <= v < 1`.
pub fn fraction(s: &str) -> Result<f64, String> {
    let v = number(s)?;
    if (0.0..1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{v} is not a fraction from 0 up to (not including) 1"
        ))
    }
}

/// A count in `lo..=hi`.
pub fn count(lo: usize, hi: usize) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync {
    move |s| {
        let v: usize = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} is out of range ({lo} to {hi})"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_values_are_refused_and_sane_ones_pass() {
        assert!(positive(10.0)("0").is_err());
        assert!(positive(10.0)("nan").is_err());
        assert!(positive(10.0)("inf").is_err());
        assert!(positive(10.0)("-1").is_err());
        assert_eq!(positive(10.0)("2.5"), Ok(2.5));
        assert!(non_negative(5.0)("1e308").is_err());
        assert_eq!(non_negative(5.0)("0"), Ok(0.0));
        assert!(fraction("1").is_err());
        assert!(fraction("-0.1").is_err());
        assert!(count(1, 10)("0").is_err());
        assert!(count(1, 10)("100000000000").is_err());
        assert_eq!(count(1, 10)("3"), Ok(3));
        assert!(finite_within(1.0)("-2").is_err());
    }
}
