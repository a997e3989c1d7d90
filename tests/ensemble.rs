//! `sixbar simulate --ensemble` as a user runs it: nine runs, the given robot's being the plain
//! `sixbar simulate` run, and the spread of the metrics in the JSON; `sixbar demo` refuses it.

use sixbar_e2e::{Proc, Scratch, sixbar};
use std::process::ExitStatus;
use std::time::Duration;

/// Runs `sixbar ARGS` to its end.
fn run(s: &Scratch, name: &str, args: &[&str]) -> (Proc, ExitStatus) {
    let a: Vec<String> = args.iter().map(|x| x.to_string()).collect();
    let mut p = Proc::spawn(s, name, &sixbar(), &a);
    let status = p.wait(Duration::from_secs(120));
    (p, status)
}

#[test]
fn ensemble_reports_nine_runs_and_their_spread() {
    let s = Scratch::new("ensemble");
    let short = ["--duration", "2", "--dt", "1e-3", "--json"];
    let (e, status) = run(
        &s,
        "ensemble",
        &[&["simulate", "--ensemble"][..], &short].concat(),
    );
    assert!(status.success(), "{}", e.output());
    let e = e.json();
    let (single, status) = run(&s, "single", &[&["simulate"][..], &short].concat());
    assert!(status.success(), "{}", single.output());
    let single = single.json();

    let members = e["members"].as_array().expect("members");
    assert_eq!(members.len(), 9);
    assert_eq!(members[0]["robot"], "as given");
    assert_eq!(members[0]["metrics"], single["metrics"]);
    let distances: Vec<f64> = members
        .iter()
        .map(|m| m["metrics"]["distance_m"].as_f64().unwrap())
        .collect();
    let d = &e["spread"]["distance_m"];
    let mean = distances.iter().sum::<f64>() / 9.0;
    assert!((d["mean"].as_f64().unwrap() - mean).abs() < 1e-15, "{d}");
    assert_eq!(d["n"], 9);
    // without --heading there is no heading to make progress along
    assert!(
        e["spread"].get("along_heading_m").is_none(),
        "{}",
        e["spread"]
    );
    for k in [
        "path_length_m",
        "stroke_per_distance",
        "tip_overs",
        "lateral_drift_max_m",
    ] {
        assert!(
            e["spread"][k]["sd"].as_f64().is_some(),
            "{k}: {}",
            e["spread"]
        );
    }

    let (demo, status) = run(&s, "demo", &["demo", "--ensemble", "--duration", "1"]);
    assert!(!status.success());
    assert!(
        demo.output().contains("sixbar simulate --ensemble"),
        "{}",
        demo.output()
    );
    // ... and its help does not offer the flags it refuses (simulate's does).
    let (help, status) = run(&s, "demo-help", &["demo", "--help"]);
    assert!(status.success(), "{}", help.output());
    let (sim_help, _) = run(&s, "simulate-help", &["simulate", "--help"]);
    let offers =
        |p: &Proc, flag: &str| p.stdout().lines().any(|l| l.trim_start().starts_with(flag));
    for flag in ["--ensemble", "--bench"] {
        assert!(!offers(&help, flag), "{flag}: {}", help.output());
        assert!(offers(&sim_help, flag), "{flag}: {}", sim_help.output());
    }
}
