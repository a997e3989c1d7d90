//! Latency benchmarks of the sixbar stack, measured on the machine they run on (`sixbar bench`).
//!
//! * [`controller`]: CPU cost of a controller tick (six bars, Table 4, STEP and STEP5), of the
//!   state machine (homing ramp, operator commands) and of STEP (eq. 24) / STEP5.
//! * [`roundtrip`]: command frame out, sensor frame back, across two processes over the real
//!   sixbar-ipc path, and in the same run, with the same payload sizes and process layout, the
//!   baselines: raw iceoryx2, a Unix domain socket, UDP on 127.0.0.1 and a crossbeam channel,
//!   each busy-polled and sleeping (WaitSet / blocking).
//! * [`realtime`]: the firmware and plant processes in real time at 1 kHz and 5 kHz: period
//!   jitter, deadline misses, sensor data age.
//! * [`serialization`]: postcard encode/decode time and size of every frame.
//! * [`report`]: `bench.json` (one [`Entry`] per distribution) and Markdown tables;
//!   [`plot`]: the round-trip CDF as a PNG; [`machine`]: the machine note; [`affinity`]: CPU
//!   pinning.
//!
//! Latencies are recorded in nanoseconds into HDR histograms (3 significant digits) and
//! reported as p50/p90/p99/p99.9/max with the sample count; no mean hides a tail.

pub mod affinity;
pub mod controller;
pub mod machine;
pub mod plot;
pub mod realtime;
pub mod report;
pub mod roundtrip;
pub mod serialization;
pub mod stats;

pub use report::BenchReport;
pub use stats::{Entry, Kind};

use hdrhistogram::Histogram;
use roundtrip::{Case, Launcher, RoundTripConfig};
use std::path::PathBuf;
use std::time::Duration;

/// What can go wrong in a benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An operating-system call failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The sixbar transport failed.
    #[error(transparent)]
    Ipc(#[from] sixbar_ipc::IpcError),
    /// A bad instance name or prefix.
    #[error(transparent)]
    IpcConfig(#[from] sixbar_ipc::ConfigError),
    /// A raw iceoryx2 call failed.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx2 {
        /// What was being done.
        what: &'static str,
        /// iceoryx2's error.
        detail: String,
    },
    /// A round trip failed (no answer, a wrong answer).
    #[error("{case}: {detail}")]
    Link {
        /// The case name.
        case: String,
        /// What happened.
        detail: String,
    },
    /// The echo process of a case misbehaved.
    #[error("the echo process of {case} {detail}")]
    Echo {
        /// The case name.
        case: String,
        /// What happened.
        detail: String,
    },
    /// A controller measurement failed.
    #[error(transparent)]
    Controller(#[from] controller::ControllerBenchError),
    /// A frame did not survive postcard.
    #[error(transparent)]
    Serialization(#[from] serialization::SerializationError),
    /// The real-time loop failed.
    #[error("real-time loop: {0}")]
    Realtime(String),
    /// The plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
    /// A bad setting.
    #[error("{0}")]
    Invalid(String),
    /// SIGINT/SIGTERM arrived.
    #[error("interrupted by a termination request")]
    Terminated,
}

/// Which parts to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sections {
    /// Controller cost.
    pub controller: bool,
    /// Round trips and baselines.
    pub roundtrip: bool,
    /// The closed loop in real time.
    pub realtime: bool,
    /// postcard.
    pub serialization: bool,
}

impl Sections {
    /// Everything.
    pub const ALL: Self = Self {
        controller: true,
        roundtrip: true,
        realtime: true,
        serialization: true,
    };
}

/// Everything a run needs.
#[derive(Clone, Debug)]
pub struct BenchConfig {
    /// The command line, for the report.
    pub command: String,
    /// `--quick`: a smoke run of a few seconds.
    pub quick: bool,
    /// Which parts to run.
    pub sections: Sections,
    /// Round-trip cases to run (default: all ten).
    pub cases: Vec<Case>,
    /// Round trips before each measurement.
    pub warmup: u64,
    /// Recorded round trips per case.
    pub samples: u64,
    /// CPU of the ping/firmware side.
    pub cpu_ping: Option<usize>,
    /// CPU of the echo/plant side.
    pub cpu_echo: Option<usize>,
    /// Real-time loop periods (microseconds).
    pub realtime_periods_us: Vec<u32>,
    /// Real-time loop length (seconds).
    pub realtime_duration_s: f64,
    /// SCHED_FIFO priority of the real-time loop's processes (`None`: the normal scheduler).
    pub realtime_priority: Option<i32>,
    /// How to start an echo process.
    pub launcher: Launcher,
    /// The `sixbar` executable (for the real-time loop's plant and firmware).
    pub sixbar_exe: PathBuf,
    /// Start of every iceoryx2 prefix of this run (unique per run).
    pub prefix_base: String,
    /// Scratch directory of this run (sockets, plant reports); removed afterwards by the caller.
    pub work_dir: PathBuf,
    /// `release` or `debug`.
    pub build: &'static str,
}

/// A finished run: the report and the round-trip histograms (for the plot).
#[derive(Debug)]
pub struct BenchRun {
    /// The report.
    pub report: BenchReport,
    /// Round-trip histograms by entry name, in the order measured.
    pub histograms: Vec<(String, Histogram<u64>)>,
}

/// A run that failed part-way: the error and everything measured before it.
#[derive(Debug)]
pub struct BenchFailure {
    /// Why the run stopped.
    pub error: BenchError,
    /// The sections measured before it (`report.incomplete` says what stopped the run); no
    /// entries when it failed before measuring anything.
    pub partial: BenchRun,
}

impl std::fmt::Display for BenchFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for BenchFailure {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.error.source()
    }
}

/// What the sections measured so far.
#[derive(Default)]
struct Measured {
    entries: Vec<Entry>,
    histograms: Vec<(String, Histogram<u64>)>,
    leftover: Vec<String>,
    realtime_results: Vec<realtime::RealtimeResult>,
    frame_sizes: Vec<serialization::FrameSize>,
}

/// Runs the selected sections; `progress` is told what starts next. When a section fails, the
/// error comes with the report of the sections measured before it ([`BenchFailure`]).
pub fn run(
    config: &BenchConfig,
    progress: &mut dyn FnMut(&str),
) -> Result<BenchRun, Box<BenchFailure>> {
    let machine = machine::MachineInfo::collect();
    let started_unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut m = Measured::default();
    let outcome = measure(config, progress, &mut m);
    let mut report = BenchReport {
        schema: report::SCHEMA,
        command: config.command.clone(),
        started_unix_s,
        machine,
        load_average_end: machine::load_average(),
        settings: report::Settings {
            quick: config.quick,
            warmup: config.warmup,
            samples: config.samples,
            cpu_ping: config.cpu_ping,
            cpu_echo: config.cpu_echo,
            payload_out_bytes: roundtrip::PING_BYTES,
            payload_back_bytes: roundtrip::PONG_BYTES,
            realtime_duration_s: config.realtime_duration_s,
            realtime_priority: config.realtime_priority,
            build: config.build,
        },
        entries: m.entries,
        ratios: Vec::new(),
        realtime: m.realtime_results,
        frame_sizes: m.frame_sizes,
        leftover_files: m.leftover,
        incomplete: outcome.as_ref().err().map(ToString::to_string),
    };
    report.compute_ratios();
    let run = BenchRun {
        report,
        histograms: m.histograms,
    };
    match outcome {
        Ok(()) => Ok(run),
        Err(error) => Err(Box::new(BenchFailure {
            error,
            partial: run,
        })),
    }
}

fn measure(
    config: &BenchConfig,
    progress: &mut dyn FnMut(&str),
    m: &mut Measured,
) -> Result<(), BenchError> {
    let stop = sixbar_ipc::cleanup::termination_flag()?;
    let check = || {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            Err(BenchError::Terminated)
        } else {
            Ok(())
        }
    };
    if config.sections.controller {
        progress("controller cost");
        let bench = if config.quick {
            controller::ControllerBench::QUICK
        } else {
            controller::ControllerBench::FULL
        };
        m.entries.extend(controller::measure(&bench)?);
        check()?;
    }
    if config.sections.serialization {
        progress("postcard");
        let (batches, len) = if config.quick {
            (2_000, 16)
        } else {
            (20_000, 64)
        };
        let (e, sizes) = serialization::measure(batches, len)?;
        m.entries.extend(e);
        m.frame_sizes = sizes;
        check()?;
    }
    if config.sections.roundtrip {
        let rt = RoundTripConfig {
            warmup: config.warmup,
            samples: config.samples,
            cpu_ping: config.cpu_ping,
            cpu_echo: config.cpu_echo,
            prefix_base: config.prefix_base.clone(),
            timeout: Duration::from_secs(2),
            work_dir: config.work_dir.clone(),
        };
        for case in &config.cases {
            progress(&format!("round trip {}", case.name()));
            let index = Case::ALL.iter().position(|c| c == case).unwrap_or(0);
            let r = roundtrip::run_case(*case, index, &rt, &config.launcher)?;
            m.entries.push(Entry::from_histogram(
                case.name(),
                Kind::RoundTrip,
                &r.histogram,
            ));
            m.leftover
                .extend(r.leftover_files.iter().map(|p| p.display().to_string()));
            m.histograms.push((case.name(), r.histogram));
            check()?;
        }
    }
    if config.sections.realtime {
        for &period_us in &config.realtime_periods_us {
            progress(&format!(
                "closed loop in real time, {}",
                realtime::rate_name(period_us)
            ));
            let r = realtime::run(&realtime::RealtimeConfig {
                sixbar_exe: config.sixbar_exe.clone(),
                period_us,
                duration_s: config.realtime_duration_s,
                cpu_plant: config.cpu_echo,
                cpu_firmware: config.cpu_ping,
                rt_priority: config.realtime_priority,
                prefix: format!("{}rt{period_us}_", config.prefix_base),
                work_dir: config.work_dir.join("realtime"),
            })?;
            m.entries.extend(r.entries.iter().cloned());
            m.realtime_results.push(r);
            check()?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failing_section_keeps_what_was_measured_before_it() {
        let work = tempfile::tempdir().unwrap();
        let missing = work.path().join("no-such-sixbar");
        let config = BenchConfig {
            command: "test".into(),
            quick: true,
            sections: Sections {
                controller: false,
                roundtrip: false,
                realtime: true,
                serialization: true,
            },
            cases: Vec::new(),
            warmup: 1,
            samples: 1,
            cpu_ping: None,
            cpu_echo: None,
            realtime_periods_us: vec![1000],
            realtime_duration_s: 0.1,
            realtime_priority: None,
            launcher: Launcher {
                exe: missing.clone(),
                args: Vec::new(),
            },
            sixbar_exe: missing,
            prefix_base: format!("sxbt{}", std::process::id()),
            work_dir: work.path().to_owned(),
            build: "debug",
        };
        let failure = run(&config, &mut |_| {}).unwrap_err();
        assert!(
            failure
                .error
                .to_string()
                .contains("starting the plant process"),
            "{}",
            failure.error
        );
        let report = &failure.partial.report;
        assert!(
            report.entries.iter().any(|e| e.kind == Kind::Serialization),
            "the postcard figures measured before the failure are kept"
        );
        let why = report.incomplete.as_deref().unwrap();
        assert!(why.contains("starting the plant process"), "{why}");
        assert!(report.markdown().contains("**Incomplete run**"));
        let json = serde_json::to_value(report).unwrap();
        assert!(json["incomplete"].is_string());
    }
}
