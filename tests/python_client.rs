//! The Python telemetry client (`clients/python`, the `iceoryx2==0.10.0` PyPI package with ctypes
//! mirrors of the frames) against a running plant and firmware: every node position it prints
//! equals, bit for bit, what a Rust subscriber received in the frame of the same sequence number.
//!
//! Needs a Python with `iceoryx2` (`bash clients/python/setup.sh`, or `$SIXBAR_PYTHON`); without
//! one the test says so and passes, unless `SIXBAR_REQUIRE_PYTHON=1`.

use sixbar_e2e::{Proc, Scratch, firmware, sixbar, wait_until};
use sixbar_ipc::{Endpoint, TelemetryFrame};
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

fn client_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../clients/python")
}

/// A Python interpreter that can import iceoryx2, if there is one.
fn python() -> Option<PathBuf> {
    let candidates = std::env::var_os("SIXBAR_PYTHON")
        .map(PathBuf::from)
        .into_iter()
        .chain([
            client_dir().join(".venv/bin/python"),
            PathBuf::from("python3"),
        ]);
    candidates.into_iter().find(|p| {
        Command::new(p)
            .args(["-c", "import iceoryx2"])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

#[test]
fn python_subscriber_sees_the_rust_telemetry_exactly() {
    let Some(py) = python() else {
        assert!(
            std::env::var_os("SIXBAR_REQUIRE_PYTHON").is_none(),
            "SIXBAR_REQUIRE_PYTHON is set but no Python with iceoryx2 was found (run clients/python/setup.sh)"
        );
        eprintln!(
            "skipped: no Python with the iceoryx2 package (run `bash clients/python/setup.sh`)"
        );
        return;
    };
    let s = Scratch::new("python");
    let mut plant_args = vec!["plant".to_string(), "--clock".into(), "realtime".into()];
    plant_args.extend(s.ipc_args());
    let mut plant = Proc::spawn(&s, "plant", &sixbar(), &plant_args);

    let rust_side = Endpoint::open(&s.ipc, "e2e-telemetry").unwrap();
    let rx = rust_side.rx::<TelemetryFrame>().unwrap();
    let script = client_dir().join("telemetry_subscriber.py");
    let py_args: Vec<String> = [
        script.to_str().unwrap(),
        "--json",
        "--count",
        "200",
        "--timeout",
        "10",
        "--instance",
        &s.ipc.instance().to_string(),
        "--prefix",
        s.ipc.prefix(),
    ]
    .map(String::from)
    .into();
    let mut client = Proc::spawn(&s, "python", &py, &py_args);
    assert!(wait_until(Duration::from_secs(20), || !client
        .stderr()
        .is_empty()
        || !client.stdout().is_empty()
        || !client.running()));

    let mut fw_args = vec![
        "--clock".to_string(),
        "realtime".into(),
        "--duration".into(),
        "0.5".into(),
        "--quiet".into(),
    ];
    fw_args.extend(s.ipc_args());
    let mut fw = Proc::spawn(&s, "firmware", &firmware(), &fw_args);

    let mut seen: HashMap<u64, TelemetryFrame> = HashMap::new();
    assert!(wait_until(Duration::from_secs(30), || {
        while let Some(f) = rx.try_recv().unwrap() {
            seen.insert(f.header.sequence, f);
        }
        !client.running()
    }));
    fw.wait_success(Duration::from_secs(10));
    let status = client.wait(Duration::from_secs(1));
    assert!(
        status.success(),
        "the Python client failed\n{}",
        client.output()
    );
    plant.terminate();
    plant.wait_success(Duration::from_secs(5));

    let lines: Vec<serde_json::Value> = client
        .stdout()
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 200, "{}", client.output());
    let mut compared = 0;
    for l in &lines {
        let seq = l["sequence"].as_u64().unwrap();
        let Some(f) = seen.get(&seq) else { continue };
        assert_eq!(l["time_us"], f.time_us);
        assert_eq!(l["session"], f.header.session);
        for (i, node) in f.node_position_m.iter().enumerate() {
            let bits: Vec<u64> = l["node_position_bits"][i]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            assert_eq!(
                bits,
                node.map(f64::to_bits),
                "frame #{seq}, node n{}",
                i + 1
            );
        }
        let lengths: Vec<f64> = l["bar_length_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(lengths, f.bar_length_m, "frame #{seq}, bar lengths");
        compared += 1;
    }
    assert!(
        compared >= 150,
        "only {compared} of 200 frames were seen by both sides"
    );
    drop((rx, rust_side));
    assert_eq!(s.leftovers(), Vec::<PathBuf>::new());
}
