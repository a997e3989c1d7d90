//! Real-time pacing on absolute deadlines of the monotonic clock, and latency statistics.
//!
//! [`Pacer`] sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` until each deadline
//! `start + k * period` (no drift: a late wake-up does not shift later deadlines), optionally
//! spinning for the last microseconds, and records how late each wake-up was. A period whose
//! wake-up comes after the *next* deadline is a deadline miss; missed deadlines are skipped,
//! not caught up in a burst.

use hdrhistogram::Histogram;
use std::time::Duration;

/// Nanoseconds on `CLOCK_MONOTONIC`.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC` (returns early only on a signal).
fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as _,
        tv_nsec: (deadline_ns % 1_000_000_000) as _,
    };
    // SAFETY: valid timespec, no remainder pointer is needed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Asks the kernel to wake this thread within 1 ns of its timers instead of the default 50 us
/// slack (`PR_SET_TIMERSLACK`). Harmless if refused.
pub fn tighten_timer_slack() {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes an unsigned long value and nothing else.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

/// Runs this thread under `SCHED_FIFO` at `priority` (1-99) and locks the process's memory
/// (`mlockall`), as a real-time loop on Linux should; needs root or `CAP_SYS_NICE`.
pub fn set_realtime_priority(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscalls on the calling thread/process with a valid parameter struct.
    unsafe {
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Percentiles of a latency distribution (microseconds, as floats).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Percentiles {
    /// Number of samples.
    pub samples: u64,
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest sample.
    pub max_us: f64,
}

/// A latency histogram in nanoseconds (1 ns .. 100 s, 3 significant digits).
#[derive(Clone, Debug)]
pub struct Latency(Histogram<u64>);

impl Default for Latency {
    fn default() -> Self {
        Self(Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("constant, valid bounds"))
    }
}

impl Latency {
    /// Records one sample (clamped into the histogram's range).
    pub fn record_ns(&mut self, ns: u64) {
        self.0.saturating_record(ns.max(1));
    }

    /// Records one duration.
    pub fn record(&mut self, d: Duration) {
        self.record_ns(d.as_nanos().min(u128::from(u64::MAX)) as u64);
    }

    /// Number of samples.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether no sample was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The percentiles (all zero without samples).
    pub fn percentiles(&self) -> Percentiles {
        if self.0.is_empty() {
            return Percentiles::default();
        }
        let us = |q: f64| self.0.value_at_quantile(q) as f64 / 1000.0;
        Percentiles {
            samples: self.0.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: self.0.max() as f64 / 1000.0,
        }
    }
}

/// Statistics of a [`Pacer`].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PacerReport {
    /// Control period (microseconds).
    pub period_us: u64,
    /// Periods run.
    pub periods: u64,
    /// Wake-ups later than the following deadline (that period's work could not be on time).
    pub deadline_misses: u64,
    /// Deadlines skipped after misses.
    pub skipped_deadlines: u64,
    /// How late each wake-up was after its deadline.
    pub wake_latency: Percentiles,
    /// `|interval between consecutive wake-ups - period|`.
    pub period_jitter: Percentiles,
}

/// Fixed-rate loop timing on absolute monotonic deadlines.
#[derive(Clone, Debug)]
pub struct Pacer {
    period_ns: u64,
    spin_ns: u64,
    start_ns: u64,
    next_ns: u64,
    last_wake_ns: Option<u64>,
    periods: u64,
    misses: u64,
    skipped: u64,
    lateness: Latency,
    jitter: Latency,
}

impl Pacer {
    /// A pacer with its first deadline one period from now; the last `spin` before each
    /// deadline is busy-waited instead of slept (0: sleep only).
    pub fn new(period: Duration, spin: Duration) -> Self {
        let now = monotonic_ns();
        let period_ns = period.as_nanos().max(1) as u64;
        Self {
            period_ns,
            spin_ns: spin.as_nanos() as u64,
            start_ns: now,
            next_ns: now + period_ns,
            last_wake_ns: None,
            periods: 0,
            misses: 0,
            skipped: 0,
            lateness: Latency::default(),
            jitter: Latency::default(),
        }
    }

    /// Time of the current deadline since the pacer started (microseconds): the controller
    /// clock of this period.
    pub fn deadline_us(&self) -> u64 {
        (self.next_ns - self.start_ns) / 1000
    }

    /// Sleeps until the next deadline, records the lateness, and schedules the following one.
    /// Returns the time of the deadline just reached since the start (microseconds).
    pub fn wait(&mut self) -> u64 {
        let deadline = self.next_ns;
        if self.spin_ns > 0 {
            let sleep_to = deadline.saturating_sub(self.spin_ns);
            if monotonic_ns() < sleep_to {
                sleep_until_ns(sleep_to);
            }
            while monotonic_ns() < deadline {
                std::hint::spin_loop();
            }
        } else {
            while monotonic_ns() < deadline {
                sleep_until_ns(deadline);
            }
        }
        let wake = monotonic_ns();
        self.lateness.record_ns(wake - deadline);
        if let Some(last) = self.last_wake_ns {
            self.jitter
                .record_ns((wake - last).abs_diff(self.period_ns));
        }
        self.last_wake_ns = Some(wake);
        self.periods += 1;
        let at_us = (deadline - self.start_ns) / 1000;
        self.next_ns = deadline + self.period_ns;
        if wake >= self.next_ns {
            self.misses += 1;
            let behind = (wake - self.next_ns) / self.period_ns + 1;
            self.skipped += behind;
            self.next_ns += behind * self.period_ns;
        }
        at_us
    }

    /// The statistics so far.
    pub fn report(&self) -> PacerReport {
        PacerReport {
            period_us: self.period_ns / 1000,
            periods: self.periods,
            deadline_misses: self.misses,
            skipped_deadlines: self.skipped,
            wake_latency: self.lateness.percentiles(),
            period_jitter: self.jitter.percentiles(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pacer_keeps_absolute_deadlines() {
        let t0 = monotonic_ns();
        let mut p = Pacer::new(Duration::from_millis(2), Duration::ZERO);
        let mut at = Vec::new();
        for _ in 0..5 {
            at.push(p.wait());
        }
        let elapsed_ms = (monotonic_ns() - t0) as f64 / 1e6;
        // deadlines are k * period unless one was missed on a loaded machine
        assert!(
            at.windows(2)
                .all(|w| w[1] > w[0] && (w[1] - w[0]) % 2000 == 0),
            "{at:?}"
        );
        assert!(
            elapsed_ms >= 10.0,
            "five 2 ms periods cannot end before 10 ms: {elapsed_ms}"
        );
        let r = p.report();
        assert_eq!(r.periods, 5);
        assert_eq!(r.wake_latency.samples, 5);
        assert_eq!(r.period_jitter.samples, 4);
        assert!(r.wake_latency.max_us >= r.wake_latency.p50_us);
    }

    #[test]
    fn a_late_wake_up_counts_a_miss_and_skips() {
        let mut p = Pacer::new(Duration::from_millis(1), Duration::ZERO);
        p.wait();
        std::thread::sleep(Duration::from_millis(5));
        let before = p.deadline_us();
        p.wait(); // the deadline was long gone: returns at once
        let r = p.report();
        assert!(r.deadline_misses >= 1 && r.skipped_deadlines >= 3, "{r:?}");
        assert!(p.deadline_us() > before + 3000);
    }

    #[test]
    fn latency_percentiles() {
        let mut l = Latency::default();
        assert_eq!(l.percentiles(), Percentiles::default());
        for us in 1..=1000u64 {
            l.record(Duration::from_micros(us));
        }
        let p = l.percentiles();
        assert_eq!(p.samples, 1000);
        assert!((p.p50_us - 500.0).abs() < 1.0, "{p:?}");
        assert!((p.p99_us - 990.0).abs() < 2.0, "{p:?}");
        assert!((p.max_us - 1000.0).abs() < 1.0, "{p:?}");
    }
}
