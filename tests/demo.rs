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

/// A run whose controller faults (cables that go slack at the coarse step: Table 4 asks more
/// than the servo's 400 N at 4.37 s) goes on to its end with the bars held, in one process as
/// over iceoryx2: the same CSV byte for byte, the same metrics, and exit 3 from both.
#[test]
fn a_faulted_run_is_reported_whole_and_alike_by_demo_and_simulate() {
    let s = Scratch::new("demo-faulted");
    let run_args = [
        "--duration",
        "5",
        "--dt",
        "1e-3",
        "--string-law",
        "tension-only",
        "--json",
    ];
    let faulted = |name: &str, args: Vec<String>| {
        let csv = s.path(&format!("{name}.csv"));
        let mut a = args;
        a.extend(["--out".into(), csv.display().to_string()]);
        let mut p = Proc::spawn(&s, name, &sixbar(), &a);
        let status = p.wait(Duration::from_secs(120));
        assert_eq!(status.code(), Some(3), "{}", p.output());
        assert!(
            p.stderr()
                .contains("the run ended with the controller in Fault(Actuator"),
            "{}",
            p.output()
        );
        (p.json(), std::fs::read(&csv).expect("the CSV"))
    };
    let strings = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let (sim, sim_csv) = faulted(
        "simulate",
        strings(&[&["simulate"][..], &run_args].concat()),
    );
    assert!(
        sim["fault"]
            .as_str()
            .is_some_and(|f| f.starts_with("controller fault at 4.372 s: actuator L1")),
        "{sim}"
    );
    let mut demo_args = strings(&[&["demo"][..], &run_args].concat());
    demo_args.extend(s.ipc_args());
    let (demo, demo_csv) = faulted("demo", demo_args);
    assert_eq!(sim["metrics"]["duration_s"], 5.0, "the whole run");
    assert_eq!(sim_csv.iter().filter(|&&b| b == b'\n').count(), 502);
    assert!(
        demo_csv == sim_csv,
        "the demo's trajectory differs from simulate's"
    );
    assert_eq!(demo["metrics"], sim["metrics"], "metrics differ");
    assert_eq!(demo["controller_state"], sim["controller_state"]);
    assert_eq!(
        demo["fault"], sim["fault"],
        "the same first fault, at the same time"
    );
}

/// The closed-loop rolling gait over iceoryx2 (issue 8): the same trajectory, metrics and
/// account of its actions as in one process, and both runs' logs replay bit for bit (the
/// header carries the gait's setup; replay derives its face/action table again).
#[test]
fn rolling_demo_is_bit_identical_to_simulate_and_both_logs_replay() {
    let s = Scratch::new("demo-rolling");
    let (sim_log, demo_log) = (s.path("sim.log"), s.path("demo.log"));
    let run_args = ["--gait", "rolling", "--heading", "45", "--duration", "10"];
    let sim_args = [
        &["simulate", "--record", sim_log.to_str().unwrap()][..],
        &run_args,
    ]
    .concat();
    let (sim, sim_csv) = run(&s, "simulate", &sim_args);
    let (instance, prefix) = (s.ipc.instance().to_string(), s.ipc.prefix().to_string());
    let demo_args = [
        &["demo", "--instance", &instance, "--prefix", &prefix][..],
        &["--record", demo_log.to_str().unwrap()],
        &run_args,
    ]
    .concat();
    let (demo, demo_csv) = run(&s, "demo", &demo_args);

    assert!(
        demo_csv == sim_csv,
        "the demo's trajectory differs from simulate's"
    );
    assert_eq!(demo["metrics"], sim["metrics"], "metrics differ");
    assert_eq!(
        demo["rolling"], sim["rolling"],
        "the rolling gait's accounts differ"
    );
    for k in ["gait_start_us", "csv_rows", "controller_state", "gait"] {
        assert_eq!(demo[k], sim[k], "{k} differs");
    }
    assert_eq!(demo["gait"], "rolling");
    assert!(
        demo["rolling"]["confirmed"].as_u64().unwrap() >= 1,
        "the robot tipped: {}",
        demo["rolling"]
    );
    assert!(demo["metrics"]["along_heading_m"].as_f64().unwrap() > 0.1);

    for log in [&sim_log, &demo_log] {
        let mut p = Proc::spawn(
            &s,
            "replay",
            &sixbar(),
            &["replay".to_string(), log.display().to_string()],
        );
        p.wait_success(Duration::from_secs(60));
        let out = p.stdout();
        assert!(
            out.contains("identical: 10000 of 10000") && out.contains("bit-identical"),
            "{}: {out}",
            log.display()
        );
    }
    assert_eq!(
        s.leftovers(),
        Vec::<std::path::PathBuf>::new(),
        "the demo cleaned up after itself"
    );
}

/// Invalid gait options are refused by the demo itself, before any process starts.
#[test]
fn the_demo_refuses_bad_gait_options_before_starting_anything() {
    let s = Scratch::new("demo-bad");
    let (instance, prefix) = (s.ipc.instance().to_string(), s.ipc.prefix().to_string());
    for (bad, msg) in [
        (
            &["--gait", "rolling", "--window", "2"][..],
            "above the rate limit",
        ),
        (
            &["--gait", "rolling", "--heading", "nan"][..],
            "--heading must be a finite",
        ),
        (&["--overlap"][..], "need --gait rolling"),
        (
            &["--record", "/nonexistent/dir/run.log"][..],
            "does not exist",
        ),
    ] {
        let args: Vec<String> = [
            &["demo", "--instance", &instance, "--prefix", &prefix][..],
            bad,
        ]
        .concat()
        .iter()
        .map(|a| a.to_string())
        .collect();
        let mut p = Proc::spawn(&s, "demo", &sixbar(), &args);
        let status = p.wait(Duration::from_secs(30));
        assert_eq!(status.code(), Some(2), "{bad:?}\n{}", p.output());
        assert!(p.stderr().contains(msg), "{bad:?}: {}", p.stderr());
        assert!(
            !p.stderr().contains("plant") && s.leftovers().is_empty(),
            "{bad:?}: no process was started\n{}",
            p.output()
        );
    }
}

/// A robot the physics step cannot integrate: the plant process says so after settling and
/// exits, and the demo ends at once (not after the firmware's 10 s give-up).
#[test]
fn a_demo_whose_plant_diverges_says_why_at_once() {
    let s = Scratch::new("demo-diverged");
    let robot = s.path("stiff.toml");
    std::fs::write(&robot, "string_stiffness_n_per_m = 1e9\n").unwrap();
    let mut args: Vec<String> = ["demo", "--duration", "1", "--dt", "1e-3", "--robot"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.push(robot.display().to_string());
    args.extend(s.ipc_args());
    let exe = sixbar();
    let started = std::time::Instant::now();
    let mut p = Proc::spawn(&s, "demo", &exe, &args);
    let status = p.wait(Duration::from_secs(60));
    assert_eq!(status.code(), Some(2), "{}", p.output());
    assert!(
        p.stderr()
            .contains("settling the robot failed: the plant's state is no longer finite")
            && p.stderr().contains("try a smaller --dt"),
        "{}",
        p.output()
    );
    assert!(
        started.elapsed() < Duration::from_secs(8),
        "{:?}",
        started.elapsed()
    );
}

/// `sixbar demo` killed with SIGKILL cannot stop its processes; the kernel does
/// (`PR_SET_PDEATHSIG`): they get SIGTERM, stop, and remove their shared memory.
#[test]
fn a_demo_killed_with_sigkill_takes_its_processes_with_it() {
    let s = Scratch::new("demo-kill9");
    let mut args: Vec<String> = ["demo", "--duration", "600", "--dt", "1e-3"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.extend(s.ipc_args());
    let mut demo = Proc::spawn(&s, "demo", &sixbar(), &args);
    let mut obs = sixbar_e2e::Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(30), |o| o.command.is_some_and(|c| c
            .controller_state()
            == sixbar_msgs::ControllerStateCode::Running)),
        "the demo's gait did not start\n{}",
        demo.output()
    );
    drop(obs);
    let work = std::env::temp_dir().join(format!("sixbar-demo-{}", demo.pid()));
    assert!(work.is_dir(), "the demo's scratch directory {work:?}");
    demo.kill9();
    assert!(
        sixbar_e2e::wait_until(Duration::from_secs(20), || s.leftovers().is_empty()),
        "the plant and firmware of a killed demo left {:?}",
        s.leftovers()
    );
    // the killed demo could not remove its scratch directory; the next demo does
    let mut next: Vec<String> = ["demo", "--duration", "0.05", "--dt", "1e-3"]
        .iter()
        .map(|a| a.to_string())
        .collect();
    next.extend(s.ipc_args());
    let mut again = Proc::spawn(&s, "demo-after", &sixbar(), &next);
    again.wait_success(Duration::from_secs(60));
    assert!(!work.exists(), "{work:?} outlived its demo");
}
