//! Number arguments of the command lines (`hyq` and its tools): clap's value parsers for
//! numbers that must be finite and in range, so that a value that cannot make a run is
//! refused with the reason (one line, exit 2) before anything runs or is written.

use std::fmt::Display;
use std::str::FromStr;

/// The most templates a command generates or collects: 10 million, about 9 GB of heights
/// (more is refused at once rather than aborting when the memory runs out).
pub const MAX_TEMPLATES: u64 = 10_000_000;

/// `s` as a number that passes `ok`, else the reason ("'s' must be {what}").
pub fn number<T>(s: &str, ok: impl Fn(f64) -> bool, what: &str) -> Result<T, String>
where
    T: FromStr + Into<f64> + Copy,
    T::Err: Display,
{
    match s.parse::<T>() {
        Ok(v) if ok(v.into()) => Ok(v),
        Ok(_) => Err(format!("'{s}' must be {what}")),
        Err(e) => Err(format!("'{s}': {e}")),
    }
}

/// Any finite number (a velocity, a logit, a position).
pub fn finite(s: &str) -> Result<f64, String> {
    number(s, f64::is_finite, "a finite number")
}

/// A finite number, as an f32 (one past f32's range is not finite there).
pub fn finite_f32(s: &str) -> Result<f32, String> {
    number(s, f64::is_finite, "a finite number")
}

/// A finite number above 0 (a rate, a step, an interval).
pub fn positive(s: &str) -> Result<f64, String> {
    number(s, |v| v.is_finite() && v > 0.0, "a finite number above 0")
}

/// A run's simulated length, s: more than 0 and at most 3600 (a run keeps every 1 ms step).
pub fn duration(s: &str) -> Result<f64, String> {
    number(s, |v| v > 0.0 && v <= 3600.0, "a run's length: more than 0 and at most 3600 s")
}

/// A finite weight, 0 or more, as an f32.
pub fn weight(s: &str) -> Result<f32, String> {
    number(s, |v| v.is_finite() && v >= 0.0, "a finite weight, 0 or more")
}

/// A whole number, 1 or more (epochs, a batch, a limit).
pub fn one_or_more<T: TryFrom<u64>>(s: &str) -> Result<T, String> {
    match s.parse::<u64>() {
        Ok(n) if n >= 1 => T::try_from(n).map_err(|_| format!("'{s}' is too large")),
        Ok(_) => Err(format!("'{s}' must be a whole number, 1 or more")),
        Err(e) => Err(format!("'{s}': {e}")),
    }
}

/// A count of templates: 1 to [`MAX_TEMPLATES`].
pub fn templates<T: TryFrom<u64>>(s: &str) -> Result<T, String> {
    count(s, 1)
}

/// A count of templates that may be 0 (a part that can be left out).
pub fn templates_or_none(s: &str) -> Result<u64, String> {
    count(s, 0)
}

fn count<T: TryFrom<u64>>(s: &str, least: u64) -> Result<T, String> {
    let n = s.parse::<u64>().map_err(|e| format!("'{s}': {e}"))?;
    let refused = || format!("'{s}' must be a count of templates from {least} to {MAX_TEMPLATES}");
    if !(least..=MAX_TEMPLATES).contains(&n) {
        return Err(refused());
    }
    T::try_from(n).map_err(|_| refused())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_outside_their_range_are_refused_with_the_reason() {
        assert_eq!(positive("0.5"), Ok(0.5));
        for bad in ["NaN", "inf", "-1", "0"] {
            assert!(positive(bad).unwrap_err().contains("a finite number above 0"), "{bad}");
        }
        assert!(positive("x").unwrap_err().starts_with("'x': "));
        assert_eq!(finite("-3"), Ok(-3.0));
        assert!(finite("-inf").is_err() && finite("NaN").is_err());
        assert!(finite_f32("1e39").is_err(), "past f32's range");
        assert_eq!(weight("0"), Ok(0.0));
        assert!(weight("-0.1").is_err() && weight("NaN").is_err());
        assert_eq!((templates::<u64>("1"), templates::<usize>("10000000"), templates_or_none("0")), (Ok(1), Ok(10_000_000), Ok(0)));
        assert!(templates::<u64>("0").is_err() && templates::<u64>("10000001").unwrap_err().contains("from 1 to 10000000"));
        assert!(templates::<u64>("-1").is_err() && templates::<u64>("1e3").is_err());
        assert_eq!(one_or_more::<usize>("3"), Ok(3));
        assert!(one_or_more::<usize>("0").unwrap_err().contains("1 or more") && one_or_more::<usize>("-2").is_err());
        assert_eq!(duration("3600"), Ok(3600.0));
        assert!(duration("0").is_err() && duration("NaN").is_err() && duration("3600.5").is_err());
    }
}
