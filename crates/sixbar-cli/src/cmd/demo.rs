//! `sixbar demo`: the software-in-the-loop demo in two processes.
//!
//! Starts the plant (`sixbar plant`) and the firmware (`sixbar firmware`, the same code as the
//! `sixbar-firmware` binary) on a fresh instance, runs the gait of Table 4 over iceoryx2 in
//! lockstep (or `--realtime`), shuts both down cleanly (the firmware ends its run and sends
//! Hold; the plant gets SIGTERM), removes what iceoryx2 left for the run, and prints the
//! locomotion metrics as `sixbar simulate` does. In lockstep the trajectory is bit-identical
//! to `sixbar simulate` with the same settings: the plant process runs the same
//! `sixbar_plant::run_lockstep` loop and the firmware the same controller, only the transport
//! in between differs.

use super::plant::PlantOptions;
use anyhow::{Context, bail};
use sixbar_ipc::IpcConfig;
use sixbar_ipc::cleanup::{leftover_files, remove_domain_if_idle, terminate, termination_flag};
use sixbar_plant::metrics::{LocomotionMetrics, PAPER_CLAIMS};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `sixbar demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Wall-clock pacing (1 kHz on the monotonic clock) instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Run this long (seconds of simulated time); default: the whole gait, from start until the
    /// bars are retracted again.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
    /// Write the trajectory CSV (the same file as `sixbar simulate --out`).
    #[arg(long, value_name = "PATH")]
    out: Option<PathBuf>,
    /// Control period (microseconds).
    #[arg(long, default_value_t = 1000, value_name = "US")]
    period_us: u32,
    /// The plant model.
    #[command(flatten)]
    plant: PlantOptions,
    /// Gait table in the paper's `+ - 0` text form; default: Table 4.
    #[arg(long, value_name = "FILE")]
    gait: Option<PathBuf>,
    /// Interpolation within a window: `step` (eq. 24) or `step5`.
    #[arg(long, default_value = "step")]
    profile: String,
    /// Window length (seconds).
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    window: f64,
    /// Rate limit of the commands (m/s).
    #[arg(long, value_name = "M_PER_S")]
    max_rate: Option<f32>,
    /// Waiting side: `event` (WaitSet) or `busy-poll`.
    #[arg(long, default_value = "event")]
    wait: String,
    /// Silence of the plant after which the controller faults (milliseconds).
    #[arg(long, default_value_t = 10, value_name = "MS")]
    sensor_timeout_ms: u64,
    /// Real time: run both processes under SCHED_FIFO at this priority (needs root).
    #[arg(long, value_name = "PRIO")]
    rt_priority: Option<i32>,
    /// Instance name (default: `demo-<pid>`, so that demos side by side never meet).
    #[arg(long)]
    instance: Option<String>,
    /// iceoryx2 file prefix (default: $SIXBAR_IOX2_PREFIX, else iceoryx2's `iox2_`).
    #[arg(long)]
    prefix: Option<String>,
    /// Show the processes' progress messages.
    #[arg(long, short)]
    verbose: bool,
}

/// The demo's JSON output: the metrics as `simulate` computes them, plus the two processes'
/// reports.
#[derive(serde::Serialize)]
struct DemoOut {
    instance: String,
    clock: &'static str,
    metrics: LocomotionMetrics,
    plant: serde_json::Value,
    firmware: serde_json::Value,
}

struct Children {
    plant: Option<Child>,
    firmware: Option<Child>,
}

impl Drop for Children {
    /// On any early return: ask both to stop, then make sure.
    fn drop(&mut self) {
        for c in [self.firmware.as_mut(), self.plant.as_mut()]
            .into_iter()
            .flatten()
        {
            let _ = terminate(c.id());
        }
        for c in [self.firmware.as_mut(), self.plant.as_mut()]
            .into_iter()
            .flatten()
        {
            if wait_timeout(c, Duration::from_secs(5))
                .ok()
                .flatten()
                .is_none()
            {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

fn wait_timeout(c: &mut Child, timeout: Duration) -> std::io::Result<Option<ExitStatus>> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(s) = c.try_wait()? {
            return Ok(Some(s));
        }
        if Instant::now() >= end {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs `sixbar demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let stop = termination_flag()?;
    let instance = args
        .instance
        .clone()
        .unwrap_or_else(|| format!("demo-{}", std::process::id()));
    let ipc = IpcConfig::from_args(&instance, args.prefix.as_deref())?;
    // check the plant options here, with a clear message, before any process starts
    args.plant
        .build(u64::from(args.period_us))
        .context("plant options")?;
    let exe = std::env::current_exe().context("locating the sixbar executable")?;
    let work = std::env::temp_dir().join(format!("sixbar-demo-{}", std::process::id()));
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let result = run_in(&args, &instance, &ipc, &exe, &work, &stop);
    let _ = std::fs::remove_dir_all(&work);
    // the run is over: nothing of it may stay under /dev/shm or /tmp/iceoryx2
    remove_domain_if_idle(&ipc)?;
    let left = leftover_files(&ipc)?;
    if !left.is_empty() && !args.json {
        eprintln!(
            "note: {} iceoryx2 file(s) of prefix {:?} remain (other processes use it?)",
            left.len(),
            ipc.prefix()
        );
    }
    result
}

fn common(cmd: &mut Command, args: &Args, instance: &str, ipc: &IpcConfig) {
    cmd.arg("--instance")
        .arg(instance)
        .arg("--prefix")
        .arg(ipc.prefix());
    cmd.arg("--clock").arg(if args.realtime {
        "realtime"
    } else {
        "lockstep"
    });
    cmd.arg("--period-us").arg(args.period_us.to_string());
    cmd.arg("--wait").arg(&args.wait);
    if let Some(p) = args.rt_priority {
        cmd.arg("--rt-priority").arg(p.to_string());
    }
    if !args.verbose {
        cmd.arg("--quiet");
    }
}

fn run_in(
    args: &Args,
    instance: &str,
    ipc: &IpcConfig,
    exe: &Path,
    work: &Path,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let report_path = work.join("plant.json");
    let mut plant = Command::new(exe);
    plant.arg("plant");
    common(&mut plant, args, instance, ipc);
    plant
        .arg("--report")
        .arg(&report_path)
        .args(args.plant.to_args());
    if let Some(out) = &args.out {
        plant.arg("--out").arg(out);
    }
    let mut firmware = Command::new(exe);
    firmware.arg("firmware");
    common(&mut firmware, args, instance, ipc);
    firmware
        .arg("--json")
        .arg("--profile")
        .arg(&args.profile)
        .arg("--window")
        .arg(args.window.to_string());
    if let Some(d) = args.duration {
        firmware.arg("--duration").arg(d.to_string());
    }
    if let Some(g) = &args.gait {
        firmware.arg("--gait").arg(g);
    }
    if let Some(r) = args.max_rate {
        firmware.arg("--max-rate").arg(r.to_string());
    }
    firmware.stdout(Stdio::piped());

    let mut children = Children {
        plant: Some(plant.spawn().context("starting the plant process")?),
        firmware: None,
    };
    children.firmware = Some(firmware.spawn().context("starting the firmware process")?);
    let started = Instant::now();

    // the firmware ends by itself (tick limit or end of the gait); Ctrl-C stops both
    let fw_status = loop {
        if let Some(s) = children
            .firmware
            .as_mut()
            .map(Child::try_wait)
            .transpose()?
            .flatten()
        {
            break s;
        }
        if let Some(s) = children
            .plant
            .as_mut()
            .map(Child::try_wait)
            .transpose()?
            .flatten()
        {
            bail!("the plant process exited early ({s})");
        }
        if stop.load(Ordering::Relaxed) {
            bail!("interrupted");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut fw_out = String::new();
    if let Some(mut so) = children.firmware.take().and_then(|mut c| c.stdout.take()) {
        std::io::Read::read_to_string(&mut so, &mut fw_out)?;
    }
    if !fw_status.success() {
        bail!("the firmware process failed ({fw_status})");
    }
    // the plant stays in `children` until it is reaped, so that any early return stops it
    let plant = children.plant.as_mut().expect("spawned above");
    terminate(plant.id()).context("stopping the plant")?;
    let Some(plant_status) = wait_timeout(plant, Duration::from_secs(10))? else {
        bail!("the plant did not stop within 10 s of SIGTERM");
    };
    children.plant = None;
    if !plant_status.success() {
        bail!("the plant process failed ({plant_status})");
    }
    let wall = started.elapsed();
    let plant_report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&report_path)
            .with_context(|| format!("reading {}", report_path.display()))?,
    )
    .context("parsing the plant report")?;
    let firmware_report: serde_json::Value =
        serde_json::from_str(fw_out.trim()).context("parsing the firmware summary")?;
    let metrics: LocomotionMetrics = serde_json::from_value(plant_report["metrics"].clone())
        .context("reading the metrics of the plant report")?;

    if args.json {
        let out = DemoOut {
            instance: instance.to_string(),
            clock: if args.realtime {
                "realtime"
            } else {
                "lockstep"
            },
            metrics,
            plant: plant_report,
            firmware: firmware_report,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    println!(
        "sixbar demo: plant and firmware processes over iceoryx2 ({}, instance {instance:?})",
        if args.realtime {
            "real time"
        } else {
            "lockstep"
        }
    );
    print_metrics(&metrics);
    let f = &firmware_report;
    println!(
        "\nTransport: {} commands, {} sensor frames, {} timeouts, {} rejected by the plant; wall time {:.2} s",
        f["bank"]["commands_sent"],
        f["bank"]["readings"],
        f["bank"]["timeouts"],
        plant_report["commands"]["rejected"]["unknown_version"]
            .as_u64()
            .unwrap_or(0)
            + plant_report["commands"]["rejected"]["malformed"]
                .as_u64()
                .unwrap_or(0)
            + plant_report["commands"]["rejected"]["non_finite"]
                .as_u64()
                .unwrap_or(0)
            + plant_report["commands"]["rejected"]["out_of_stroke"]
                .as_u64()
                .unwrap_or(0)
            + plant_report["commands"]["rejected"]["stale_sequence"]
                .as_u64()
                .unwrap_or(0),
        wall.as_secs_f64()
    );
    println!(
        "Firmware: final state {}, gait digest fnv1a64={}",
        f["final_state"],
        f["gait_digest"].as_str().unwrap_or("?")
    );
    if let Some(rt) = f.get("realtime").filter(|v| !v.is_null()) {
        println!(
            "Real time: {} deadline misses in {} periods; wake-up latency p50 {} us, p99 {} us, max {} us; sensor data age p99 {} us",
            rt["pacer"]["deadline_misses"],
            rt["pacer"]["periods"],
            rt["pacer"]["wake_latency"]["p50_us"],
            rt["pacer"]["wake_latency"]["p99_us"],
            rt["pacer"]["wake_latency"]["max_us"],
            rt["data_age"]["p99_us"]
        );
    }
    if let Some(out) = &args.out {
        println!(
            "Trajectory: {} ({} rows)",
            out.display(),
            plant_report["trajectory_rows"]
        );
    }
    Ok(())
}

/// The section 3.2 metrics beside the paper's claims.
fn print_metrics(m: &LocomotionMetrics) {
    let c = PAPER_CLAIMS;
    println!("\nLocomotion metrics (section 3.2)      measured      paper");
    println!(
        "  duration (s)                     {:>12.3} {:>10.3}",
        m.duration_s, c.duration_s
    );
    println!(
        "  distance (m)                     {:>12.4} {:>10.4}",
        m.distance_m, c.distance_m
    );
    println!(
        "  mean speed (m/s)                 {:>12.5} {:>10.4}",
        m.mean_speed_m_s, c.mean_speed_m_s
    );
    println!(
        "  body lengths per second          {:>12.4} {:>10.3}",
        m.body_lengths_per_s, c.body_lengths_per_s
    );
    println!(
        "  bar lengths per second           {:>12.4} {:>10.4}",
        m.bar_lengths_per_s, c.bar_lengths_per_s
    );
    println!(
        "  total stroke (m)                 {:>12.4} {:>10.3}",
        m.total_stroke_m, c.total_stroke_m
    );
    println!(
        "  stroke per distance (m/m)        {:>12.4} {:>10.3}",
        m.stroke_per_distance, c.stroke_per_distance
    );
    println!(
        "  direction (deg)                  {:>12.2}",
        m.direction_deg
    );
    println!("  tip-overs                        {:>12}", m.tip_overs);
    println!(
        "  lateral drift max / final (m)    {:>12.4} / {:.4}",
        m.lateral_drift_max_m, m.lateral_drift_final_m
    );
}
