//! `sixbar demo`: the software-in-the-loop demo in two processes.
//!
//! Starts the plant (`sixbar plant`) and the firmware (`sixbar firmware`, the same code as the
//! `sixbar-firmware` binary) on a fresh instance, runs the gait over iceoryx2 in lockstep (or
//! `--realtime`), shuts both down cleanly (the firmware ends its run with a `Hold` command; the
//! plant gets SIGTERM), removes what iceoryx2 left for the run, and prints the locomotion
//! metrics as `sixbar simulate` does.
//!
//! It takes `sixbar simulate`'s arguments and builds the same [`Setup`] from them, so invalid
//! options are refused before any process starts. The plant process runs the same
//! `sixbar_plant::run_lockstep` loop, records the same window (from the first gait tick,
//! `--duration` seconds) with the same metrics (along the same heading) and CSV writer, and the
//! firmware gets the same gait options (`sixbar_firmware::options`: Table 4, a table file, or
//! `--gait rolling` with its goal and windows) and the same limits. In lockstep the trajectory is
//! therefore bit-identical to `sixbar simulate` with the same settings, and so is the rolling
//! gait's account of its actions.
//!
//! `--record PATH`: the firmware records the run (it sees every operator command, every
//! sensor frame and every command it sends, and subscribes to the plant's telemetry) into the
//! log format of `sixbar simulate --record`, with a header for `sixbar replay`
//! (`docs/recording.md`). In lockstep its sensor and command records are those of `simulate
//! --record`, bit for bit.

use super::simulate::{self, RollingReport, Setup};
use anyhow::{Context, bail};
use sixbar_ipc::IpcConfig;
use sixbar_ipc::cleanup::{
    leftover_files, remove_domain_if_idle, terminate, terminate_with_parent, termination_flag,
};
use sixbar_plant::metrics::{LocomotionMetrics, PAPER_CLAIMS, PaperClaims};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `sixbar demo`: those of `sixbar simulate`, and the process and transport options.
#[derive(clap::Args, Debug)]
#[group(id = "demo")]
#[command(mut_arg("json", |a| a.help(
    "Print JSON (metrics, paper claims, the plant's and the firmware's reports) instead of the \
     table"
)))]
pub struct Args {
    /// The run (as for `sixbar simulate`).
    #[command(flatten)]
    sim: simulate::Args,
    /// Wall-clock pacing (1 kHz on the monotonic clock) instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Waiting side: `hybrid` (poll 200 us, then sleep in the WaitSet), `event` (WaitSet) or
    /// `busy-poll`.
    #[arg(long, default_value = "hybrid")]
    wait: String,
    /// Silence of the plant after which the controller faults (milliseconds).
    #[arg(long, default_value_t = 10, value_name = "MS")]
    sensor_timeout_ms: u64,
    /// Real time: run both processes under SCHED_FIFO at this priority (1-99, needs root).
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(i32).range(1..=99))]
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

/// The demo's JSON: `simulate`'s metrics and claims, and the two processes' reports.
#[derive(serde::Serialize)]
struct DemoOut<'a> {
    instance: &'a str,
    clock: &'static str,
    gait: &'a str,
    gait_start_us: Option<u64>,
    controller_state: &'a str,
    /// The first controller fault, when and why, as `sixbar simulate` reports it.
    fault: Option<&'a str>,
    /// The last one (the one a run that ends in `Fault` ended in; an operator or a
    /// plant-restart recovery may have reset the first).
    last_fault: Option<&'a str>,
    metrics: &'a LocomotionMetrics,
    paper: PaperClaims,
    csv_rows: u64,
    /// The rolling gait's account (`--gait rolling`), as `sixbar simulate` reports it.
    #[serde(skip_serializing_if = "Option::is_none")]
    rolling: Option<&'a RollingReport>,
    plant: &'a serde_json::Value,
    firmware: &'a serde_json::Value,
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
    if args.sim.bench {
        bail!(
            "--bench measures the in-process loop: use `sixbar simulate --bench` (and `sixbar bench`)"
        );
    }
    if args.sim.ensemble {
        bail!("--ensemble runs nine robots in one process: use `sixbar simulate --ensemble`");
    }
    if let Some(p) = &args.sim.record {
        check_writable(p)?;
    }
    let stop = termination_flag()?;
    let instance = args
        .instance
        .clone()
        .unwrap_or_else(|| format!("demo-{}", std::process::id()));
    let ipc = IpcConfig::from_args(&instance, args.prefix.as_deref())?;
    // the same checks and the same setup as `sixbar simulate`, before any process starts
    let setup = Setup::from_args(&args.sim)?;
    // and the controller's limits (stroke, rate) for this gait, as the firmware will check them
    let firmware_config = sixbar_control::ControllerConfig {
        sensor_timeout_us: args.sensor_timeout_ms.saturating_mul(1000),
        ..setup.controller
    };
    setup
        .gait_setup
        .check(firmware_config, &setup.robot, &setup.plant)?;
    let exe = std::env::current_exe().context("locating the sixbar executable")?;
    let tmp = std::env::temp_dir();
    remove_stale_work_dirs(&tmp);
    let work = tmp.join(format!("{WORK_DIR_PREFIX}{}", std::process::id()));
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let result = run_in(&args, &setup, &instance, &ipc, &exe, &work, &stop);
    let _ = std::fs::remove_dir_all(&work);
    // the firmware has exited (run_in waits for it): its log is closed, up to the failure
    if let (Err(_), Some(log)) = (&result, &args.sim.record)
        && log.is_file()
    {
        eprintln!(
            "note: the run's log up to the failure is in {} (`sixbar replay`, `export` and \
             `report` read it)",
            log.display()
        );
    }
    // the run is over: nothing of it may stay under /dev/shm or /tmp/iceoryx2
    remove_domain_if_idle(&ipc)?;
    let left = leftover_files(&ipc)?;
    if !left.is_empty() && !args.sim.json {
        eprintln!(
            "note: {} iceoryx2 file(s) of prefix {:?} remain (other processes use it?)",
            left.len(),
            ipc.prefix()
        );
    }
    result
}

/// A demo's scratch directory (the plant's report) is `<tmp>/sixbar-demo-<pid>`.
const WORK_DIR_PREFIX: &str = "sixbar-demo-";

/// Removes the scratch directories of demos that are no longer running (killed with SIGKILL,
/// they could not remove their own); a directory whose process is alive, or that this user may
/// not remove, is left alone.
fn remove_stale_work_dirs(tmp: &Path) {
    let Ok(entries) = std::fs::read_dir(tmp) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix(WORK_DIR_PREFIX))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let alive = Path::new("/proc").join(pid.to_string()).exists();
        if !alive && entry.file_type().is_ok_and(|t| t.is_dir()) {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// Refuses a `--record` path that the firmware could not create, before any process starts.
fn check_writable(path: &Path) -> anyhow::Result<()> {
    if path.is_dir() {
        bail!("--record {}: is a directory", path.display());
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        bail!(
            "--record {}: the directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    Ok(())
}

fn common(cmd: &mut Command, args: &Args, instance: &str, ipc: &IpcConfig, period_us: u64) {
    // a demo killed with SIGKILL takes its processes with it (they get SIGTERM and clean up)
    terminate_with_parent(cmd);
    cmd.arg("--instance")
        .arg(instance)
        .arg("--prefix")
        .arg(ipc.prefix());
    cmd.arg("--clock").arg(if args.realtime {
        "realtime"
    } else {
        "lockstep"
    });
    cmd.arg("--period-us").arg(period_us.to_string());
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
    setup: &Setup,
    instance: &str,
    ipc: &IpcConfig,
    exe: &Path,
    work: &Path,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let sim = &args.sim;
    let period_us = setup.plant.control_period_us;
    let report_path = work.join("plant.json");
    let mut plant = Command::new(exe);
    plant.arg("plant");
    common(&mut plant, args, instance, ipc, period_us);
    plant
        .arg("--report")
        .arg(&report_path)
        .args(sim.model.to_args());
    plant.arg("--duration").arg(sim.duration.to_string());
    if let Some(out) = &sim.out {
        plant.arg("--out").arg(out);
    }
    if let Some(every) = sim.every {
        plant.arg("--every").arg(every.to_string());
    }
    if let Some(h) = setup.heading_rad {
        // the exact value (shortest round-trip decimal), so that the metrics are simulate's
        plant.arg(format!("--heading-rad={h}"));
    }
    let c = &setup.controller;
    let mut firmware = Command::new(exe);
    firmware.arg("firmware");
    common(&mut firmware, args, instance, ipc, period_us);
    firmware
        .arg("--json")
        .arg("--duration")
        .arg(sim.duration.to_string());
    firmware
        .arg("--min-length-m")
        .arg(c.min_length_m.to_string())
        .arg("--max-length-m")
        .arg(c.max_length_m.to_string());
    firmware
        .arg("--sensor-timeout-ms")
        .arg(args.sensor_timeout_ms.to_string());
    // the same gait options and plant model: the firmware builds the same gait with the same
    // validation (`sixbar_firmware::options`) and describes the same plant in its log
    firmware.args(sim.gait.to_args()).args(sim.model.to_args());
    if let Some(path) = &sim.record {
        firmware
            .arg("--record")
            .arg(path)
            .arg("--record-source")
            .arg("demo");
    }
    firmware.stdout(Stdio::piped());

    let mut children = Children {
        plant: Some(plant.spawn().context("starting the plant process")?),
        firmware: None,
    };
    children.firmware = Some(firmware.spawn().context("starting the firmware process")?);
    let started = Instant::now();

    // the firmware ends by itself (after --duration of gait); Ctrl-C stops both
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
    // a run that ended faulted is reported like any other, and then as an error (exit 3)
    let faulted = fw_status.code() == Some(i32::from(sixbar_firmware::EXIT_FAULTED));
    if !fw_status.success() && !faulted {
        bail!("the firmware process failed ({fw_status})");
    }
    // the plant stays in `children` until it is reaped, so that any early return stops it
    let plant = children.plant.as_mut().expect("spawned above");
    terminate(plant.id()).context("stopping the plant")?;
    let Some(plant_status) = wait_timeout(plant, Duration::from_secs(10))? else {
        bail!("the plant did not stop within 10 s of SIGTERM");
    };
    children.plant = None;
    let wall = started.elapsed();
    let plant_report: serde_json::Value = match std::fs::read_to_string(&report_path) {
        Ok(text) => serde_json::from_str(&text).context("parsing the plant report")?,
        Err(_) if !plant_status.success() => bail!("the plant process failed ({plant_status})"),
        Err(e) => {
            return Err(e).with_context(|| format!("reading {}", report_path.display()));
        }
    };
    // a plant whose state stopped being finite reports the run up to there, then fails: the
    // run is reported (the firmware faulted on the readings), and ends as an error
    let diverged_us = plant_report["diverged_at_us"].as_u64();
    if !plant_status.success() && diverged_us.is_none() {
        bail!("the plant process failed ({plant_status})");
    }
    let diverged = diverged_us.map(|t| {
        format!(
            "the plant's state stopped being finite at t = {:.3} s ({}); the metrics and the \
             trajectory end there",
            t as f64 * 1e-6,
            simulate::diverged_text(setup.plant.dt_s)
        )
    });
    let fw: serde_json::Value =
        serde_json::from_str(fw_out.trim()).context("parsing the firmware summary")?;
    let metrics: LocomotionMetrics = serde_json::from_value(plant_report["metrics"].clone())
        .context("reading the metrics of the plant report")?;
    let clock = if args.realtime {
        "realtime"
    } else {
        "lockstep"
    };
    let final_state = fw["final_state"].as_str().unwrap_or("?");
    let rolling: Option<RollingReport> = match fw.get("rolling").filter(|v| !v.is_null()) {
        Some(v) => Some(
            serde_json::from_value(v.clone()).context("reading the firmware's rolling report")?,
        ),
        None => None,
    };

    if sim.json {
        let out = DemoOut {
            instance,
            clock,
            gait: &setup.gait_name,
            gait_start_us: plant_report["gait_start_us"].as_u64(),
            controller_state: fw["final_state_debug"].as_str().unwrap_or(final_state),
            fault: fw["fault"].as_str(),
            last_fault: fw["last_fault"].as_str(),
            metrics: &metrics,
            paper: PAPER_CLAIMS,
            csv_rows: plant_report["trajectory_rows"].as_u64().unwrap_or(0),
            rolling: rolling.as_ref(),
            plant: &plant_report,
            firmware: &fw,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return ended(faulted, &fw, diverged);
    }
    println!(
        "sixbar demo: {} ({}), {:.1} s of gait, plant and firmware processes over iceoryx2 ({}, instance {instance:?})",
        setup.gait_name,
        setup.profile.name().to_uppercase(),
        metrics.duration_s,
        if args.realtime {
            "real time"
        } else {
            "lockstep"
        }
    );
    println!();
    simulate::print_metrics(&metrics, &PAPER_CLAIMS);
    match &rolling {
        Some(r) => simulate::print_rolling(&metrics, r, setup.profile),
        None => {
            println!();
            println!("{}", simulate::verdict(&metrics, &PAPER_CLAIMS));
        }
    }
    let rejected = &plant_report["commands"]["rejected"];
    let rejected: u64 = [
        "unknown_version",
        "malformed",
        "non_finite",
        "out_of_stroke",
        "stale_sequence",
    ]
    .iter()
    .filter_map(|k| rejected[*k].as_u64())
    .sum();
    println!();
    println!(
        "transport: {} commands, {} sensor frames, {} timeouts, {rejected} commands rejected; wall time {:.2} s",
        fw["bank"]["commands_sent"],
        fw["bank"]["readings"],
        fw["bank"]["timeouts"],
        wall.as_secs_f64()
    );
    println!(
        "firmware: final state {final_state}, {} faults, gait digest fnv1a64={}",
        fw["faults"],
        fw["gait_digest"].as_str().unwrap_or("?")
    );
    if let Some(rt) = fw.get("realtime").filter(|v| !v.is_null()) {
        let p = &rt["pacer"];
        println!(
            "real time: {} deadline misses in {} periods; wake-up latency p50 {:.0} us, p99 {:.0} us, max {:.0} us; sensor data age p99 {:.0} us",
            p["deadline_misses"],
            p["periods"],
            p["wake_latency"]["p50_us"].as_f64().unwrap_or(0.0),
            p["wake_latency"]["p99_us"].as_f64().unwrap_or(0.0),
            p["wake_latency"]["max_us"].as_f64().unwrap_or(0.0),
            rt["data_age"]["p99_us"].as_f64().unwrap_or(0.0)
        );
    }
    if let Some(text) = fw["record"]["text"].as_str() {
        println!("recording: {text}");
    }
    if let Some(out) = &sim.out {
        println!(
            "trajectory: {} ({} rows, every {} ms)",
            out.display(),
            plant_report["trajectory_rows"],
            setup.every_us as f64 / 1e3
        );
    }
    if let Some(d) = &diverged {
        println!("plant: {d}");
    }
    ended(faulted, &fw, diverged)
}

/// A demo that ran to its end with the firmware's controller in `Fault`: everything was printed
/// as usual, and `sixbar` then exits with [`sixbar_firmware::EXIT_FAULTED`] (3), as the firmware
/// does, so that a script running the demo as a software-in-the-loop check sees it.
#[derive(Debug)]
pub struct EndedFaulted {
    /// The controller's final state, e.g. `Fault(SensorTimeout)`.
    pub state: String,
}

impl std::fmt::Display for EndedFaulted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the run ended with the controller in {} (the results above are of the whole run)",
            self.state
        )
    }
}

impl std::error::Error for EndedFaulted {}

fn ended(faulted: bool, fw: &serde_json::Value, diverged: Option<String>) -> anyhow::Result<()> {
    if faulted {
        return Err(EndedFaulted {
            state: sixbar_firmware::ended_in_fault(
                fw["final_state_debug"].as_str().unwrap_or("a fault"),
                fw["fault"].as_str(),
                fw["last_fault"].as_str(),
            ),
        }
        .into());
    }
    match diverged {
        Some(d) => bail!("{d}"),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_that_ends_in_fault_names_the_fault_it_ended_in() {
        let message = |fw: serde_json::Value| format!("{:#}", ended(true, &fw, None).unwrap_err());
        let estop = "controller fault at 7.006 s: emergency stop";
        let timeout = "controller fault at 9.120 s: sensor timeout";
        // an emergency stop that an operator reset, and a later sensor timeout the run ended in
        let m = message(serde_json::json!({
            "final_state_debug": "Fault(SensorTimeout { silent_us: 11000 })",
            "fault": estop,
            "last_fault": timeout,
        }));
        assert!(
            m.contains(&format!(
                "after the {timeout} (its first fault, reset since: the {estop})"
            )),
            "{m}"
        );
        // one fault: named once
        let m = message(serde_json::json!({
            "final_state_debug": "Fault(EmergencyStop)", "fault": estop, "last_fault": estop,
        }));
        assert!(
            m.ends_with(&format!(
                "Fault(EmergencyStop) after the {estop} (the results above are of the whole run)"
            )),
            "{m}"
        );
        // a firmware of an older build without last_fault
        let m = message(
            serde_json::json!({"final_state_debug": "Fault(EmergencyStop)", "fault": estop}),
        );
        assert!(m.contains(&format!("after the {estop}")), "{m}");
        assert!(ended(false, &serde_json::json!({}), None).is_ok());
    }
}
