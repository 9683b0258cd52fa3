//! The statistics of a study: success rates with Wilson score intervals, the exact
//! McNemar test of two modes on the same samples, and rates binned by a factor.

use serde::Serialize;

/// z of a two-sided 95 % interval.
pub const Z95: f64 = 1.959_963_984_540_054;

/// A success rate and its Wilson score 95 % interval (Wilson 1927; good at small n and
/// near 0 or 1, where the normal approximation fails).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Rate {
    pub successes: u64,
    pub n: u64,
    pub rate: f64,
    pub low: f64,
    pub high: f64,
}

/// As the tables show it: "88.0 % [84.9, 90.6]" (the rate and its interval, in %).
impl std::fmt::Display for Rate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.1} % [{:.1}, {:.1}]", self.rate * 100.0, self.low * 100.0, self.high * 100.0)
    }
}

pub fn wilson(successes: u64, n: u64) -> Rate {
    if n == 0 {
        return Rate { successes, n, rate: f64::NAN, low: f64::NAN, high: f64::NAN };
    }
    let (k, n_f, z) = (successes as f64, n as f64, Z95);
    let p = k / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    Rate { successes, n, rate: p, low: (centre - half).max(0.0), high: (centre + half).min(1.0) }
}

/// Two modes on the same samples: `b` pairs where only the first succeeded, `c` where
/// only the second did, and the exact (binomial) McNemar two-sided p-value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct McNemar {
    pub pairs: u64,
    pub only_first: u64,
    pub only_second: u64,
    pub p_value: f64,
}

/// The exact McNemar test: under no difference, each discordant pair is a fair coin, so
/// p = min(1, 2 P[X <= min(b, c)]) with X ~ Binomial(b + c, 1/2).
pub fn mcnemar(first: &[bool], second: &[bool]) -> McNemar {
    let pairs = first.len().min(second.len()) as u64;
    let b = first.iter().zip(second).filter(|(a, s)| **a && !**s).count() as u64;
    let c = first.iter().zip(second).filter(|(a, s)| !**a && **s).count() as u64;
    McNemar { pairs, only_first: b, only_second: c, p_value: exact_two_sided(b, c) }
}

fn exact_two_sided(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    // Sum the binomial(n, 1/2) tail in logs: n may be in the thousands.
    let ln_half_n = n as f64 * 0.5f64.ln();
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=b.min(c) {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_choose + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

/// The success rate in one bin of a factor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Bin {
    pub low: f64,
    pub high: f64,
    pub centre: f64,
    pub rate: Rate,
}

/// Success against a factor: `bins` equal-width bins over the values' range (one bin per
/// value when the factor takes few distinct values, as counts do).
pub fn binned(points: &[(f64, bool)], bins: usize) -> Vec<Bin> {
    let mut values: Vec<f64> = points.iter().map(|p| p.0).filter(|x| x.is_finite()).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    if values.is_empty() || bins == 0 {
        return Vec::new();
    }
    if values.len() <= bins {
        return values
            .iter()
            .map(|&v| {
                let hits: Vec<bool> = points.iter().filter(|p| p.0 == v).map(|p| p.1).collect();
                Bin { low: v, high: v, centre: v, rate: wilson(hits.iter().filter(|h| **h).count() as u64, hits.len() as u64) }
            })
            .collect();
    }
    let (lo, hi) = (values[0], values[values.len() - 1]);
    let width = (hi - lo) / bins as f64;
    (0..bins)
        .map(|i| {
            let (a, b) = (lo + width * i as f64, lo + width * (i + 1) as f64);
            let last = i + 1 == bins;
            let hits: Vec<bool> = points.iter().filter(|p| p.0 >= a && (p.0 < b || (last && p.0 <= b))).map(|p| p.1).collect();
            Bin { low: a, high: b, centre: (a + b) / 2.0, rate: wilson(hits.iter().filter(|h| **h).count() as u64, hits.len() as u64) }
        })
        .filter(|b| b.rate.n > 0)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_published_values() {
        // Newcombe (1998), table I: 81/263 -> 0.2553 .. 0.3662.
        let r = wilson(81, 263);
        assert!((r.low - 0.2553).abs() < 5e-4 && (r.high - 0.3662).abs() < 5e-4, "{r:?}");
        // 0/10 -> 0 .. 0.2775; 10/10 -> 0.7225 .. 1.
        let r = wilson(0, 10);
        assert!(r.low == 0.0 && (r.high - 0.2775).abs() < 5e-4, "{r:?}");
        let r = wilson(10, 10);
        assert!((r.low - 0.7225).abs() < 5e-4 && (r.high - 1.0).abs() < 1e-12, "{r:?}");
        assert!(wilson(0, 0).rate.is_nan());
    }

    #[test]
    fn mcnemar_is_the_exact_binomial_test() {
        // b = 1, c = 9: 2 * (1 + 10) / 1024 = 0.021484375.
        let first: Vec<bool> = [vec![true; 1], vec![false; 9], vec![true; 5]].concat();
        let second: Vec<bool> = [vec![false; 1], vec![true; 9], vec![true; 5]].concat();
        let m = mcnemar(&first, &second);
        assert_eq!((m.pairs, m.only_first, m.only_second), (15, 1, 9));
        assert!((m.p_value - 0.021484375).abs() < 1e-12, "{m:?}");
        assert_eq!(mcnemar(&first, &first).p_value, 1.0);
        // Symmetric, and stable for thousands of pairs.
        assert_eq!(exact_two_sided(9, 1), exact_two_sided(1, 9));
        let p = exact_two_sided(1000, 1050);
        assert!((p - 0.279147).abs() < 1e-5, "{p}");
    }

    #[test]
    fn bins_cover_every_point_once() {
        let pts: Vec<(f64, bool)> = (0..100).map(|i| (i as f64 / 99.0, i % 3 == 0)).collect();
        let b = binned(&pts, 4);
        assert_eq!(b.iter().map(|b| b.rate.n).sum::<u64>(), 100);
        assert_eq!(b.iter().map(|b| b.rate.successes).sum::<u64>(), 34);
        let counts: Vec<(f64, bool)> = (0..30).map(|i| ((i % 3) as f64 + 1.0, i % 2 == 0)).collect();
        let b = binned(&counts, 5);
        assert_eq!(b.iter().map(|b| b.centre).collect::<Vec<_>>(), vec![1.0, 2.0, 3.0]);
    }
}
