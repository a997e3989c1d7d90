//! `sixbar demo --record` and `sixbar firmware --record` end to end: the firmware process
//! records the run in the log format of `sixbar simulate --record`, `sixbar replay` reproduces
//! it bit for bit, `export` and `report` read it, a tampered log names the first diverging
//! tick, and a log stays readable when the plant or the firmware dies mid-run.

use sixbar_e2e::{Observer, Proc, Scratch, sixbar};
use sixbar_msgs::{ControllerFault, ControllerStateCode};
use sixbar_record::run::{Record, RunLog};
use sixbar_record::{LogWriter, OnDamage, read_log};
use std::path::Path;
use std::time::Duration;

fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// Runs `sixbar ARGS` to a successful end.
fn run_ok(s: &Scratch, name: &str, args: &[String]) -> Proc {
    let mut p = Proc::spawn(s, name, &sixbar(), args);
    p.wait_success(Duration::from_secs(120));
    p
}

fn log_of(path: &Path) -> RunLog {
    read_log::<Record>(path, OnDamage::Stop)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// What the controller saw and did, in order, as exact text (`Debug` of `f32`/`f64` is the
/// shortest round-trip form, so equal text is equal bits): operator commands, readings,
/// sensor faults, commands, failed commands. Telemetry is left out.
fn control_records(log: &RunLog) -> Vec<String> {
    log.records
        .iter()
        .filter(|r| !matches!(r, Record::Telemetry(_)))
        .map(|r| format!("{r:?}"))
        .collect()
}

fn telemetry_times(log: &RunLog) -> Vec<u64> {
    log.records
        .iter()
        .filter_map(|r| match r {
            Record::Telemetry(t) => Some(t.time_us),
            _ => None,
        })
        .collect()
}

#[test]
fn demo_record_is_simulate_record_and_replays_exports_and_reports() {
    let s = Scratch::new("demo-record");
    let (sim_log, demo_log) = (s.path("sim.log"), s.path("demo.log"));
    // a timetable run with a reference heading for its metrics: both logs carry it
    let run = ["--duration", "5", "--heading", "30"];
    let mut a = strings(&["simulate", "--json", "--record"]);
    a.push(sim_log.display().to_string());
    a.extend(strings(&run));
    run_ok(&s, "simulate", &a);
    let mut a = strings(&["demo", "--json", "--record"]);
    a.push(demo_log.display().to_string());
    a.extend(s.ipc_args());
    a.extend(strings(&run));
    let demo = run_ok(&s, "demo", &a).json();
    assert_eq!(demo["firmware"]["record"]["lost"], 0, "{demo}");

    let (sim, rec) = (log_of(&sim_log), log_of(&demo_log));
    assert!(rec.is_complete(), "{:?}", rec.problems());
    assert_eq!(rec.header.source, "demo");
    assert_eq!(rec.header.metrics_heading_rad, Some(30f64.to_radians()));
    assert_eq!(
        sim.header.metrics_heading_rad,
        rec.header.metrics_heading_rad
    );
    assert_eq!(rec.header.tool, sim.header.tool);
    assert_eq!(rec.header.robot, sim.header.robot);
    assert_eq!(rec.header.gait_table, sim.header.gait_table);
    assert_eq!(
        (rec.header.string_law.as_str(), rec.header.dt_s),
        (sim.header.string_law.as_str(), sim.header.dt_s)
    );
    // the lockstep demo's firmware saw and did exactly what simulate's controller did
    let (sim_c, demo_c) = (control_records(&sim), control_records(&rec));
    assert_eq!(demo_c.len(), sim_c.len());
    assert!(demo_c == sim_c, "the demo's control records differ");
    assert_eq!(
        telemetry_times(&rec),
        telemetry_times(&sim),
        "telemetry at the same instants"
    );

    let replay = run_ok(
        &s,
        "replay",
        &strings(&["replay", demo_log.to_str().unwrap()]),
    );
    let out = replay.stdout();
    assert!(out.contains("identical: 5000 of 5000"), "{out}");
    assert!(out.contains("bit-identical"), "{out}");

    let csv = s.path("csv");
    run_ok(
        &s,
        "export",
        &strings(&[
            "export",
            demo_log.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ]),
    );
    let lines = |f: &str| {
        std::fs::read_to_string(csv.join(f))
            .unwrap_or_else(|e| panic!("{f}: {e}"))
            .lines()
            .count()
    };
    assert_eq!(lines("commands.csv"), 1 + 5000);
    assert_eq!(lines("sensors.csv"), 1 + 5000);
    assert_eq!(
        lines("telemetry.csv"),
        1 + 501,
        "every 10 ms from t = 0 to 5 s"
    );
    assert_eq!(lines("operators.csv"), 1 + 1);
    let header: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(csv.join("header.json")).unwrap()).unwrap();
    assert_eq!(header["source"], "demo");

    let figures = s.path("report");
    run_ok(
        &s,
        "report",
        &strings(&[
            "report",
            demo_log.to_str().unwrap(),
            "--out",
            figures.to_str().unwrap(),
            "--no-animation",
        ]),
    );
    for f in [
        "fig06_07_bar_lengths.png",
        "fig12_com_path.png",
        "metrics.md",
    ] {
        assert!(figures.join(f).is_file(), "{f} missing");
    }

    // one flipped bit in one recorded command: replay names that tick and only that one
    let tampered = s.path("tampered.log");
    let mut w = LogWriter::new(std::fs::File::create(&tampered).unwrap(), &rec.header).unwrap();
    let mut commands = 0;
    for r in &rec.records {
        let mut r = r.clone();
        if let Record::Command(c) = &mut r {
            if commands == 3210 {
                c.target_length_m[2] = f32::from_bits(c.target_length_m[2].to_bits() ^ 1);
            }
            commands += 1;
        }
        w.record(&r).unwrap();
    }
    w.finish().unwrap();
    let mut p = Proc::spawn(
        &s,
        "replay-tampered",
        &sixbar(),
        &strings(&["replay", tampered.to_str().unwrap()]),
    );
    let status = p.wait(Duration::from_secs(60));
    assert_eq!(status.code(), Some(2), "{}", p.output());
    let err = p.stderr();
    assert!(
        err.contains("1 of 5000 commands differ")
            && err.contains("first at tick 3210 (command #3210"),
        "{err}"
    );
    assert!(err.contains("L3 differ"), "{err}");
    assert!(
        p.stdout().contains("identical: 4999 of 5000"),
        "{}",
        p.stdout()
    );
}

fn plant(s: &Scratch, name: &str) -> Proc {
    let mut a = strings(&["plant", "--quiet"]);
    a.extend(s.ipc_args());
    Proc::spawn(s, name, &sixbar(), &a)
}

/// A lockstep firmware that records to `log` and times a read out after 50 ms of silence.
fn recording_firmware(s: &Scratch, log: &Path) -> Proc {
    let mut a = strings(&[
        "firmware",
        "--json",
        "--duration",
        "600",
        "--lockstep-timeout-ms",
        "50",
        "--record",
    ]);
    a.push(log.display().to_string());
    a.extend(s.ipc_args());
    Proc::spawn(s, "firmware", &sixbar(), &a)
}

fn running_after(o: &Observer, t_us: u64) -> bool {
    o.command
        .is_some_and(|c| c.controller_state() == ControllerStateCode::Running && c.time_us > t_us)
}

#[test]
fn a_plant_that_dies_mid_run_leaves_a_replayable_log() {
    let s = Scratch::new("record-plant-dies");
    let log = s.path("fw.log");
    let mut p1 = plant(&s, "plant1");
    let mut fw = recording_firmware(&s, &log);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(20), |o| running_after(o, 500_000)),
        "the gait did not start\n{}",
        fw.output()
    );
    p1.kill9();
    assert!(
        obs.until(Duration::from_secs(5), |o| o.command.is_some_and(|c| c
            .controller_fault()
            == ControllerFault::SensorTimeout)),
        "no sensor-timeout fault after the plant died\n{}",
        fw.output()
    );
    // a new plant: the firmware re-homes (Reset, Start) and runs again, still recording
    let last_us = obs.command.map_or(0, |c| c.time_us);
    let mut p2 = plant(&s, "plant2");
    assert!(
        obs.until(Duration::from_secs(20), |o| running_after(o, last_us)),
        "the firmware did not recover on the new plant\n{}",
        fw.output()
    );
    fw.interrupt(); // SIGINT: the loop ends, the log is closed
    fw.wait_success(Duration::from_secs(10));
    let summary = fw.json();
    assert_eq!(summary["terminated_by_signal"], true);
    assert_eq!(summary["record"]["lost"], 0);
    p2.terminate();
    p2.wait_success(Duration::from_secs(10));

    let rec = log_of(&log);
    assert!(rec.is_complete(), "closed on SIGINT: {:?}", rec.problems());
    assert_eq!(rec.header.source, "firmware");
    let faults = rec
        .records
        .iter()
        .filter(|r| matches!(r, Record::SensorFault { .. }))
        .count();
    assert!(faults > 0, "the silence of the dead plant is in the log");
    let operators: Vec<&str> = rec
        .records
        .iter()
        .filter_map(|r| match r {
            Record::Operator {
                frame,
                accepted: true,
                ..
            } => frame.command().map(|c| c.name()),
            _ => None,
        })
        .collect();
    assert_eq!(
        operators,
        ["start", "reset", "start"],
        "autostart, recovery"
    );
    assert!(
        rec.records
            .iter()
            .any(|r| matches!(r, Record::Telemetry(_))),
        "telemetry subscribed and recorded"
    );

    let replay = run_ok(&s, "replay", &strings(&["replay", log.to_str().unwrap()]));
    assert!(
        replay.stdout().contains("bit-identical"),
        "{}",
        replay.output()
    );
}

#[test]
fn a_killed_firmware_leaves_a_log_that_replays_up_to_the_cut() {
    let s = Scratch::new("record-fw-killed");
    let log = s.path("fw.log");
    let mut p = plant(&s, "plant");
    let mut fw = recording_firmware(&s, &log);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(20), |o| running_after(o, 1_000_000)),
        "the gait did not start\n{}",
        fw.output()
    );
    fw.kill9();
    p.terminate();
    p.wait_success(Duration::from_secs(10));

    let rec = log_of(&log);
    assert!(rec.end.is_none(), "no end frame after SIGKILL");
    let commands = rec
        .records
        .iter()
        .filter(|r| matches!(r, Record::Command(_)))
        .count();
    assert!(
        commands > 500,
        "the recorder flushed as it went: {commands}"
    );
    // it replays bit for bit up to the cut, and exits 4: not the whole run
    let mut replay = Proc::spawn(
        &s,
        "replay",
        &sixbar(),
        &strings(&["replay", log.to_str().unwrap()]),
    );
    assert_eq!(
        replay.wait(Duration::from_secs(120)).code(),
        Some(4),
        "{}",
        replay.output()
    );
    assert!(
        replay.stderr().contains("no end frame") && replay.stderr().contains("not the whole run"),
        "{}",
        replay.output()
    );
    assert!(
        replay.stdout().contains("bit-identical"),
        "{}",
        replay.output()
    );
}
