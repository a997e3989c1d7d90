//! Faults across the process boundary, in real time: a plant killed with SIGKILL and started
//! again, a firmware killed and started again. The survivor keeps running, detects the silence,
//! recovers when the peer is back, and no file is left behind.

use sixbar_e2e::{Observer, Proc, Scratch, firmware, sixbar};
use sixbar_msgs::{ControllerFault, ControllerStateCode, PlantFlags};
use std::time::{Duration, Instant};

fn plant(s: &Scratch, name: &str, extra: &[&str]) -> Proc {
    let mut args = vec!["plant".to_string(), "--clock".into(), "realtime".into()];
    args.extend(s.ipc_args());
    args.extend(extra.iter().map(|a| a.to_string()));
    Proc::spawn(s, name, &sixbar(), &args)
}

/// The two tests run one after the other: each has two real-time processes at 1 kHz, and a
/// 2-core machine shared with the rest of the suite is loaded enough.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn firmware_proc(s: &Scratch, name: &str, extra: &[&str]) -> Proc {
    // 100 ms instead of the default 10 ms: a busy 2-core machine can stall a process for tens
    // of milliseconds (39 ms once, with 30 ms here) and fault the controller before the test
    // kills anything; the detection is what is tested, within 1.5 s
    let mut args = vec![
        "--clock".to_string(),
        "realtime".into(),
        "--json".into(),
        "--sensor-timeout-ms".into(),
        "100".into(),
    ];
    args.extend(s.ipc_args());
    args.extend(extra.iter().map(|a| a.to_string()));
    Proc::spawn(s, name, &firmware(), &args)
}

#[test]
fn plant_killed_and_restarted() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = Scratch::new("plant-restart");
    let mut p1 = plant(&s, "plant1", &[]);
    let mut fw = firmware_proc(&s, "firmware", &[]);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(10), |o| o.command.is_some_and(|c| c
            .controller_state()
            == ControllerStateCode::Running)),
        "the gait did not start\n{}\n{}",
        fw.output(),
        p1.output()
    );

    // kill it with a bar well out of its retracted length: the new plant's bars are all
    // retracted, so homing from the last command instead of the measured lengths would fault
    assert!(
        obs.until(Duration::from_secs(15), |o| o
            .command
            .is_some_and(|c| c.target_length_m.iter().any(|&l| l > 0.2))),
        "no bar extended beyond 0.2 m\n{}",
        fw.output()
    );
    p1.kill9();
    let killed = Instant::now();
    assert!(
        obs.until(Duration::from_secs(2), |o| o.command.is_some_and(|c| c
            .controller_fault()
            == ControllerFault::SensorTimeout)),
        "no sensor-timeout fault after the plant died\n{}",
        fw.output()
    );
    // 100 ms sensor timeout at 1 kHz; generous bound for a loaded 2-core machine
    assert!(
        killed.elapsed() < Duration::from_millis(1500),
        "fault seen after {:?}",
        killed.elapsed()
    );
    assert!(fw.running(), "the firmware survives the plant");

    let mut p2 = plant(&s, "plant2", &[]);
    assert!(
        obs.until(Duration::from_secs(10), |o| o.command.is_some_and(|c| c
            .controller_state()
            == ControllerStateCode::Running)),
        "the firmware did not re-home and continue on the new plant\n{}",
        fw.output()
    );
    fw.terminate();
    fw.wait_success(Duration::from_secs(5));
    p2.terminate();
    p2.wait_success(Duration::from_secs(5));

    let summary = fw.json();
    assert_eq!(summary["plant_restarts"], 1, "{summary}");
    assert_eq!(summary["recoveries"], 1, "{summary}");
    assert_eq!(summary["terminated_by_signal"], true);
    assert!(summary["bank"]["timeouts"].as_u64().unwrap() > 0);
    assert!(
        fw.stderr().contains("the plant restarted"),
        "{}",
        fw.stderr()
    );
    assert!(
        !fw.stderr().contains("tracking error"),
        "re-homed from the old plant's lengths\n{}",
        fw.stderr()
    );
    drop(obs);
    assert_eq!(
        s.leftovers(),
        Vec::<std::path::PathBuf>::new(),
        "the dead plant's resources were cleaned up"
    );
}

#[test]
fn firmware_killed_and_restarted() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let s = Scratch::new("fw-restart");
    let mut p = plant(&s, "plant", &["--json", "--command-timeout-ms", "20"]);
    let mut fw1 = firmware_proc(&s, "firmware1", &[]);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(10), |o| o
            .sensor
            .is_some_and(|f| f.answers_sequence > 50)),
        "the plant did not get commands\n{}",
        p.output()
    );
    let before = obs.sensor.unwrap().answers_sequence;

    fw1.kill9();
    assert!(
        obs.until(Duration::from_secs(2), |o| o.sensor.is_some_and(|f| f
            .flags()
            .has(PlantFlags::BRAKED | PlantFlags::COMMAND_TIMEOUT))),
        "the plant did not brake when the commands stopped\n{}",
        p.output()
    );
    assert!(p.running(), "the plant survives the firmware");
    let braked_at = obs.sensor.unwrap();
    assert!(
        braked_at
            .status
            .iter()
            .all(|&b| b & sixbar_hal::Status::BRAKED != 0),
        "every bar reports BRAKED"
    );

    let mut fw2 = firmware_proc(&s, "firmware2", &["--duration", "0.5"]);
    fw2.wait_success(Duration::from_secs(15));
    let last = obs.poll().sensor.unwrap();
    assert!(
        last.answers_sequence > before + 400,
        "the new firmware took over: #{before} -> #{}",
        last.answers_sequence
    );
    p.terminate();
    p.wait_success(Duration::from_secs(5));
    let report = p.json();
    assert_eq!(report["commands"]["firmware_sessions"], 2, "{report}");
    assert_eq!(
        report["commands"]["rejected"]["stale_sequence"], 0,
        "the new firmware continued the sequence"
    );
    assert!(report["commands"]["command_timeouts"].as_u64().unwrap() >= 1);
    assert!(
        p.stderr().contains("dead node"),
        "the survivor cleaned up the dead firmware\n{}",
        p.stderr()
    );
    drop(obs);
    assert_eq!(s.leftovers(), Vec::<std::path::PathBuf>::new());
}

/// Lockstep: a firmware whose settings do not fit the plant's (another control period, a wider
/// stroke) refuses at once; one whose plant is gone ends with an error after
/// `--lockstep-give-up-s` instead of waiting the lockstep timeout once per tick for hours, and
/// its recording is complete up to there.
#[test]
fn a_lockstep_firmware_gives_up_on_a_dead_or_refusing_plant() {
    let s = Scratch::new("lockstep-give-up");
    let lockstep_plant = |name: &str, extra: &[&str]| {
        let mut args = vec!["plant".to_string()];
        args.extend(s.ipc_args());
        args.extend(extra.iter().map(|a| a.to_string()));
        Proc::spawn(&s, name, &sixbar(), &args)
    };
    let lockstep_firmware = |name: &str, log: &std::path::Path, extra: &[&str]| {
        let mut args: Vec<String> = [
            "--duration",
            "600",
            "--lockstep-give-up-s",
            "1",
            "--lockstep-timeout-ms",
            "100",
            "--record",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        args.push(log.display().to_string());
        args.extend(s.ipc_args());
        args.extend(extra.iter().map(|a| a.to_string()));
        Proc::spawn(&s, name, &firmware(), &args)
    };

    // a plant at another control period, or a firmware with a wider stroke than the plant's:
    // the firmware reads the plant's configuration and refuses before its first command
    let mut p = lockstep_plant("plant-500us", &["--period-us", "500", "--json"]);
    for (name, extra, expect) in [
        (
            "fw-period",
            &[][..],
            "the plant runs a 500 us control period and this controller 1000 us",
        ),
        (
            "fw-stroke",
            &["--period-us", "500", "--max-length-m", "0.3"][..],
            "the plant's bars stroke 0.18-0.26 m and this controller commands 0.18-0.3 m",
        ),
    ] {
        let log = s.path(&format!("{name}.log"));
        let mut fw = lockstep_firmware(name, &log, extra);
        let started = Instant::now();
        let status = fw.wait(Duration::from_secs(60));
        assert_eq!(status.code(), Some(1), "{}", fw.output());
        assert!(
            fw.stderr().contains("does not fit this firmware") && fw.stderr().contains(expect),
            "{}",
            fw.output()
        );
        // at once, not after the give-up time
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{:?}",
            started.elapsed()
        );
    }
    p.terminate();
    p.wait(Duration::from_secs(10));
    let report = p.json();
    assert_eq!(report["commands"]["accepted"], 0, "{report}");
    let rejected = report["commands"]["rejected"].as_object().unwrap();
    assert!(
        rejected.values().all(|v| v == 0),
        "no command was sent: {report}"
    );
    assert_eq!(report["commands"]["refused_by_plant"], 0, "{report}");

    // a plant killed during the run
    let mut p = lockstep_plant("plant", &[]);
    let log = s.path("killed.log");
    let mut fw = lockstep_firmware("fw-killed", &log, &[]);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(20), |o| o.command.is_some_and(|c| c
            .controller_state()
            == ControllerStateCode::Running)),
        "the gait did not start\n{}",
        fw.output()
    );
    p.kill9();
    let killed = Instant::now();
    let status = fw.wait(Duration::from_secs(60));
    assert_eq!(status.code(), Some(1), "{}", fw.output());
    assert!(
        killed.elapsed() < Duration::from_secs(30),
        "{:?}",
        killed.elapsed()
    );
    assert!(
        fw.stderr().contains("the plant answered no command")
            && fw.stderr().contains("it died or hangs"),
        "{}",
        fw.output()
    );
    drop(obs);
    // what was recorded up to there replays bit for bit
    let mut replay = Proc::spawn(
        &s,
        "replay",
        &sixbar(),
        &["replay".to_string(), log.display().to_string()],
    );
    assert!(
        replay.wait(Duration::from_secs(60)).success(),
        "{}",
        replay.output()
    );
    assert!(
        replay.stdout().contains("bit-identical"),
        "{}",
        replay.output()
    );
}

#[test]
fn a_lockstep_plant_restart_counts_the_fault_the_recovery_resets() {
    // A lockstep plant killed mid-gait and started again: the first reading of the new plant
    // (all bars retracted) faults the controller on its tracking error in that very tick, and
    // the recovery resets it at once. The fault is logged and counted, not lost in the reset.
    let s = Scratch::new("lockstep-restart");
    let lockstep_plant = |name: &str| {
        let mut args = vec!["plant".to_string(), "-q".into()];
        args.extend(s.ipc_args());
        Proc::spawn(&s, name, &sixbar(), &args)
    };
    let mut p1 = lockstep_plant("plant1");
    let mut args: Vec<String> = ["--duration", "6", "--json"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.extend(s.ipc_args());
    let mut fw = Proc::spawn(&s, "firmware", &firmware(), &args);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(30), |o| o
            .command
            .is_some_and(|c| c.target_length_m.iter().any(|&l| l > 0.2))),
        "no bar extended beyond 0.2 m\n{}",
        fw.output()
    );
    p1.kill9();
    let mut p2 = lockstep_plant("plant2");
    assert_eq!(
        fw.wait(Duration::from_secs(60)).code(),
        Some(0),
        "{}",
        fw.output()
    );
    p2.terminate();
    p2.wait_success(Duration::from_secs(10));
    let summary = fw.json();
    assert_eq!(summary["plant_restarts"], 1, "{summary}");
    assert_eq!(summary["recoveries"], 1, "{summary}");
    assert_eq!(summary["faults"], 1, "{summary}");
    let fault = summary["fault"].as_str().unwrap();
    assert!(fault.contains("tracking error"), "{summary}");
    assert_eq!(summary["last_fault"], summary["fault"], "{summary}");
    let log = fw.stderr();
    let (faulted, restarted) = (
        log.find("running -> fault: tracking error"),
        log.find("the plant restarted"),
    );
    assert!(
        faulted.is_some() && faulted < restarted,
        "the fault is logged before the recovery\n{log}"
    );
    assert!(log.contains("reset (recover) -> idle"), "{log}");
}

#[test]
fn a_firmware_whose_model_options_differ_from_the_plants_says_so_and_does_not_record() {
    // the plant runs a 1 ms step; a firmware with the default options would write a log header
    // describing a 0.125 ms plant
    let s = Scratch::new("model-mismatch");
    let mut args = vec![
        "plant".to_string(),
        "-q".into(),
        "--dt".into(),
        "1e-3".into(),
    ];
    args.extend(s.ipc_args());
    let mut p = Proc::spawn(&s, "plant", &sixbar(), &args);
    let fw = |name: &str, extra: &[&str]| {
        let mut args: Vec<String> = ["--duration", "0.5", "--json"]
            .iter()
            .chain(extra)
            .map(|a| a.to_string())
            .collect();
        args.extend(s.ipc_args());
        let mut f = Proc::spawn(&s, name, &firmware(), &args);
        let status = f.wait(Duration::from_secs(60));
        (status.code(), f)
    };
    let log = s.path("fw.log");
    let (code, f) = fw("fw-record", &["--record", log.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{}", f.output());
    assert!(
        f.stderr()
            .contains("runs another model than this firmware's plant-model options")
            && f.stderr().contains("no command sent"),
        "{}",
        f.output()
    );
    // without a log it runs, says so, and the summary records it
    let (code, f) = fw("fw-warn", &[]);
    assert_eq!(code, Some(0), "{}", f.output());
    assert!(
        f.stderr().contains("warning: the plant runs another model"),
        "{}",
        f.output()
    );
    assert_eq!(f.json()["plant_model_matches"], false);
    // the plant's options: the same model
    let (code, f) = fw(
        "fw-same",
        &["--dt", "1e-3", "--record", log.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{}", f.output());
    assert_eq!(f.json()["plant_model_matches"], true);
    assert!(!f.stderr().contains("another model"), "{}", f.output());
    // `ctl status` shows the digest the firmwares compared with
    let mut args = vec!["ctl".to_string(), "status".into(), "--json".into()];
    args.extend(s.ipc_args());
    let mut st = Proc::spawn(&s, "status", &sixbar(), &args);
    st.wait_success(Duration::from_secs(30));
    let digest = st.json()["plant_config"]["model_digest"].clone();
    assert!(
        digest
            .as_str()
            .is_some_and(|d| d.len() == 8 && d != "00000000"),
        "{}",
        st.output()
    );
    // a recording firmware whose plant restarts with another model stops there: the rest of
    // the log would be of another plant than its header
    let mut args: Vec<String> = ["--duration", "600", "--dt", "1e-3", "--record"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.push(s.path("restart.log").display().to_string());
    args.extend(s.ipc_args());
    let mut long = Proc::spawn(&s, "fw-restart", &firmware(), &args);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(30), |o| o.command.is_some_and(|c| c
            .controller_state()
            == ControllerStateCode::Running)),
        "the gait did not start\n{}",
        long.output()
    );
    p.kill9();
    let mut args = vec!["plant".to_string(), "-q".into()];
    args.extend(s.ipc_args());
    let mut p2 = Proc::spawn(&s, "plant2", &sixbar(), &args);
    assert_eq!(
        long.wait(Duration::from_secs(60)).code(),
        Some(1),
        "{}",
        long.output()
    );
    assert!(
        long.stderr().contains("the restarted plant does not fit")
            && long.stderr().contains("runs another model"),
        "{}",
        long.output()
    );
    drop(obs);
    p2.terminate();
    p2.wait_success(Duration::from_secs(10));
}

/// A lockstep plant (`extra` options) with a CSV and a report, whose firmware is killed with
/// SIGKILL once the run is 0.3 s into its gait: (plant, csv, report).
fn plant_whose_firmware_dies(
    s: &Scratch,
    extra: &[&str],
) -> (Proc, std::path::PathBuf, std::path::PathBuf) {
    let (csv, report) = (s.path("run.csv"), s.path("plant.json"));
    let mut args: Vec<String> = vec!["plant".into()];
    args.extend(extra.iter().map(|a| a.to_string()));
    args.extend(["--out".into(), csv.display().to_string(), "--report".into()]);
    args.push(report.display().to_string());
    args.extend(s.ipc_args());
    let p = Proc::spawn(s, "plant", &sixbar(), &args);
    let mut fw_args: Vec<String> = vec!["--duration".into(), "600".into()];
    fw_args.extend(s.ipc_args());
    let mut fw = Proc::spawn(s, "fw", &firmware(), &fw_args);
    let mut obs = Observer::new(s);
    assert!(
        obs.until(Duration::from_secs(20), |o| o
            .sensor
            .is_some_and(|f| f.time_us > 300_000)),
        "the run did not get going\n{}",
        fw.output()
    );
    drop(obs);
    fw.kill9();
    (p, csv, report)
}

/// The report and the CSV agree (every row the report counts is in the file).
fn report_and_csv_agree(csv: &std::path::Path, report: &std::path::Path) -> u64 {
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    let rows = r["trajectory_rows"].as_u64().unwrap();
    assert!(rows > 20, "{r}");
    let text = std::fs::read_to_string(csv).unwrap();
    assert_eq!(
        text.lines().count() as u64,
        rows + 1,
        "the header and every row"
    );
    rows
}

/// `sixbar plant --once` (lockstep) whose firmware dies without a Hold ends by itself once it
/// has cleaned up the dead node: an error, and the report and CSV of the run up to there.
#[test]
fn a_once_plant_ends_when_its_firmware_dies() {
    let s = Scratch::new("once-firmware-dies");
    let (mut p, csv, report) = plant_whose_firmware_dies(&s, &["--once"]);
    let killed = Instant::now();
    let status = p.wait(Duration::from_secs(30));
    assert_eq!(status.code(), Some(2), "{}", p.output());
    assert!(
        killed.elapsed() < Duration::from_secs(10),
        "{:?}",
        killed.elapsed()
    );
    assert!(
        p.stderr()
            .contains("--once: the firmware died without a Hold"),
        "{}",
        p.output()
    );
    report_and_csv_agree(&csv, &report);
}

/// A plant that serves on (no `--once`) puts the run of a firmware that died on disk when it
/// removes the dead node: killed itself afterwards, it loses nothing of that run.
#[test]
fn a_serving_plant_saves_the_run_of_a_firmware_that_died() {
    let s = Scratch::new("serving-firmware-dies");
    let (mut p, csv, report) = plant_whose_firmware_dies(&s, &[]);
    assert!(
        sixbar_e2e::wait_until(Duration::from_secs(15), || report.exists()),
        "no report after the dead firmware was cleaned up\n{}",
        p.output()
    );
    p.kill9();
    report_and_csv_agree(&csv, &report);
}
