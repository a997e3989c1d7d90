//! `sixbar bench --quick`: a smoke run of every section, so that the benchmark cannot rot.
//! No timing is asserted (the machine may be loaded); only that every path was measured and
//! that the numbers are consistent.

use serde_json::Value;
use std::process::Command;

fn sixbar() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sixbar"))
}

const ROUND_TRIPS: [&str; 10] = [
    "sixbar-busy-poll",
    "sixbar-waitset",
    "iceoryx2-raw-busy-poll",
    "iceoryx2-raw-waitset",
    "uds-busy-poll",
    "uds-blocking",
    "udp-busy-poll",
    "udp-blocking",
    "crossbeam-busy-poll",
    "crossbeam-blocking",
];

fn entry<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["entries"]
        .as_array()
        .and_then(|a| a.iter().find(|e| e["name"] == name))
        .unwrap_or_else(|| panic!("no entry {name:?} in {report:#}"))
}

/// samples > 0 and 0 < p50 <= p90 <= p99 <= p99.9 <= max.
fn assert_sane(e: &Value, min_samples: u64) {
    let n = |k: &str| {
        e[k].as_u64()
            .unwrap_or_else(|| panic!("{k} missing in {e}"))
    };
    assert!(n("samples") >= min_samples, "{e}");
    let p = [
        n("p50_ns"),
        n("p90_ns"),
        n("p99_ns"),
        n("p999_ns"),
        n("max_ns"),
    ];
    assert!(p[0] > 0 && p.windows(2).all(|w| w[0] <= w[1]), "{e}");
}

#[test]
fn quick_run_measures_every_path() {
    let dir = tempfile::tempdir().unwrap();
    let out = sixbar()
        .args([
            "bench",
            "--quick",
            "--json",
            "--samples",
            "2000",
            "--warmup",
            "200",
            "--realtime-duration",
            "0.5",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(report["schema"], "sixbar-bench/1");
    assert_eq!(report["settings"]["payload_out_bytes"], 64);
    assert_eq!(report["settings"]["payload_back_bytes"], 144);
    assert!(report["machine"]["cores_online"].as_u64().unwrap() >= 1);
    assert!(report["machine"]["load_average"].as_array().unwrap().len() == 3);

    for name in ROUND_TRIPS {
        let e = entry(&report, name);
        assert_eq!(e["kind"], "round-trip");
        assert_sane(e, 2000);
        assert_eq!(e["samples"], 2000, "{e}");
    }
    // the ratio of our path to each baseline of the same waiting mode
    let ratios = report["ratios"].as_array().unwrap();
    assert_eq!(ratios.len(), 8);
    assert!(
        ratios
            .iter()
            .all(|r| r["p50"].as_f64().is_some_and(|x| x > 0.0 && x.is_finite()))
    );

    for name in [
        "controller-tick-step",
        "controller-tick-step5",
        "controller-tick-homing",
        "controller-drive-mock",
        "controller-handle",
        "step-eval",
        "step5-eval",
    ] {
        assert_eq!(entry(&report, name)["kind"], "controller");
        assert_sane(entry(&report, name), 100);
    }

    for rate in ["1khz", "5khz"] {
        for fig in [
            "period-jitter",
            "wake-latency",
            "tick-cost",
            "plant-step-cost",
        ] {
            let e = entry(&report, &format!("realtime-{rate}-{fig}"));
            assert_eq!(e["kind"], "realtime");
            assert_sane(e, 10);
        }
        // the data age is ~0 for most ticks, so only its presence is checked
        assert!(
            entry(&report, &format!("realtime-{rate}-data-age"))["samples"]
                .as_u64()
                .unwrap()
                > 0
        );
    }
    let rt = report["realtime"].as_array().unwrap();
    assert_eq!(rt.len(), 2);
    for r in rt {
        assert!(r["periods"].as_u64().unwrap() > 0, "{r}");
        assert!(r["deadline_misses"].as_u64().is_some(), "{r}");
    }

    for frame in ["command", "sensor", "telemetry", "operator"] {
        assert_sane(entry(&report, &format!("postcard-encode-{frame}")), 100);
        assert_sane(entry(&report, &format!("postcard-decode-{frame}")), 100);
    }
    let sizes = report["frame_sizes"].as_array().unwrap();
    assert_eq!(sizes.len(), 4);
    assert_eq!(
        report["leftover_files"].as_array().unwrap().len(),
        0,
        "iceoryx2 left files behind"
    );

    // the same report on disk, the Markdown tables and the plot
    let on_disk: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("bench.json")).unwrap())
            .unwrap();
    assert_eq!(on_disk, report);
    let md = std::fs::read_to_string(dir.path().join("bench.md")).unwrap();
    assert!(md.contains("| sixbar-busy-poll | 2000 |"), "{md}");
    let png = std::fs::read(dir.path().join("latency-cdf.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn a_selection_of_paths_and_sections() {
    let out = sixbar()
        .args([
            "bench",
            "--quick",
            "--json",
            "--paths",
            // a path named twice is measured once
            "uds-blocking,crossbeam-busy-poll,uds-blocking",
            "--samples",
            "500",
        ])
        .args([
            "--no-controller",
            "--no-realtime",
            "--no-serialization",
            "--cpu-ping",
            "0",
            "--cpu-echo",
            "0",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: Vec<_> = report["entries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["uds-blocking", "crossbeam-busy-poll"]);
    assert_eq!(report["settings"]["cpu_ping"], 0);
    assert!(
        report["ratios"].as_array().unwrap().is_empty(),
        "no sixbar path, no ratio"
    );
}

#[test]
fn bad_arguments_are_clear_errors() {
    for (args, msg) in [
        (&["--paths", "tcp-busy-poll"][..], "unknown path"),
        (&["--samples", "0"][..], "--samples must be > 0"),
        (&["--realtime-duration=-1"][..], "--realtime-duration"),
        (&["--cpu-ping", "4096"][..], "--cpu-ping 4096"),
        (&["--prefix", ""][..], "--prefix must be 1-20 characters"),
        (
            &["--prefix", "abcdefghijklmnopqrstu"][..],
            "--prefix must be 1-20 characters",
        ),
        // the output directory and the options forwarded to the plant and the firmware are
        // checked before anything is measured
        (&["--out", "/proc/foo/x"][..], "--out /proc/foo/x"),
        (
            &["--realtime-periods-us", "1000,1000000"][..],
            "--realtime-periods-us: 1000000 us is outside 1..=10000",
        ),
        (
            &["--realtime-duration", "1e-7"][..],
            "--realtime-duration must be a whole number of microseconds",
        ),
        (
            &["--realtime-duration", "1e9"][..],
            "--realtime-duration must be at most 1e6 s",
        ),
        (&["--role", "echo"][..], "--echo-spec"),
        (
            &["--role", "echo", "--echo-spec", "{"][..],
            "parsing --echo-spec",
        ),
        (
            &[
                "--no-controller",
                "--no-roundtrip",
                "--no-realtime",
                "--no-serialization",
            ][..],
            "leave nothing to measure",
        ),
    ] {
        let out = sixbar().arg("bench").args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(msg), "{args:?}: {err}");
        assert!(
            !err.contains("sixbar bench:"),
            "{args:?} measured first: {err}"
        );
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn out_lists_the_files_written_and_removes_a_stale_plot() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("latency-cdf.png");
    std::fs::write(&png, b"an earlier run's plot").unwrap();
    let out = sixbar()
        .args([
            "bench",
            "--quick",
            "--no-roundtrip",
            "--no-realtime",
            "--no-controller",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let d = dir.path().display();
    assert!(
        stdout.contains(&format!("Wrote {d}/bench.json and {d}/bench.md\n")),
        "{stdout}"
    );
    assert!(!stdout.contains("latency-cdf.png"), "{stdout}");
    assert!(!png.exists(), "the stale plot is left in place");
    assert!(
        err.contains("removed") && err.contains("latency-cdf.png"),
        "{err}"
    );
    assert!(dir.path().join("bench.json").exists());
}

#[test]
fn a_prefix_in_use_by_another_run_is_refused_naming_prefix() {
    let tmp = tempfile::tempdir().unwrap();
    // what a running `sixbar bench --prefix sxbtwin` holds
    let lock = std::fs::File::create(tmp.path().join("sixbar-bench-sxbtwin.lock")).unwrap();
    lock.try_lock().unwrap();
    // one round-trip path, nothing else
    let bench = || {
        let mut c = sixbar();
        c.env("TMPDIR", tmp.path())
            .args(["bench", "--quick", "--prefix", "sxbtwin", "--no-realtime"])
            .args(["--no-controller", "--no-serialization"])
            .args(["--paths", "sixbar-busy-poll"]);
        c
    };
    let out = bench().output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("another `sixbar bench` is running with --prefix sxbtwin")
            && err.contains("use another --prefix")
            && !err.contains("--instance"),
        "{err}"
    );
    assert!(
        !err.contains("sixbar bench: round trip"),
        "refused before measuring: {err}"
    );
    drop(lock);
    // once the other run is over, the prefix is free
    let out = bench()
        .args(["--samples", "200", "--warmup", "20"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
