//! Latency histograms and the JSON entry every measured path is reported as.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Lowest and highest value a latency histogram holds (nanoseconds): 1 ns .. 100 s.
const LOWEST_NS: u64 = 1;
const HIGHEST_NS: u64 = 100_000_000_000;
/// Significant decimal digits: values are resolved to 0.1 % (e.g. 1 ns at 1 us).
const SIGNIFICANT_DIGITS: u8 = 3;

/// A histogram of latencies in nanoseconds, 1 ns .. 100 s at 3 significant digits.
pub fn latency_histogram() -> Histogram<u64> {
    // The bounds are constants that hdrhistogram accepts (low >= 1, high >= 2 low, sigfig <= 5).
    Histogram::new_with_bounds(LOWEST_NS, HIGHEST_NS, SIGNIFICANT_DIGITS)
        .expect("constant, valid histogram bounds")
}

/// Records `ns`, clamped into the histogram's range (0 becomes 1 ns, beyond 100 s becomes 100 s).
pub fn record(h: &mut Histogram<u64>, ns: u64) {
    h.saturating_record(ns.clamp(LOWEST_NS, HIGHEST_NS));
}

/// What an [`Entry`] measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// One round trip: command out, sensor frame (or a bare payload of the same size) back.
    RoundTrip,
    /// CPU time of one controller operation (a tick, a STEP evaluation, ...).
    Controller,
    /// A figure of the closed loop in real time (period jitter, wake-up latency, ...).
    Realtime,
    /// postcard encoding or decoding of one frame.
    Serialization,
    /// The cost of the measurement itself (two clock reads).
    Overhead,
}

/// One measured distribution, as it appears in `bench.json`. All times in nanoseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Stable name, e.g. `sixbar-busy-poll`, `uds-blocking`, `controller-tick-step`.
    pub name: String,
    /// What is measured.
    pub kind: Kind,
    /// Number of recorded samples (warm-up excluded).
    pub samples: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest sample.
    pub max_ns: u64,
    /// Arithmetic mean; `null` where the source reports percentiles only (real-time loop).
    pub mean_ns: Option<f64>,
}

impl Entry {
    /// The percentiles of `h` (hdrhistogram's values: the highest value equivalent to the
    /// quantile's bucket, i.e. rounded up by at most 0.1 %). An empty histogram gives zeros.
    pub fn from_histogram(name: impl Into<String>, kind: Kind, h: &Histogram<u64>) -> Self {
        let empty = h.is_empty();
        let q = |q: f64| if empty { 0 } else { h.value_at_quantile(q) };
        Self {
            name: name.into(),
            kind,
            samples: h.len(),
            p50_ns: q(0.5),
            p90_ns: q(0.9),
            p99_ns: q(0.99),
            p999_ns: q(0.999),
            max_ns: if empty { 0 } else { h.max() },
            mean_ns: Some(h.mean()),
        }
    }

    /// From percentiles given in microseconds (as `sixbar_ipc::rt` reports them).
    pub fn from_percentiles_us(
        name: impl Into<String>,
        kind: Kind,
        p: &sixbar_ipc::rt::Percentiles,
    ) -> Self {
        let ns = |us: f64| (us * 1000.0).round().max(0.0) as u64;
        Self {
            name: name.into(),
            kind,
            samples: p.samples,
            p50_ns: ns(p.p50_us),
            p90_ns: ns(p.p90_us),
            p99_ns: ns(p.p99_us),
            p999_ns: ns(p.p999_us),
            max_ns: ns(p.max_us),
            mean_ns: None,
        }
    }

    /// Whether the numbers are consistent: samples present, percentiles non-decreasing,
    /// and every percentile positive.
    pub fn is_sane(&self) -> bool {
        self.samples > 0
            && self.p50_ns > 0
            && self.p50_ns <= self.p90_ns
            && self.p90_ns <= self.p99_ns
            && self.p99_ns <= self.p999_ns
            && self.p999_ns <= self.max_ns
            && self.mean_ns.is_none_or(f64::is_finite)
    }
}

/// Points `(latency_ns, cumulative fraction)` of the empirical CDF of `h`, one per distinct
/// recorded bucket, ending at `(max, 1.0)`.
pub fn cdf_points(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    let total = h.len();
    if total == 0 {
        return Vec::new();
    }
    let mut seen = 0u64;
    let mut out = Vec::new();
    for v in h.iter_recorded() {
        seen += v.count_at_value();
        out.push((
            h.highest_equivalent(v.value_iterated_to()) as f64,
            seen as f64 / total as f64,
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entry_percentiles_of_a_uniform_distribution() {
        let mut h = latency_histogram();
        for ns in 1..=10_000u64 {
            record(&mut h, ns);
        }
        let e = Entry::from_histogram("x", Kind::RoundTrip, &h);
        assert_eq!(e.samples, 10_000);
        // within hdrhistogram's 0.1 % resolution
        assert!((4_995..=5_010).contains(&e.p50_ns), "{e:?}");
        assert!((9_895..=9_910).contains(&e.p99_ns), "{e:?}");
        assert!((9_985..=10_010).contains(&e.p999_ns), "{e:?}");
        assert!((10_000..=10_010).contains(&e.max_ns), "{e:?}");
        assert!((e.mean_ns.unwrap() - 5_000.5).abs() < 10.0, "{e:?}");
        assert!(e.is_sane());
    }

    #[test]
    fn empty_and_out_of_range() {
        let h = latency_histogram();
        let e = Entry::from_histogram("empty", Kind::Controller, &h);
        assert_eq!((e.samples, e.p50_ns, e.max_ns), (0, 0, 0));
        assert!(!e.is_sane());
        assert!(cdf_points(&h).is_empty());

        let mut h = latency_histogram();
        record(&mut h, 0);
        record(&mut h, u64::MAX);
        assert_eq!(h.len(), 2);
        assert_eq!(h.min(), 1);
        assert!(h.max() >= HIGHEST_NS && h.max() <= HIGHEST_NS + HIGHEST_NS / 500);
    }

    #[test]
    fn cdf_is_monotone_and_ends_at_one() {
        let mut h = latency_histogram();
        for ns in [100, 100, 200, 5_000, 1_000_000] {
            record(&mut h, ns);
        }
        let pts = cdf_points(&h);
        assert_eq!(pts.len(), 4);
        assert!(
            pts.windows(2).all(|w| w[0].0 < w[1].0 && w[0].1 < w[1].1),
            "{pts:?}"
        );
        assert_eq!(pts[0].1, 0.4);
        assert_eq!(pts.last().unwrap().1, 1.0);
    }

    #[test]
    fn insane_entries_are_detected() {
        let mut e = Entry::from_histogram("x", Kind::RoundTrip, &{
            let mut h = latency_histogram();
            record(&mut h, 10);
            h
        });
        assert!(e.is_sane());
        e.p90_ns = 5;
        assert!(!e.is_sane());
    }
}
