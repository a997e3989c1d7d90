//! `sixbar export`, `sixbar report` and `sixbar replay` on logs written by the recorder.

use sixbar_record::run::Record;
use sixbar_record::{LogWriter, synthetic};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sixbar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sixbar"))
        .args(args)
        .output()
        .expect("run sixbar")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A 12 s synthetic run (kinematic rolling robot, Table 4 bars) written as a log.
fn synthetic_log(dir: &Path) -> PathBuf {
    let (header, records) = synthetic::rolling_run(12.0, 10_000, 1);
    let path = dir.join("synthetic.log");
    let mut w = LogWriter::new(std::fs::File::create(&path).unwrap(), &header).unwrap();
    for r in &records {
        w.record::<Record>(r).unwrap();
    }
    w.finish().unwrap();
    path
}

#[test]
fn export_writes_one_table_per_frame_kind() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path());
    let csv = dir.path().join("csv");
    let out = export(&log, &csv);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("1201 rows") && stdout.contains("commands.csv"),
        "{stdout}"
    );
    let commands = std::fs::read_to_string(csv.join("commands.csv")).unwrap();
    assert_eq!(commands.lines().count(), 1 + 1201);
    assert!(
        commands
            .lines()
            .next()
            .unwrap()
            .starts_with("t_s,time_us,tick,sequence")
    );
    let header: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(csv.join("header.json")).unwrap()).unwrap();
    assert_eq!(header["source"], "synthetic");
}

#[test]
fn report_renders_the_figures_and_the_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path());
    let out_dir = dir.path().join("report");
    let out = sixbar(&[
        "report",
        log.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--speedup",
        "6",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).is_empty(),
        "no progress bar when stderr is not a terminal: {}",
        text(&out.stderr)
    );
    for f in [
        "fig06_07_bar_lengths.png",
        "fig12_com_path.png",
        "fig16_element_force_L6.png",
        "fig10_snapshots.png",
        "animation.gif",
        "metrics.md",
    ] {
        assert!(out_dir.join(f).is_file(), "{f} missing");
    }
    let md = std::fs::read_to_string(out_dir.join("metrics.md")).unwrap();
    assert!(md.contains("| Mean speed (m/s) |"), "{md}");
    assert!(
        text(&out.stdout).contains("animation: 21 frames"),
        "{}",
        text(&out.stdout)
    );
}

/// The last frame of a log (its end frame), delimiter included.
fn last_frame(bytes: &[u8]) -> &[u8] {
    let start = bytes[..bytes.len() - 1]
        .iter()
        .rposition(|&b| b == 0)
        .unwrap()
        + 1;
    &bytes[start..]
}

#[test]
fn an_end_frame_that_disagrees_with_the_records_is_a_warning_and_exit_status_4() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(synthetic_log(dir.path())).unwrap();
    let (header, records) = synthetic::rolling_run(12.0, 10_000, 1);
    // the end frames of other writes: three records more, and 7 records lost without a marker
    // in the log it is put on
    let end_of = |extra: usize, lost: u64| {
        let mut w = LogWriter::new(Vec::new(), &header).unwrap();
        for r in records.iter().chain(records.iter().take(extra)) {
            w.record::<Record>(r).unwrap();
        }
        w.lost(lost).unwrap();
        last_frame(&w.finish().unwrap().0).to_vec()
    };
    let body = &good[..good.len() - last_frame(&good).len()];
    let n = records.len();
    for (end, says) in [
        (
            end_of(3, 0),
            format!(
                "the end frame counts {} records but the log holds {n}",
                n + 3
            ),
        ),
        (
            end_of(0, 7),
            "the end frame counts 7 lost records but the log's lost markers add up to 0".into(),
        ),
    ] {
        let log = dir.path().join("end.log");
        std::fs::write(&log, [body, &end[..]].concat()).unwrap();
        let l = log.to_str().unwrap();
        let csv = dir.path().join("csv");
        let rep = dir.path().join("rep");
        for args in [
            vec!["export", l, "--csv", csv.to_str().unwrap()],
            vec![
                "report",
                l,
                "--out",
                rep.to_str().unwrap(),
                "--no-animation",
            ],
        ] {
            // the work is done, and the exit status says that the log was not whole
            let out = sixbar(&args);
            assert_eq!(
                out.status.code(),
                Some(4),
                "{args:?}: {}",
                text(&out.stderr)
            );
            let err = text(&out.stderr);
            assert!(
                err.contains("warning") && err.contains(&says) && err.contains("not whole"),
                "{args:?}: {err}"
            );
            assert!(text(&out.stdout).contains("wrote") || text(&out.stdout).contains("rows"));
        }
    }
}

/// `sixbar export LOG --csv DIR`.
fn export(log: &Path, csv: &Path) -> Output {
    sixbar(&[
        "export",
        log.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ])
}

#[test]
fn records_the_recorder_lost_make_a_log_incomplete() {
    // a clean log whose recorder lost 7 records in the middle: it says where, and the readers
    // warn and exit 4 (a replay would not have checked what was lost)
    let dir = tempfile::tempdir().unwrap();
    let (header, records) = synthetic::rolling_run(12.0, 10_000, 1);
    let mut w = LogWriter::new(Vec::new(), &header).unwrap();
    for (i, r) in records.iter().enumerate() {
        if i == records.len() / 2 {
            w.lost(7).unwrap();
        }
        w.record::<Record>(r).unwrap();
    }
    let log = dir.path().join("lossy.log");
    std::fs::write(&log, w.finish().unwrap().0).unwrap();
    let out = export(&log, &dir.path().join("csv"));
    assert_eq!(out.status.code(), Some(4), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(err.contains("7 records were lost by the recorder"), "{err}");
}

#[test]
fn a_truncated_log_is_read_up_to_the_damage_with_a_warning_and_exit_status_4() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path());
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.path().join("cut.log");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3 + 7]).unwrap();
    let csv = dir.path().join("csv");
    let out = export(&cut, &csv);
    assert_eq!(out.status.code(), Some(4), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("warning") && err.contains("truncated") && err.contains("byte offset"),
        "{err}"
    );
    assert!(
        err.contains("the tables in") && err.contains("exit status 4"),
        "{err}"
    );
    let rows = std::fs::read_to_string(csv.join("commands.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(rows > 600 && rows < 1201, "{rows}");
}

#[test]
fn replay_refuses_a_log_it_cannot_rebuild_the_controller_from() {
    let dir = tempfile::tempdir().unwrap();
    let log = synthetic_log(dir.path());
    let out = sixbar(&["replay", log.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no controller setup"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn files_that_are_not_logs_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("run.csv");
    std::fs::write(&p, "t,com_x\n0,0\n").unwrap();
    for cmd in ["replay", "report", "export"] {
        let mut args = vec![cmd, p.to_str().unwrap()];
        let out_dir = dir.path().join("o");
        if cmd == "report" {
            args.extend(["--out", out_dir.to_str().unwrap()]);
        } else if cmd == "export" {
            args.extend(["--csv", out_dir.to_str().unwrap()]);
        }
        let out = sixbar(&args);
        assert_eq!(out.status.code(), Some(2), "{cmd}");
        assert!(
            text(&out.stderr).contains("not a sixbar log"),
            "{cmd}: {}",
            text(&out.stderr)
        );
    }
    let out = sixbar(&["replay", dir.path().join("missing.log").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("missing.log"),
        "{}",
        text(&out.stderr)
    );
}

/// The markdown row `| name | value |` of a metrics.md.
fn metrics_row(md: &str, name: &str) -> String {
    md.lines()
        .find_map(|l| l.strip_prefix(&format!("| {name} | ")))
        .unwrap_or_else(|| panic!("no row {name:?} in {md}"))
        .trim_end_matches(" |")
        .to_owned()
}

#[test]
fn report_measures_the_drift_against_the_runs_heading_as_simulate_does() {
    let dir = tempfile::tempdir().unwrap();
    for gait in [&[][..], &["--gait", "rolling"][..]] {
        let log = dir.path().join("hd.log");
        let mut a = vec!["simulate", "--duration", "2", "--heading", "90", "--json"];
        a.extend_from_slice(gait);
        a.extend_from_slice(&["--record", log.to_str().unwrap()]);
        let sim = sixbar(&a);
        assert!(sim.status.success(), "{}", text(&sim.stderr));
        let sim: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
        let m = &sim["metrics"];
        assert_eq!(m["reference_heading_deg"], 90.0, "{sim}");
        let out = dir.path().join("rep");
        let rep = sixbar(&[
            "report",
            log.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--no-animation",
        ]);
        assert!(rep.status.success(), "{}", text(&rep.stderr));
        let md = std::fs::read_to_string(out.join("metrics.md")).unwrap();
        assert_eq!(
            metrics_row(&md, "Drift reference heading (deg)"),
            "90.0 (the run's heading)",
            "{gait:?}"
        );
        let drift = |k: &str| m[k].as_f64().unwrap();
        assert_eq!(
            metrics_row(&md, "Lateral drift, largest / final (m)"),
            format!(
                "{:.4} / {:+.4}",
                drift("lateral_drift_max_m"),
                drift("lateral_drift_final_m")
            ),
            "{gait:?}"
        );
    }
}

#[test]
fn report_refuses_a_speedup_the_telemetry_cannot_give_and_says_what_the_gif_holds() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("s2.log");
    let sim = sixbar(&[
        "simulate",
        "--duration",
        "2",
        "--record",
        log.to_str().unwrap(),
    ]);
    assert!(sim.status.success(), "{}", text(&sim.stderr));
    let out = dir.path().join("r");
    let report = |extra: &[&str]| {
        let mut a = vec![
            "report",
            log.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--gif-size",
            "160x100",
        ];
        a.extend_from_slice(extra);
        sixbar(&a)
    };
    for slow in ["0.05", "1e-9"] {
        let r = report(&["--speedup", slow]);
        assert_eq!(r.status.code(), Some(2), "{slow}");
        let err = text(&r.stderr);
        assert!(
            err.contains("telemetry frame every 0.01 s")
                && err.contains("the slowest is --speedup 0.1"),
            "{err}"
        );
        assert!(!out.exists(), "refused before writing anything");
    }
    let r = report(&["--speedup", "0.1"]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    assert!(
        text(&r.stdout).contains("animation: 201 frames, 20.10 s at 10.0 fps, 0.1x speed"),
        "{}",
        text(&r.stdout)
    );
    // 30 fps: delays of 3 and 4 cs, 1 s of playback per second of the run
    let r = report(&["--speedup", "1", "--fps", "30"]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    assert!(
        text(&r.stdout).contains("animation: 61 frames, 2.03 s at 30.0 fps, 1x speed"),
        "{}",
        text(&r.stdout)
    );
}

#[test]
fn simulate_record_then_replay_is_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("sim.log");
    let out = sixbar(&[
        "simulate",
        "--duration",
        "2",
        "--json",
        "--record",
        log.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("0 lost"),
        "{}",
        text(&out.stderr)
    );
    let replay = sixbar(&["replay", log.to_str().unwrap()]);
    assert!(
        replay.status.success(),
        "{}{}",
        text(&replay.stdout),
        text(&replay.stderr)
    );
    let stdout = text(&replay.stdout);
    assert!(stdout.contains("identical: 2000 of 2000"), "{stdout}");
    // a log cut short (a run killed mid-way) replays what it holds, but a determinism check of
    // half a run is not one of the run: exit status 4, `complete: false`
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.path().join("cut.log");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let replay = sixbar(&["replay", cut.to_str().unwrap(), "--json"]);
    assert_eq!(replay.status.code(), Some(4), "{}", text(&replay.stderr));
    let v: serde_json::Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(v["complete"], false);
    assert_eq!(v["bit_identical"], true);
    let n = v["commands"].as_u64().unwrap();
    assert!(n > 500 && n < 2000, "{n} commands before the cut");
    assert!(
        text(&replay.stderr).contains("replay bit for bit, not the whole run"),
        "{}",
        text(&replay.stderr)
    );
    let whole = sixbar(&["replay", log.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&whole.stdout).unwrap();
    assert_eq!(
        (whole.status.code(), &v["complete"]),
        (Some(0), &serde_json::json!(true))
    );
    // the demo records too (tests/record.rs); a path it cannot write is refused before any
    // process starts
    let demo = sixbar(&[
        "demo",
        "--duration",
        "1",
        "--record",
        "/nonexistent/dir/run.log",
    ]);
    assert_eq!(demo.status.code(), Some(2));
    assert!(
        text(&demo.stderr).contains("/nonexistent/dir does not exist"),
        "{}",
        text(&demo.stderr)
    );
}

#[test]
fn a_rolling_gait_log_replays_and_a_changed_goal_diverges() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("rolling.log");
    // springs and cables: the table is derived for the plant's strings, in the run and in replay
    for law in ["tension-only", "bidirectional"] {
        let out = sixbar(&[
            "simulate",
            "--gait",
            "rolling",
            "--heading",
            "45",
            "--string-law",
            law,
            "--duration",
            "3",
            "--json",
            "--record",
            log.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        let replay = sixbar(&["replay", log.to_str().unwrap()]);
        assert!(
            replay.status.success(),
            "{law}: {}{}",
            text(&replay.stdout),
            text(&replay.stderr)
        );
        assert!(
            text(&replay.stdout).contains("identical: 3000 of 3000"),
            "{law}: {}",
            text(&replay.stdout)
        );
    }

    // the same readings with the opposite heading: the gait plans another action
    let rec = sixbar_record::read_log::<Record>(&log, sixbar_record::OnDamage::Stop).unwrap();
    let mut header = rec.header.clone();
    let goal = &mut header.extra.get_mut("rolling").expect("the rolling setup")["goal"];
    assert_eq!(goal["kind"], "heading");
    goal["unit"] = serde_json::json!([
        -std::f64::consts::FRAC_1_SQRT_2,
        -std::f64::consts::FRAC_1_SQRT_2
    ]);
    let changed = dir.path().join("changed.log");
    let mut w = LogWriter::new(std::fs::File::create(&changed).unwrap(), &header).unwrap();
    for r in &rec.records {
        w.record(r).unwrap();
    }
    w.finish().unwrap();
    let replay = sixbar(&["replay", changed.to_str().unwrap()]);
    assert_eq!(replay.status.code(), Some(2), "{}", text(&replay.stdout));
    assert!(
        text(&replay.stderr).contains("replay diverged"),
        "{}",
        text(&replay.stderr)
    );
}
