//! `sixbar simulate` end to end: the real binary, short runs.

use std::process::Command;

fn sixbar(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sixbar"))
        .arg("simulate")
        .args(args)
        .output()
        .expect("run sixbar")
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn writes_the_trajectory_csv_and_reports_metrics_beside_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("run.csv");
    let out = sixbar(&["--duration", "1", "--out", csv.to_str().unwrap(), "--json"]);
    let v = json(&out);
    let m = &v["metrics"];
    assert!((m["duration_s"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    assert!(m["distance_m"].as_f64().unwrap() > 0.0);
    assert!(
        (m["total_stroke_m"].as_f64().unwrap() - 0.0).abs() < 0.05,
        "L1 and L6 start extending slowly"
    );
    assert_eq!(v["paper"]["distance_m"].as_f64().unwrap(), 5.0718);
    assert_eq!(v["paper"]["stroke_per_distance"].as_f64().unwrap(), 0.284);
    assert_eq!(v["settle"]["contact_nodes"], serde_json::json!([4, 10, 11]));
    assert_eq!(v["lockstep"]["commands_rejected"], 0);

    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..7],
        &["t", "com_x", "com_y", "com_z", "n1_x", "n1_y", "n1_z"]
    );
    assert_eq!(header[39], "n12_z");
    assert!(
        header.contains(&"len_L6") && header.contains(&"force_L1") && header.contains(&"fn_n12")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 101, "t = 0 .. 1 s every 10 ms");
    assert_eq!(rows[0][0], 0.0);
    assert!((rows[100][0] - 1.0).abs() < 1e-12);
    for r in &rows {
        assert_eq!(r.len(), header.len());
        assert!(
            r[3] > 0.05 && r[3] < 0.2,
            "COM height in metres, z up: {}",
            r[3]
        );
    }
    assert_eq!(v["csv_rows"], 101);
}

#[test]
fn the_same_run_gives_the_same_bits() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.csv");
    let b = dir.path().join("b.csv");
    assert!(
        sixbar(&["--duration", "0.5", "--out", a.to_str().unwrap()])
            .status
            .success()
    );
    assert!(
        sixbar(&["--duration", "0.5", "--out", b.to_str().unwrap()])
            .status
            .success()
    );
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn prints_the_comparison_in_plain_words() {
    let out = sixbar(&["--duration", "0.5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("Table 2 is not an equilibrium"), "{text}");
    assert!(
        text.contains("5.0718") && text.contains("0.314") && text.contains("0.284"),
        "{text}"
    );
    assert!(text.contains("of the paper's claimed 5.0718 m"), "{text}");
}

#[test]
fn options_select_the_string_law_rest_face_step_and_gait() {
    let dir = tempfile::tempdir().unwrap();
    let gait = dir.path().join("gait.txt");
    std::fs::write(&gait, "L1 +-\nL2 00\nL3 00\nL4 00\nL5 00\nL6 00\n").unwrap();
    let v = json(&sixbar(&[
        "--duration",
        "0.3",
        "--json",
        "--string-law",
        "tension-only",
        "--rest-face",
        "5,7,12",
        "--dt",
        "0.0005",
        "--gait",
        gait.to_str().unwrap(),
    ]));
    assert_eq!(v["plant"]["string_law"], "tension-only");
    assert_eq!(v["plant"]["dt_s"], 0.0005);
    assert_eq!(v["settle"]["rest_face"], serde_json::json!([4, 6, 11]));
    assert_eq!(v["gait"].as_str().unwrap(), gait.to_str().unwrap());
    let robot = dir.path().join("robot.toml");
    std::fs::write(&robot, "string_preload_n = 150.0\n").unwrap();
    let v = json(&sixbar(&[
        "--duration",
        "0.1",
        "--json",
        "--robot",
        robot.to_str().unwrap(),
    ]));
    let t: Vec<f64> = v["settle"]["string_tensions_n"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        t.iter().all(|&x| x > 5.0),
        "a 150 N preload keeps every string taut: {t:?}"
    );
}

#[test]
fn the_preload_pose_decides_whether_a_cable_robot_stands() {
    let settle = |extra: &[&str]| {
        let mut a = vec![
            "--duration",
            "0.01",
            "--json",
            "--string-law",
            "tension-only",
        ];
        a.extend_from_slice(extra);
        let v = json(&sixbar(&a));
        (
            v["plant"]["preload_pose"].clone(),
            v["settle"]["com_height_m"].as_f64().unwrap(),
            v["settle"]["slack_strings"].as_u64().unwrap(),
        )
    };
    // default for cables: the preload in the self-stressed form (the JSON names the pose used);
    // every cable taut
    let (pose, com, slack) = settle(&[]);
    assert_eq!(pose, "self-stressed");
    assert!(com > 0.08 && slack == 0, "com {com} m, {slack} slack");
    let (pose, com2, slack2) = settle(&["--preload-pose", "self-stressed"]);
    assert_eq!(pose, "self-stressed");
    assert_eq!((com2, slack2), (com, slack));
    // the paper's reading: no prestress left, the cable net collapses
    let (pose, com, slack) = settle(&["--preload-pose", "table2"]);
    assert_eq!(pose, "table2");
    assert!(com < 0.05 && slack > 0, "com {com} m, {slack} slack");
}

#[test]
fn bad_options_are_refused_with_clear_errors() {
    let err = |args: &[&str]| {
        let out = sixbar(args);
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8(out.stderr).unwrap()
    };
    let e = err(&["--rest-face", "1,2,3"]);
    assert!(
        e.contains("n1,n2,n3 is not a face") && e.contains("n5,n11,n12"),
        "{e}"
    );
    assert!(err(&["--rest-face", "1,2"]).contains("three node numbers"));
    assert!(err(&["--rest-face", "0,2,3"]).contains("not in 1..=12"));
    assert!(err(&["--string-law", "rubber"]).contains("unknown string law"));
    assert!(err(&["--preload-pose", "loose"]).contains("`table2` or `self-stressed`"));
    assert!(err(&["--dt", "0.0003"]).contains("whole number of substeps"));
    assert!(err(&["--duration", "0"]).contains("--duration"));
    let e = err(&["--duration", "0.0005"]);
    assert!(
        e.contains("--duration 0.0005 s is shorter than one control period (0.001 s)"),
        "{e}"
    );
    let csv = tempfile::tempdir().unwrap();
    let csv = csv.path().join("run.csv");
    let csv = csv.to_str().unwrap();
    assert!(err(&["--every", "0.05", "--out", csv]).contains("at most 0.01"));
    assert!(err(&["--every", "0", "--out", csv]).contains("positive number of seconds"));
    // a sample period with no CSV to sample into
    let e = err(&["--every", "0.005"]);
    assert!(e.contains("--out"), "{e}");
    // a huge or tiny number is echoed in exponent form, not as 300 digits
    assert!(err(&["--duration", "1e308"]).contains("got 1e308 s"));
    assert!(err(&["--dt", "1e-300"]).contains("`dt_s` = 1e-300:"));
    let e = err(&["--every", "0.0005", "--out", csv]);
    assert!(
        e.contains("0.0005 s is shorter than the control period (0.001 s)"),
        "{e}"
    );
    assert!(
        !std::path::Path::new(csv).exists(),
        "a refused run wrote {csv}"
    );
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    std::fs::write(&robot, "bar_mass_kg = -1.0\n").unwrap();
    assert!(err(&["--robot", robot.to_str().unwrap()]).contains("bar_mass_kg"));
    // one file for both outputs: refused before the run, nothing written
    let same = dir.path().join("run.x");
    let e = err(&[
        "--duration",
        "0.1",
        "--out",
        same.to_str().unwrap(),
        "--record",
        dir.path().join(".").join("run.x").to_str().unwrap(),
    ]);
    assert!(e.contains("--out and --record name the same file"), "{e}");
    assert!(!same.exists());
    // through a link to a file the run would create, and through a hard link
    let target = dir.path().join("target.bin");
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let hard = dir.path().join("hard.bin");
    std::fs::write(&hard, "x").unwrap();
    let hard2 = dir.path().join("hard2.bin");
    std::fs::hard_link(&hard, &hard2).unwrap();
    for (out, record) in [(&link, &target), (&target, &link), (&hard2, &hard)] {
        let e = err(&[
            "--duration",
            "0.1",
            "--out",
            out.to_str().unwrap(),
            "--record",
            record.to_str().unwrap(),
        ]);
        assert!(e.contains("--out and --record name the same file"), "{e}");
    }
    assert!(!target.exists());
    // a robot too stiff for the step: the divergence is named as such, with the way out
    std::fs::write(&robot, "string_stiffness_n_per_m = 1e6\n").unwrap();
    let e = err(&[
        "--robot",
        robot.to_str().unwrap(),
        "--dt",
        "1e-3",
        "--duration",
        "1",
    ]);
    assert!(
        e.contains("no longer finite") && e.contains("try a smaller --dt"),
        "{e}"
    );
}

#[test]
fn bench_reports_steps_per_second_and_the_real_time_factor() {
    let v = json(&sixbar(&["--duration", "1", "--bench", "--json"]));
    // the default step is 0.125 ms: eight physics steps per 1 ms control period
    assert_eq!(v["physics_steps"], 8000);
    assert!(v["steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(v["real_time_factor"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_plant_checks_its_report_path_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("missing-dir").join("plant.json");
    let out = Command::new(env!("CARGO_BIN_EXE_sixbar"))
        .args(["plant", "--instance", "report-path-check", "--report"])
        .arg(&report)
        .output()
        .expect("run sixbar plant");
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{e}");
    assert!(e.contains("(for --report)"), "{e}");
}

#[test]
fn a_run_too_short_to_move_prints_no_inf() {
    let out = sixbar(&["--duration", "0.001", "--dt", "1e-3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // one control period: the shortest run there is (an unmoved robot's SPD is "undefined",
    // `spd_text`'s unit test)
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(!text.contains("inf"), "{text}");
    assert!(
        text.contains("the schedule does not tip the robot onto another face"),
        "{text}"
    );
    // the first 5 s of Table 4 tip the robot once: said as such, not "1 times"
    let out = sixbar(&["--duration", "5", "--dt", "1e-3"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("tips the robot once onto a neighbouring face"),
        "{text}"
    );
}

#[test]
fn degenerate_process_options_are_refused_before_connecting() {
    for (args, want) in [
        (
            &["plant", "--command-timeout-ms", "0"][..],
            "--command-timeout-ms must be > 0",
        ),
        (
            &["plant", "--telemetry-every", "0"],
            "--telemetry-every must be at least 1",
        ),
        (
            &["ctl", "start", "--timeout-ms", "0"],
            "--timeout-ms must be > 0",
        ),
        (
            &["firmware", "--lockstep-timeout-ms", "0"],
            "--lockstep-timeout-ms must be > 0",
        ),
        (&["firmware", "--ticks", "0"], "--ticks must be at least 1"),
        (
            &["firmware", "--duration", "0"],
            "--duration must be a positive number",
        ),
        (
            &["firmware", "--lockstep-give-up-s", "0"],
            "--lockstep-give-up-s must be a positive number of seconds",
        ),
        (
            &["plant", "--spin-us", "5000"],
            "--spin-us 5000 must be shorter than the control period (1000 us)",
        ),
        (
            &["firmware", "--spin-us", "1000"],
            "--spin-us 1000 must be shorter than the control period (1000 us)",
        ),
        (&["firmware", "--duration", "1e308"], "at most 1e6 s"),
    ] {
        // should a check be missed, the process fails fast instead of waiting for a peer
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sixbar"));
        cmd.args(args).args(["--instance", "degenerate-options"]);
        if args[0] == "firmware" {
            cmd.args(["--connect-timeout-ms", "100"]);
        }
        let out = cmd.output().expect("run sixbar");
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(e.contains(want), "{args:?}: {e}");
    }
}

/// A run whose controller faults (Table 4 with cables asks more than the servo's 400 N at
/// 4.37 s) goes on with the bars held and is reported whole, alone or in an ensemble, and the
/// command then exits 3.
#[test]
fn a_faulted_run_is_reported_whole_and_exits_3() {
    let run = [
        "--duration",
        "5",
        "--dt",
        "1e-3",
        "--string-law",
        "tension-only",
        "--json",
    ];
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("faulted.log");
    let out = sixbar(&[&run[..], &["--record", log.to_str().unwrap()]].concat());
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["metrics"]["duration_s"], 5.0);
    let fault = v["fault"].as_str().unwrap();
    assert!(
        fault.starts_with("controller fault at 4.372 s: actuator L1"),
        "{fault}"
    );
    // the report of its log measures the same window, and says so
    let rep = dir.path().join("report");
    let out = Command::new(env!("CARGO_BIN_EXE_sixbar"))
        .args(["report", log.to_str().unwrap(), "--no-animation", "--out"])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let md = std::fs::read_to_string(rep.join("metrics.md")).unwrap();
    assert!(md.contains("| Duration (s) | 5.00 |"), "{md}");
    assert!(
        md.contains(
            "| Controller fault | actuator fault at 4.372 s; the bars were held from there |"
        ),
        "{md}"
    );
    let d = v["metrics"]["distance_m"].as_f64().unwrap();
    assert!(
        md.contains(&format!("| Net COM displacement D (m) | {d:.4} |")),
        "{md}"
    );
    let out = sixbar(&[&run[..], &["--ensemble"]].concat());
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let e: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    let members = e["members"].as_array().unwrap();
    assert_eq!(members.len(), 9);
    assert!(members.iter().all(|m| m["fault"].is_string()), "{e}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("in 9 of 9 members"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
