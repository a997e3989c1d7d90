//! The closed loop in real time: the real firmware process (`sixbar firmware --clock realtime`,
//! the no_std controller on the shared-memory HAL) against the real plant process
//! (`sixbar plant --clock realtime`, the physics on its own monotonic-clock deadlines), for a
//! set duration at a set rate; the figures are the two processes' own reports.
//!
//! * period jitter: `|interval between consecutive wake-ups - period|` of the firmware loop;
//! * wake-up latency: how late each firmware wake-up was after its absolute deadline;
//! * deadline misses: wake-ups after the *next* deadline (that period could not be on time);
//! * tick cost: firmware wake-up to command sent (operator check, read, tick, publish);
//! * sensor data age: for each command the firmware sent, its `CLOCK_MONOTONIC` at the send
//!   minus the plant's `CLOCK_MONOTONIC` stamp of the sensor frame the command was computed
//!   from (`SensorFrame::publish_monotonic_ns`, set just before publishing; same machine, same
//!   clock): plant publish -> shared memory -> firmware read -> tick -> command send. It grows
//!   by up to one period with the phase between the two processes' deadlines (a frame
//!   published just after the firmware's wake-up waits for the next tick); unstamped frames are
//!   not counted. The plant's own loop (physics step cost and deadline misses) is reported next
//!   to it.

use crate::BenchError;
use crate::affinity::pin;
use crate::stats::{Entry, Kind};
use serde::Serialize;
use serde_json::Value;
use sixbar_ipc::IpcConfig;
use sixbar_ipc::cleanup::{remove_domain_if_idle, terminate};
use sixbar_ipc::rt::Percentiles;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One closed-loop run.
#[derive(Clone, Debug, PartialEq)]
pub struct RealtimeConfig {
    /// The `sixbar` executable (it runs `plant` and `firmware`).
    pub sixbar_exe: PathBuf,
    /// Control period (microseconds): 1000 for 1 kHz, 200 for 5 kHz.
    pub period_us: u32,
    /// Run length of the firmware (seconds).
    pub duration_s: f64,
    /// CPU of the plant process, if pinned.
    pub cpu_plant: Option<usize>,
    /// CPU of the firmware process, if pinned.
    pub cpu_firmware: Option<usize>,
    /// Run both processes under SCHED_FIFO at this priority (their `--rt-priority`).
    pub rt_priority: Option<i32>,
    /// iceoryx2 file prefix of this run (unique).
    pub prefix: String,
    /// Where the plant writes its report.
    pub work_dir: PathBuf,
}

/// What the firmware and the plant reported.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RealtimeResult {
    /// Control period (microseconds).
    pub period_us: u32,
    /// Requested run length (seconds).
    pub duration_s: f64,
    /// Firmware periods run.
    pub periods: u64,
    /// Firmware wake-ups after the next deadline.
    pub deadline_misses: u64,
    /// Firmware deadlines skipped after misses.
    pub skipped_deadlines: u64,
    /// Reads that found no sensor frame young enough (the sensor timeout).
    pub sensor_timeouts: u64,
    /// Faults the controller entered (a sensor timeout of 10 ms faults it).
    pub controller_faults: u64,
    /// The controller's state at the end.
    pub final_state: String,
    /// Plant periods simulated.
    pub plant_periods: u64,
    /// Plant wake-ups after its next deadline.
    pub plant_deadline_misses: u64,
    /// Plant deadlines skipped.
    pub plant_skipped_deadlines: u64,
    /// Percentile entries: `realtime-<rate>-period-jitter`, `-wake-latency`, `-tick-cost`,
    /// `-data-age`, `-plant-step-cost`, `-plant-period-jitter` (in the report's `entries`, not
    /// repeated here in the JSON).
    #[serde(skip)]
    pub entries: Vec<Entry>,
}

/// The rate as it appears in entry names: `1khz`, `5khz`, else `<period>us`.
pub fn rate_name(period_us: u32) -> String {
    if period_us > 0 && 1000u32.is_multiple_of(period_us) {
        format!("{}khz", 1_000 / period_us)
    } else {
        format!("{period_us}us")
    }
}

fn percentiles(v: &Value) -> Option<Percentiles> {
    let f = |k: &str| v.get(k)?.as_f64();
    Some(Percentiles {
        samples: v.get("samples")?.as_u64()?,
        p50_us: f("p50_us")?,
        p90_us: f("p90_us")?,
        p99_us: f("p99_us")?,
        p999_us: f("p999_us")?,
        max_us: f("max_us")?,
    })
}

fn u64_at(v: &Value, path: &[&str]) -> Option<u64> {
    path.iter().try_fold(v, |v, k| v.get(k))?.as_u64()
}

/// A child that is terminated (SIGTERM, then SIGKILL) when dropped.
struct Managed(Option<Child>);

impl Drop for Managed {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = terminate(c.id());
            let end = Instant::now() + Duration::from_secs(5);
            while Instant::now() < end {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn(cmd: &mut Command, what: &str, cpu: Option<usize>) -> Result<Managed, BenchError> {
    let child = cmd.spawn().map_err(|e| BenchError::Io {
        what: format!("starting the {what} process"),
        source: e,
    })?;
    let managed = Managed(Some(child));
    if let (Some(cpu), Some(c)) = (cpu, managed.0.as_ref()) {
        let pid = libc::pid_t::try_from(c.id())
            .map_err(|_| BenchError::Realtime("pid out of range".into()))?;
        // the main thread, right after exec; threads it creates later inherit the mask
        pin(pid, &[cpu]).map_err(|e| BenchError::Io {
            what: format!("pinning the {what} process"),
            source: e,
        })?;
    }
    Ok(managed)
}

fn wait_exit(
    child: &mut Child,
    timeout: Duration,
) -> Result<Option<std::process::ExitStatus>, BenchError> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(s) = child.try_wait().map_err(|e| BenchError::Io {
            what: "waiting for a child".into(),
            source: e,
        })? {
            return Ok(Some(s));
        }
        if Instant::now() >= end {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs the plant and the firmware in real time for `config.duration_s` and collects their
/// reports.
pub fn run(config: &RealtimeConfig) -> Result<RealtimeResult, BenchError> {
    if config.period_us == 0 || !(config.duration_s.is_finite() && config.duration_s > 0.0) {
        return Err(BenchError::Invalid(
            "the real-time loop needs a period > 0 and a duration > 0".into(),
        ));
    }
    let instance = format!("bench-rt-{}", config.period_us);
    let ipc = IpcConfig::with_prefix(&instance, &config.prefix)?;
    let result = run_in(config, &instance);
    let _ = remove_domain_if_idle(&ipc);
    result
}

fn run_in(config: &RealtimeConfig, instance: &str) -> Result<RealtimeResult, BenchError> {
    std::fs::create_dir_all(&config.work_dir).map_err(|e| BenchError::Io {
        what: format!("creating {}", config.work_dir.display()),
        source: e,
    })?;
    let report_path = config
        .work_dir
        .join(format!("plant-{}.json", config.period_us));
    let period = config.period_us.to_string();
    let common = |cmd: &mut Command| {
        cmd.args([
            "--instance",
            instance,
            "--prefix",
            &config.prefix,
            "--clock",
            "realtime",
        ])
        .args(["--period-us", &period, "--quiet"])
        .stdin(Stdio::null());
        if let Some(p) = config.rt_priority {
            cmd.arg("--rt-priority").arg(p.to_string());
        }
    };
    let mut plant_cmd = Command::new(&config.sixbar_exe);
    plant_cmd.arg("plant");
    common(&mut plant_cmd);
    plant_cmd
        .arg("--report")
        .arg(&report_path)
        .stdout(Stdio::null());
    let mut fw_cmd = Command::new(&config.sixbar_exe);
    fw_cmd.arg("firmware");
    common(&mut fw_cmd);
    fw_cmd
        .args(["--json", "--duration", &config.duration_s.to_string()])
        .stdout(Stdio::piped());

    let mut plant = spawn(&mut plant_cmd, "plant", config.cpu_plant)?;
    let mut firmware = spawn(&mut fw_cmd, "firmware", config.cpu_firmware)?;
    let fw_child = firmware
        .0
        .as_mut()
        .ok_or_else(|| BenchError::Realtime("firmware not started".into()))?;
    let limit = Duration::from_secs_f64(config.duration_s) + Duration::from_secs(30);
    let Some(status) = wait_exit(fw_child, limit)? else {
        return Err(BenchError::Realtime(format!(
            "the firmware did not finish within {limit:?}"
        )));
    };
    let mut out = String::new();
    if let Some(mut so) = fw_child.stdout.take() {
        std::io::Read::read_to_string(&mut so, &mut out).map_err(|e| BenchError::Io {
            what: "reading the firmware summary".into(),
            source: e,
        })?;
    }
    firmware.0 = None;
    if !status.success() {
        return Err(BenchError::Realtime(format!(
            "the firmware failed ({status})"
        )));
    }
    let plant_child = plant
        .0
        .as_mut()
        .ok_or_else(|| BenchError::Realtime("plant not started".into()))?;
    terminate(plant_child.id()).map_err(|e| BenchError::Io {
        what: "stopping the plant".into(),
        source: e,
    })?;
    match wait_exit(plant_child, Duration::from_secs(10))? {
        Some(s) if s.success() => plant.0 = None,
        Some(s) => return Err(BenchError::Realtime(format!("the plant failed ({s})"))),
        None => {
            return Err(BenchError::Realtime(
                "the plant did not stop within 10 s of SIGTERM".into(),
            ));
        }
    }
    let fw: Value = serde_json::from_str(out.trim()).map_err(|e| {
        BenchError::Realtime(format!("the firmware summary is not JSON ({e}): {out:?}"))
    })?;
    let plant_report = read_json(&report_path)?;
    parse_reports(config, &fw, &plant_report)
}

fn read_json(path: &Path) -> Result<Value, BenchError> {
    let text = std::fs::read_to_string(path).map_err(|e| BenchError::Io {
        what: format!("reading {}", path.display()),
        source: e,
    })?;
    serde_json::from_str(&text)
        .map_err(|e| BenchError::Realtime(format!("{} is not JSON: {e}", path.display())))
}

/// Turns the firmware summary and the plant report into a result.
fn parse_reports(
    config: &RealtimeConfig,
    fw: &Value,
    plant: &Value,
) -> Result<RealtimeResult, BenchError> {
    let missing = |what: &str| BenchError::Realtime(format!("the reports lack {what}"));
    let rt = fw
        .get("realtime")
        .filter(|v| !v.is_null())
        .ok_or_else(|| missing("the firmware's realtime section"))?;
    let prt = plant
        .get("realtime")
        .filter(|v| !v.is_null())
        .ok_or_else(|| missing("the plant's realtime section"))?;
    let rate = rate_name(config.period_us);
    let mut entries = Vec::new();
    for (suffix, v) in [
        ("period-jitter", rt.pointer("/pacer/period_jitter")),
        ("wake-latency", rt.pointer("/pacer/wake_latency")),
        ("tick-cost", rt.get("tick_cost")),
        ("data-age", rt.get("data_age")),
        ("plant-step-cost", prt.get("step_cost")),
        ("plant-period-jitter", prt.pointer("/pacer/period_jitter")),
    ] {
        let p = v.and_then(percentiles).ok_or_else(|| missing(suffix))?;
        entries.push(Entry::from_percentiles_us(
            format!("realtime-{rate}-{suffix}"),
            Kind::Realtime,
            &p,
        ));
    }
    let get = |v: &Value, path: &[&str], what: &str| u64_at(v, path).ok_or_else(|| missing(what));
    Ok(RealtimeResult {
        period_us: config.period_us,
        duration_s: config.duration_s,
        periods: get(rt, &["pacer", "periods"], "periods")?,
        deadline_misses: get(rt, &["pacer", "deadline_misses"], "deadline misses")?,
        skipped_deadlines: get(rt, &["pacer", "skipped_deadlines"], "skipped deadlines")?,
        sensor_timeouts: get(fw, &["bank", "timeouts"], "bank timeouts")?,
        controller_faults: get(fw, &["faults"], "faults")?,
        final_state: fw
            .get("final_state")
            .and_then(Value::as_str)
            .unwrap_or("unknown")
            .to_owned(),
        plant_periods: get(prt, &["pacer", "periods"], "plant periods")?,
        plant_deadline_misses: get(prt, &["pacer", "deadline_misses"], "plant deadline misses")?,
        plant_skipped_deadlines: get(
            prt,
            &["pacer", "skipped_deadlines"],
            "plant skipped deadlines",
        )?,
        entries,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_names() {
        assert_eq!(rate_name(1000), "1khz");
        assert_eq!(rate_name(200), "5khz");
        assert_eq!(rate_name(333), "333us");
        assert_eq!(rate_name(2000), "2000us");
        assert_eq!(rate_name(0), "0us");
    }

    fn p(samples: u64, base: f64) -> Value {
        serde_json::json!({"samples": samples, "p50_us": base, "p90_us": base * 2.0, "p99_us": base * 3.0,
            "p999_us": base * 4.0, "max_us": base * 10.0})
    }

    #[test]
    fn parses_the_process_reports() {
        let fw = serde_json::json!({
            "ticks": 1000, "faults": 0, "final_state": "running (window 0, 0.9 s)",
            "bank": {"timeouts": 2},
            "realtime": {"pacer": {"period_us": 1000, "periods": 1000, "deadline_misses": 3, "skipped_deadlines": 4,
                "wake_latency": p(1000, 50.0), "period_jitter": p(999, 20.0)},
                "data_age": p(1000, 0.5), "tick_cost": p(1000, 8.0)}
        });
        let plant = serde_json::json!({"realtime": {"pacer": {"periods": 1010, "deadline_misses": 1, "skipped_deadlines": 1,
            "wake_latency": p(1010, 40.0), "period_jitter": p(1009, 15.0)}, "step_cost": p(1010, 120.0)}});
        let config = RealtimeConfig {
            sixbar_exe: "sixbar".into(),
            period_us: 1000,
            duration_s: 1.0,
            cpu_plant: None,
            cpu_firmware: None,
            rt_priority: None,
            prefix: "x_".into(),
            work_dir: std::env::temp_dir(),
        };
        let r = parse_reports(&config, &fw, &plant).unwrap();
        assert_eq!(
            (
                r.periods,
                r.deadline_misses,
                r.skipped_deadlines,
                r.sensor_timeouts
            ),
            (1000, 3, 4, 2)
        );
        assert_eq!((r.plant_periods, r.plant_deadline_misses), (1010, 1));
        let names: Vec<_> = r.entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "realtime-1khz-period-jitter",
                "realtime-1khz-wake-latency",
                "realtime-1khz-tick-cost",
                "realtime-1khz-data-age",
                "realtime-1khz-plant-step-cost",
                "realtime-1khz-plant-period-jitter"
            ]
        );
        assert_eq!(r.entries[0].samples, 999);
        assert_eq!(r.entries[0].p50_ns, 20_000);
        assert_eq!(r.entries[0].mean_ns, None, "the processes report no mean");
        assert_eq!(r.entries[4].max_ns, 1_200_000);

        let broken = serde_json::json!({"realtime": null});
        assert!(matches!(
            parse_reports(&config, &broken, &plant),
            Err(BenchError::Realtime(_))
        ));
    }

    #[test]
    fn bad_settings_are_refused() {
        let config = RealtimeConfig {
            sixbar_exe: "/nonexistent/sixbar".into(),
            period_us: 0,
            duration_s: 1.0,
            cpu_plant: None,
            cpu_firmware: None,
            rt_priority: None,
            prefix: "sxbtest_".into(),
            work_dir: std::env::temp_dir(),
        };
        assert!(matches!(run(&config), Err(BenchError::Invalid(_))));
        let config = RealtimeConfig {
            period_us: 1000,
            duration_s: f64::NAN,
            ..config
        };
        assert!(matches!(run(&config), Err(BenchError::Invalid(_))));
    }
}
