//! `sixbar demo` (plant and firmware processes over iceoryx2, lockstep) is bit-identical to
//! `sixbar simulate` (one process) with the same arguments: the trajectory CSV byte for byte,
//! the metrics value for value, the same gait start and final controller state.

use sixbar_e2e::{Proc, Scratch, sixbar};
use std::time::Duration;

fn run(s: &Scratch, name: &str, args: &[&str]) -> (serde_json::Value, Vec<u8>) {
    let csv = s.path(&format!("{name}.csv"));
    let mut a: Vec<String> = args.iter().map(|x| x.to_string()).collect();
    a.extend(["--json".into(), "--out".into(), csv.display().to_string()]);
    let mut p = Proc::spawn(s, name, &sixbar(), &a);
    p.wait_success(Duration::from_secs(180));
    (p.json(), std::fs::read(&csv).expect("the CSV"))
}

#[test]
fn demo_is_bit_identical_to_simulate() {
    let s = Scratch::new("demo");
    let run_args = ["--duration", "7.5", "--every", "0.005"];
    let (sim, sim_csv) = run(&s, "simulate", &[&["simulate"][..], &run_args].concat());
    let (instance, prefix) = (s.ipc.instance().to_string(), s.ipc.prefix().to_string());
    let demo_args = [
        &["demo", "--instance", &instance, "--prefix", &prefix][..],
        &run_args,
    ]
    .concat();
    let (demo, demo_csv) = run(&s, "demo", &demo_args);

    assert_eq!(demo_csv.len(), sim_csv.len(), "CSV sizes differ");
    assert!(
        demo_csv == sim_csv,
        "the demo's trajectory differs from simulate's"
    );
    assert_eq!(demo["metrics"], sim["metrics"], "metrics differ");
    for k in [
        "gait_start_us",
        "csv_rows",
        "controller_state",
        "paper",
        "gait",
    ] {
        assert_eq!(demo[k], sim[k], "{k} differs");
    }
    assert_eq!(demo["clock"], "lockstep");
    assert_eq!(demo["firmware"]["bank"]["timeouts"], 0);
    assert_eq!(demo["plant"]["commands"]["rejected"]["stale_sequence"], 0);
    assert!(
        demo["metrics"]["total_stroke_m"].as_f64().unwrap() > 0.0,
        "the bars moved"
    );
    assert_eq!(
        s.leftovers(),
        Vec::<std::path::PathBuf>::new(),
        "the demo cleaned up after itself"
    );
}
