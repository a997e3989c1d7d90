//! The benchmark report: `bench.json`, and the same as Markdown tables (stdout and `bench.md`).

use crate::machine::MachineInfo;
use crate::realtime::RealtimeResult;
use crate::roundtrip::{Case, Mode, PING_BYTES, PONG_BYTES, Transport};
use crate::serialization::FrameSize;
use crate::stats::{Entry, Kind};
use serde::Serialize;
use std::fmt::Write as _;

/// The JSON schema name and version of `bench.json`.
pub const SCHEMA: &str = "sixbar-bench/1";

/// How the run was set up.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Settings {
    /// `--quick`.
    pub quick: bool,
    /// Round trips before each measurement.
    pub warmup: u64,
    /// Recorded round trips per path.
    pub samples: u64,
    /// CPU of the ping (firmware) side, if pinned.
    pub cpu_ping: Option<usize>,
    /// CPU of the echo (plant) side, if pinned.
    pub cpu_echo: Option<usize>,
    /// Bytes per message, ping side to echo side (an actuator command frame).
    pub payload_out_bytes: usize,
    /// Bytes per answer (a sensor frame).
    pub payload_back_bytes: usize,
    /// Run length of each real-time loop (seconds).
    pub realtime_duration_s: f64,
    /// SCHED_FIFO priority of the real-time loop's processes (`null`: the normal scheduler).
    pub realtime_priority: Option<i32>,
    /// `release` or `debug`: how the benchmark was compiled.
    pub build: &'static str,
}

/// Our round trip over a baseline's, measured side by side.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ratio {
    /// The sixbar path, e.g. `sixbar-busy-poll`.
    pub path: String,
    /// The baseline, e.g. `udp-busy-poll`.
    pub baseline: String,
    /// Median over median.
    pub p50: f64,
    /// 99th percentile over 99th percentile.
    pub p99: f64,
    /// 99.9th percentile over 99.9th percentile.
    pub p999: f64,
}

/// Everything one `sixbar bench` run measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchReport {
    /// [`SCHEMA`].
    pub schema: &'static str,
    /// The command line of the run.
    pub command: String,
    /// Seconds since the Unix epoch at the start.
    pub started_unix_s: u64,
    /// The machine at the start.
    pub machine: MachineInfo,
    /// Load averages at the end.
    pub load_average_end: [f64; 3],
    /// The settings.
    pub settings: Settings,
    /// One entry per measured distribution: round trips, controller costs, real-time loop
    /// figures, postcard times (see each entry's `kind`).
    pub entries: Vec<Entry>,
    /// Our round trip over each baseline of the same waiting mode.
    pub ratios: Vec<Ratio>,
    /// Counters of the closed loops in real time (their distributions are in `entries`).
    pub realtime: Vec<RealtimeResult>,
    /// In-memory and postcard sizes of the frames.
    pub frame_sizes: Vec<FrameSize>,
    /// iceoryx2 files of this run that were left behind (should be none).
    pub leftover_files: Vec<String>,
    /// Set when a section failed: the error that stopped the run. The report then holds only
    /// the sections measured before it. Absent from the JSON of a complete run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub incomplete: Option<String>,
}

impl BenchReport {
    /// The entry named `name`.
    pub fn entry(&self, name: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.name == name)
    }

    /// Computes [`BenchReport::ratios`] from the round-trip entries present.
    pub fn compute_ratios(&mut self) {
        let mut out = Vec::new();
        for mode in [Mode::BusyPoll, Mode::Blocking] {
            let ours = Case {
                transport: Transport::Sixbar,
                mode,
            }
            .name();
            let Some(o) = self.entry(&ours) else { continue };
            for t in &Transport::ALL[1..] {
                let base = Case {
                    transport: *t,
                    mode,
                }
                .name();
                if let Some(b) = self.entry(&base) {
                    let r = |x: u64, y: u64| {
                        if y == 0 {
                            f64::NAN
                        } else {
                            x as f64 / y as f64
                        }
                    };
                    out.push(Ratio {
                        path: ours.clone(),
                        baseline: base,
                        p50: r(o.p50_ns, b.p50_ns),
                        p99: r(o.p99_ns, b.p99_ns),
                        p999: r(o.p999_ns, b.p999_ns),
                    });
                }
            }
        }
        self.ratios = out;
    }

    /// The report as Markdown: machine note, then one table per section.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let m = &self.machine;
        let st = &self.settings;
        let _ = writeln!(s, "Command: `{}` ({} build)\n", self.command, st.build);
        if let Some(e) = &self.incomplete {
            let _ = writeln!(
                s,
                "**Incomplete run**: stopped by an error ({e}); only the sections below were \
                 measured.\n"
            );
        }
        let _ = writeln!(s, "Machine: {}", m.summary());
        let _ = writeln!(
            s,
            "Load average at the end: {:.2} {:.2} {:.2}; pinning: ping {}, echo {}\n",
            self.load_average_end[0],
            self.load_average_end[1],
            self.load_average_end[2],
            cpu(st.cpu_ping),
            cpu(st.cpu_echo)
        );

        let rt: Vec<_> = self
            .entries
            .iter()
            .filter(|e| e.kind == Kind::RoundTrip)
            .collect();
        if !rt.is_empty() {
            let _ = writeln!(
                s,
                "### Round trip\n\n{PING_BYTES} bytes out (an actuator command frame), {PONG_BYTES} bytes back (a sensor frame), two processes (crossbeam: two threads); {} round trips recorded per path after {} of warm-up. Microseconds.\n",
                st.samples, st.warmup
            );
            let _ = writeln!(
                s,
                "| path | samples | p50 | p90 | p99 | p99.9 | max | sixbar / this (p50, p99) |"
            );
            let _ = writeln!(
                s,
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
            );
            for e in &rt {
                let ratio = self
                    .ratios
                    .iter()
                    .find(|r| r.baseline == e.name)
                    .map_or_else(String::new, |r| {
                        format!("{}x, {}x", ratio(r.p50), ratio(r.p99))
                    });
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {ratio} |",
                    e.name,
                    e.samples,
                    us(e.p50_ns),
                    us(e.p90_ns),
                    us(e.p99_ns),
                    us(e.p999_ns),
                    us(e.max_ns)
                );
            }
            s.push('\n');
        }

        let ctl: Vec<_> = self
            .entries
            .iter()
            .filter(|e| matches!(e.kind, Kind::Controller | Kind::Overhead))
            .collect();
        if !ctl.is_empty() {
            let _ = writeln!(
                s,
                "### Controller cost\n\nNanoseconds per operation (ticks timed singly, so they include one `timer-overhead`; `step*-eval` and `controller-handle` are batch means).\n"
            );
            table_ns(&mut s, &ctl);
        }

        if !self.realtime.is_empty() {
            let _ = writeln!(
                s,
                "### Closed loop in real time\n\nThe firmware and plant processes on their own monotonic-clock deadlines, {}.\n",
                st.realtime_priority.map_or_else(
                    || "under the normal scheduler (SCHED_OTHER)".to_string(),
                    |p| format!("under SCHED_FIFO priority {p}")
                )
            );
            let _ = writeln!(
                s,
                "| rate | duration (s) | periods | deadline misses | skipped | sensor timeouts | faults | plant periods | plant misses | final state |"
            );
            let _ = writeln!(
                s,
                "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
            );
            for r in &self.realtime {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    crate::realtime::rate_name(r.period_us),
                    r.duration_s,
                    r.periods,
                    r.deadline_misses,
                    r.skipped_deadlines,
                    r.sensor_timeouts,
                    r.controller_faults,
                    r.plant_periods,
                    r.plant_deadline_misses,
                    r.final_state
                );
            }
            s.push('\n');
            let _ = writeln!(s, "Microseconds:\n");
            let e: Vec<_> = self
                .entries
                .iter()
                .filter(|e| e.kind == Kind::Realtime)
                .collect();
            let _ = writeln!(s, "| figure | samples | p50 | p90 | p99 | p99.9 | max |");
            let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
            for e in e {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    e.name,
                    e.samples,
                    us(e.p50_ns),
                    us(e.p90_ns),
                    us(e.p99_ns),
                    us(e.p999_ns),
                    us(e.max_ns)
                );
            }
            s.push('\n');
        }

        if !self.frame_sizes.is_empty() {
            let _ = writeln!(s, "### Serialization (postcard)\n");
            let _ = writeln!(
                s,
                "| frame | in memory (B) | postcard (B) | encode p50 (ns) | encode p99 (ns) | decode p50 (ns) | decode p99 (ns) |"
            );
            let _ = writeln!(s, "| --- | ---: | ---: | ---: | ---: | ---: | ---: |");
            for (f, short) in
                self.frame_sizes
                    .iter()
                    .zip(["command", "sensor", "telemetry", "operator"])
            {
                let enc = self.entry(&format!("postcard-encode-{short}"));
                let dec = self.entry(&format!("postcard-decode-{short}"));
                let ns = |e: Option<&Entry>, p: fn(&Entry) -> u64| {
                    e.map_or_else(|| "-".into(), |e| p(e).to_string())
                };
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    f.frame,
                    f.memory_bytes,
                    f.postcard_bytes,
                    ns(enc, |e| e.p50_ns),
                    ns(enc, |e| e.p99_ns),
                    ns(dec, |e| e.p50_ns),
                    ns(dec, |e| e.p99_ns)
                );
            }
            s.push('\n');
        }
        if !self.leftover_files.is_empty() {
            let _ = writeln!(s, "Left behind by iceoryx2: {:?}\n", self.leftover_files);
        }
        s
    }
}

fn cpu(c: Option<usize>) -> String {
    c.map_or_else(|| "unpinned".into(), |c| format!("CPU {c}"))
}

/// A ratio with two decimals, or two significant digits when it is below 0.01.
fn ratio(x: f64) -> String {
    if !x.is_finite() {
        "-".into()
    } else if x >= 0.01 {
        format!("{x:.2}")
    } else {
        format!("{x:.1e}")
    }
}

/// Nanoseconds as microseconds with two decimals.
fn us(ns: u64) -> String {
    format!("{:.2}", ns as f64 / 1000.0)
}

fn table_ns(s: &mut String, entries: &[&Entry]) {
    let _ = writeln!(
        s,
        "| operation | samples | mean | p50 | p90 | p99 | p99.9 | max |"
    );
    let _ = writeln!(
        s,
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
    );
    for e in entries {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            e.name,
            e.samples,
            e.mean_ns.map_or_else(|| "-".into(), |m| format!("{m:.1}")),
            e.p50_ns,
            e.p90_ns,
            e.p99_ns,
            e.p999_ns,
            e.max_ns
        );
    }
    s.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::{latency_histogram, record};

    fn entry(name: &str, kind: Kind, ns: u64) -> Entry {
        let mut h = latency_histogram();
        for i in 0..100 {
            record(&mut h, ns + i);
        }
        Entry::from_histogram(name, kind, &h)
    }

    fn report(entries: Vec<Entry>) -> BenchReport {
        BenchReport {
            schema: SCHEMA,
            command: "sixbar bench".into(),
            started_unix_s: 0,
            machine: MachineInfo::collect(),
            load_average_end: [0.0; 3],
            settings: Settings {
                quick: true,
                warmup: 1,
                samples: 100,
                cpu_ping: Some(0),
                cpu_echo: None,
                payload_out_bytes: PING_BYTES,
                payload_back_bytes: PONG_BYTES,
                realtime_duration_s: 1.0,
                realtime_priority: None,
                build: "debug",
            },
            entries,
            ratios: Vec::new(),
            realtime: Vec::new(),
            frame_sizes: Vec::new(),
            leftover_files: Vec::new(),
            incomplete: None,
        }
    }

    #[test]
    fn ratios_pair_the_modes() {
        let mut r = report(vec![
            entry("sixbar-busy-poll", Kind::RoundTrip, 2_000),
            entry("sixbar-waitset", Kind::RoundTrip, 20_000),
            entry("udp-busy-poll", Kind::RoundTrip, 4_000),
            entry("udp-blocking", Kind::RoundTrip, 10_000),
            entry("controller-tick-step", Kind::Controller, 100),
        ]);
        r.compute_ratios();
        assert_eq!(r.ratios.len(), 2);
        assert_eq!(
            (r.ratios[0].path.as_str(), r.ratios[0].baseline.as_str()),
            ("sixbar-busy-poll", "udp-busy-poll")
        );
        assert!(
            (r.ratios[0].p50 - 2_050.0 / 4_050.0).abs() < 0.01,
            "{:?}",
            r.ratios[0]
        );
        assert_eq!(r.ratios[1].baseline, "udp-blocking");
        assert!((r.ratios[1].p50 - 2.0).abs() < 0.01);

        let md = r.markdown();
        assert!(md.contains("| udp-busy-poll | 100 |"), "{md}");
        assert!(md.contains("0.51x"), "{md}");
        assert_eq!(
            (ratio(0.000412), ratio(1.234), ratio(f64::NAN)),
            ("4.1e-4".into(), "1.23".into(), "-".into())
        );
        assert!(md.contains("| controller-tick-step | 100 |"), "{md}");
        assert!(md.contains("load average"), "{md}");
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["entries"][0]["name"], "sixbar-busy-poll");
        assert_eq!(json["entries"][0]["kind"], "round-trip");
        assert!(json["entries"][0]["p999_ns"].as_u64().unwrap() >= 2_000);
    }
}
