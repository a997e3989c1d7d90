//! `sixbar bench`: latency benchmarks on this machine (see `sixbar-bench` and
//! `docs/benchmarks.md`): controller cost, round trips over the real path and the baselines,
//! the closed loop in real time, postcard.
//!
//! The echo side of each round-trip case is this binary again (`sixbar bench --role echo`,
//! started by the benchmark itself); the real-time loop runs `sixbar plant` and
//! `sixbar firmware`.

use anyhow::{Context, bail};
use sixbar_bench::roundtrip::{Case, EchoSpec, Launcher};
use sixbar_bench::{BenchConfig, Sections};
use std::path::{Path, PathBuf};

/// Which side of the benchmark this process is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// Run the benchmark.
    #[default]
    Main,
    /// Serve one round-trip case's echo side (started by the benchmark).
    Echo,
}

/// Arguments of `sixbar bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A smoke run of a few seconds: 5 000 round trips per path, 1 s real-time loops.
    #[arg(long)]
    quick: bool,
    /// Print the report as JSON on stdout instead of the tables.
    #[arg(long)]
    json: bool,
    /// Write `bench.json`, `bench.md` and (with round trips) `latency-cdf.png` into this
    /// directory.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Recorded round trips per path [default: 100000; --quick: 5000].
    #[arg(long, value_name = "N")]
    samples: Option<u64>,
    /// Round trips before each measurement [default: 10000; --quick: 500].
    #[arg(long, value_name = "N")]
    warmup: Option<u64>,
    /// Pin the ping side (firmware) to this CPU; crossbeam: the main thread.
    #[arg(long, value_name = "CPU")]
    cpu_ping: Option<usize>,
    /// Pin the echo side (plant) to this CPU; crossbeam: the echo thread.
    #[arg(long, value_name = "CPU")]
    cpu_echo: Option<usize>,
    /// Only these round-trip paths, comma-separated (e.g. `sixbar-busy-poll,udp-busy-poll`)
    /// [default: all ten].
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    paths: Vec<String>,
    /// Skip the controller cost.
    #[arg(long)]
    no_controller: bool,
    /// Skip the round trips.
    #[arg(long)]
    no_roundtrip: bool,
    /// Skip the closed loop in real time.
    #[arg(long)]
    no_realtime: bool,
    /// Skip postcard.
    #[arg(long)]
    no_serialization: bool,
    /// Length of each real-time loop (seconds) [default: 10; --quick: 1].
    #[arg(long, value_name = "SECONDS")]
    realtime_duration: Option<f64>,
    /// Periods of the real-time loops (microseconds, comma-separated): 1 kHz and 5 kHz.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1000,200",
        value_name = "US"
    )]
    realtime_periods_us: Vec<u32>,
    /// Run the real-time loop's firmware and plant under SCHED_FIFO at this priority (1-99).
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Start of the iceoryx2 file prefixes of this run [default: `sxb<pid>`].
    #[arg(long)]
    prefix: Option<String>,
    /// Internal: which side this process is.
    #[arg(long, value_enum, default_value = "main", hide = true)]
    role: Role,
    /// Internal: the echo side's case (JSON).
    #[arg(long, hide = true)]
    echo_spec: Option<String>,
}

/// Runs `sixbar bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(dir) = &args.out {
        super::check_out_dir("--out", dir)?;
    }
    if args.role == Role::Echo {
        let spec = args
            .echo_spec
            .as_deref()
            .context("--role echo needs --echo-spec")?;
        let spec: EchoSpec = serde_json::from_str(spec).context("parsing --echo-spec")?;
        let stdout = std::io::stdout();
        return Ok(sixbar_bench::roundtrip::serve_echo(
            &spec,
            &mut stdout.lock(),
        )?);
    }
    if args.no_controller && args.no_roundtrip && args.no_realtime && args.no_serialization {
        anyhow::bail!(
            "--no-controller, --no-roundtrip, --no-realtime and --no-serialization together \
             leave nothing to measure"
        );
    }
    let config = config(&args)?;
    // everything that can be checked is checked before measuring: the output directory too
    if let Some(dir) = &args.out {
        check_writable(dir)?;
    }
    // a --prefix of this run's own choosing is held for the run, so that a second run with
    // the same one is refused at once (the default prefix holds the process id)
    let _prefix_lock = match &args.prefix {
        Some(p) => Some(lock_prefix(p)?),
        None => None,
    };
    let result = (|| {
        std::fs::create_dir_all(&config.work_dir)
            .with_context(|| format!("creating {}", config.work_dir.display()))?;
        let quiet = args.json;
        let mut progress = |what: &str| {
            if !quiet {
                eprintln!("sixbar bench: {what}");
            }
        };
        match sixbar_bench::run(&config, &mut progress) {
            Ok(run) => output(&args, &run),
            Err(failure) => {
                // what was measured before the failure is printed and saved, then the error
                if !failure.partial.report.entries.is_empty() {
                    eprintln!(
                        "sixbar bench: {}; the sections measured before it follow",
                        failure.error
                    );
                    output(&args, &failure.partial)?;
                }
                Err(anyhow::Error::new(failure.error))
            }
        }
    })();
    let _ = std::fs::remove_dir_all(&config.work_dir);
    result
}

/// Writes `--out` (if given) and prints the report.
fn output(args: &Args, run: &sixbar_bench::BenchRun) -> anyhow::Result<()> {
    let written = match &args.out {
        Some(dir) => write_out(dir, run)?,
        None => Vec::new(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&run.report)?);
    } else {
        print!("{}", run.report.markdown());
        if !written.is_empty() {
            let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
            let list = match names.split_last() {
                Some((last, rest)) if !rest.is_empty() => format!("{} and {last}", rest.join(", ")),
                _ => names.join(""),
            };
            println!("Wrote {list}");
        }
    }
    Ok(())
}

/// Locks `sixbar-bench-PREFIX.lock` in the temporary directory for as long as the returned
/// file is open (the lock goes with the process, however it ends); refuses when another run
/// holds it.
fn lock_prefix(prefix: &str) -> anyhow::Result<std::fs::File> {
    let path = std::env::temp_dir().join(format!("sixbar-bench-{prefix}.lock"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("creating {} (the lock of --prefix)", path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => bail!(
            "another `sixbar bench` is running with --prefix {prefix} (it holds {}): wait for \
             it to finish or use another --prefix",
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
}

/// Creates `--out` and checks that a file can be written into it, before anything is measured.
fn check_writable(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("--out {}: cannot create the directory", dir.display()))?;
    let probe = dir.join(format!(".sixbar-bench-probe-{}", std::process::id()));
    std::fs::File::create(&probe)
        .with_context(|| format!("--out {}: cannot write into the directory", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The firmware's `--sensor-timeout-ms` default, which the real-time loop runs with: a longer
/// control period always times out.
const FIRMWARE_SENSOR_TIMEOUT_US: u64 = 10_000;

/// Checks the options the real-time loop forwards to `sixbar plant` and `sixbar firmware` as
/// those processes check them, so that a bad one is refused before anything is measured.
fn check_realtime(periods_us: &[u32], duration_s: f64) -> anyhow::Result<()> {
    sixbar_firmware::options::micros("realtime-duration", duration_s)?;
    for &p in periods_us {
        if p == 0 || u64::from(p) > FIRMWARE_SENSOR_TIMEOUT_US {
            bail!(
                "--realtime-periods-us: {p} us is outside 1..={FIRMWARE_SENSOR_TIMEOUT_US} (the \
                 firmware's sensor timeout is {} ms: a longer period would always time out)",
                FIRMWARE_SENSOR_TIMEOUT_US / 1000
            );
        }
        let period_us = u64::from(p);
        sixbar_firmware::options::check_spin_us(0, period_us, "firmware")?;
        super::plant::check_period(period_us)
            .with_context(|| format!("--realtime-periods-us: the plant refuses {p} us"))?;
        let stroke = sixbar_firmware::options::Stroke::of(&sixbar_model::RobotParams::default());
        let controller = sixbar_control::ControllerConfig {
            sensor_timeout_us: FIRMWARE_SENSOR_TIMEOUT_US,
            ..sixbar_firmware::options::controller_config(stroke, period_us, None)
        };
        controller.validate().map_err(|e| {
            anyhow::anyhow!("--realtime-periods-us: the firmware refuses {p} us: {e}")
        })?;
    }
    Ok(())
}

fn config(args: &Args) -> anyhow::Result<BenchConfig> {
    let samples = args
        .samples
        .unwrap_or(if args.quick { 5_000 } else { 100_000 });
    let warmup = args.warmup.unwrap_or(if args.quick { 500 } else { 10_000 });
    if samples == 0 {
        bail!("--samples must be > 0");
    }
    let realtime_duration_s = args
        .realtime_duration
        .unwrap_or(if args.quick { 1.0 } else { 10.0 });
    if !args.no_realtime {
        check_realtime(&args.realtime_periods_us, realtime_duration_s)?;
    }
    let cases = if args.paths.is_empty() {
        Case::ALL.to_vec()
    } else {
        args.paths
            .iter()
            .map(|n| {
                Case::from_name(n.trim()).with_context(|| {
                    let all: Vec<_> = Case::ALL.iter().map(Case::name).collect();
                    format!("unknown path {n:?} (one of {})", all.join(", "))
                })
            })
            .try_fold(Vec::new(), |mut cases: Vec<Case>, case| {
                let case = case?;
                // a path named twice is measured once
                if !cases.contains(&case) {
                    cases.push(case);
                }
                anyhow::Ok(cases)
            })?
    };
    let allowed =
        sixbar_bench::affinity::allowed_cpus().context("reading this process's CPU mask")?;
    for (flag, cpu) in [("--cpu-ping", args.cpu_ping), ("--cpu-echo", args.cpu_echo)] {
        if let Some(c) = cpu
            && !allowed.contains(&c)
        {
            bail!("{flag} {c}: this process may run on CPUs {allowed:?} only");
        }
    }
    let pid = std::process::id();
    let prefix_base = args.prefix.clone().unwrap_or_else(|| format!("sxb{pid}"));
    // the longest suffix a case adds is `rt1000000_`; iceoryx2 prefixes are at most 32 bytes
    if prefix_base.is_empty()
        || prefix_base.len() > 20
        || !prefix_base
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.')
    {
        bail!("--prefix must be 1-20 characters of A-Z a-z 0-9 _ .");
    }
    let exe = std::env::current_exe().context("locating the sixbar executable")?;
    Ok(BenchConfig {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        quick: args.quick,
        sections: Sections {
            controller: !args.no_controller,
            roundtrip: !args.no_roundtrip,
            realtime: !args.no_realtime && !args.realtime_periods_us.is_empty(),
            serialization: !args.no_serialization,
        },
        cases,
        warmup,
        samples,
        cpu_ping: args.cpu_ping,
        cpu_echo: args.cpu_echo,
        realtime_periods_us: args.realtime_periods_us.clone(),
        realtime_duration_s,
        realtime_priority: args.rt_priority,
        launcher: Launcher {
            exe: exe.clone(),
            args: vec!["bench".into(), "--role".into(), "echo".into()],
        },
        sixbar_exe: exe,
        prefix_base,
        work_dir: std::env::temp_dir().join(format!("sixbar-bench-{pid}")),
        build: if cfg!(debug_assertions) {
            "debug"
        } else {
            "release"
        },
    })
}

/// Writes `path` through `write`, which writes a temporary file beside it
/// (`.NAME.partial.EXT`, the extension kept for the plotter); the file is renamed to `path`
/// only when it was written completely, so a full disk leaves no truncated result behind. The
/// error names `path`.
fn write_atomically(
    path: &Path,
    write: &mut dyn FnMut(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let name = path
        .file_name()
        .map(|n| Path::new(n).to_owned())
        .context("an output file without a name")?;
    let stem = name.file_stem().unwrap_or_default().to_string_lossy();
    let tmp_name = match name.extension() {
        Some(ext) => format!(".{stem}.partial.{}", ext.to_string_lossy()),
        None => format!(".{stem}.partial"),
    };
    let tmp = path.with_file_name(tmp_name);
    let result = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| format!("renaming {}", tmp.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("writing {}", path.display()))
}

/// Writes `bench.json`, `bench.md` and, when round trips were measured, `latency-cdf.png`
/// into `dir`; returns the files written. A `latency-cdf.png` of an earlier run is removed when
/// this run has no round trips to plot, so that the directory holds one run's results.
fn write_out(dir: &Path, run: &sixbar_bench::BenchRun) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = dir.join("bench.json");
    write_atomically(&json, &mut |tmp| {
        let mut text = serde_json::to_vec_pretty(&run.report)?;
        text.push(b'\n');
        std::fs::write(tmp, text)?;
        Ok(())
    })?;
    let md = dir.join("bench.md");
    write_atomically(&md, &mut |tmp| {
        std::fs::write(tmp, run.report.markdown())?;
        Ok(())
    })?;
    let mut written = vec![json, md];
    if !run.histograms.is_empty() {
        let m = &run.report.machine;
        let title = format!(
            "Round trip {} B out / {} B back, {} round trips per path - {}, {} CPUs, load {:.2}",
            run.report.settings.payload_out_bytes,
            run.report.settings.payload_back_bytes,
            run.report.settings.samples,
            m.cpu_model,
            m.cores_online,
            m.load_average[0]
        );
        let curves: Vec<_> = run.histograms.iter().map(|(n, h)| (n.clone(), h)).collect();
        let png = dir.join("latency-cdf.png");
        write_atomically(&png, &mut |tmp| {
            Ok(sixbar_bench::plot::latency_cdf(tmp, &title, &curves)?)
        })?;
        written.push(png);
    } else {
        let stale = dir.join("latency-cdf.png");
        match std::fs::remove_file(&stale) {
            Ok(()) => eprintln!(
                "sixbar bench: removed {} of an earlier run (no round trips measured in this one)",
                stale.display()
            ),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("removing {} of an earlier run", stale.display()));
            }
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_file_and_leaves_no_truncated_result() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bench.json");
        std::fs::write(&path, "the previous result").unwrap();
        let e = write_atomically(&path, &mut |tmp| {
            std::fs::write(tmp, "half a resu")?;
            Err(std::io::Error::from_raw_os_error(28).into())
        })
        .unwrap_err();
        let text = format!("{e:#}");
        assert!(
            text.contains(&format!("writing {}", path.display())) && text.contains("os error 28"),
            "{text}"
        );
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "the previous result"
        );
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["bench.json"], "the partial file is removed");
        write_atomically(&path, &mut |tmp| Ok(std::fs::write(tmp, "new")?)).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
    }
}
