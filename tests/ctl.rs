//! `sixbar ctl` against a running plant and firmware (real time, no autostart): start, pause,
//! resume, emergency stop and reset move the controller as the state machine says, and
//! `status` and `cleanup` report on the instance.

use sixbar_e2e::{Observer, Proc, Scratch, firmware, sixbar, wait_until};
use sixbar_msgs::{ControllerFault, ControllerStateCode as S};
use std::time::Duration;

fn ctl(s: &Scratch, what: &str) -> serde_json::Value {
    let mut args = vec!["ctl".to_string(), what.to_string(), "--json".into()];
    args.extend(s.ipc_args());
    let mut p = Proc::spawn(s, &format!("ctl-{what}"), &sixbar(), &args);
    p.wait_success(Duration::from_secs(20));
    p.json()
}

/// `sixbar ctl WHAT` that the controller refuses: exit 2 and the error it prints.
fn ctl_refused(s: &Scratch, what: &str) -> String {
    let mut args = vec!["ctl".to_string(), what.to_string()];
    args.extend(s.ipc_args());
    let mut p = Proc::spawn(s, &format!("ctl-{what}-refused"), &sixbar(), &args);
    assert_eq!(
        p.wait(Duration::from_secs(20)).code(),
        Some(2),
        "{}",
        p.output()
    );
    p.stderr()
}

#[test]
fn operator_commands_drive_the_state_machine() {
    let s = Scratch::new("ctl");
    let mut plant_args = vec!["plant".to_string(), "--clock".into(), "realtime".into()];
    plant_args.extend(s.ipc_args());
    let mut plant = Proc::spawn(&s, "plant", &sixbar(), &plant_args);
    // a generous sensor timeout: this test is about operator commands, and a scheduling stall
    // of the real-time plant on a loaded 2-core machine (38 ms once in CI) must not fault the
    // controller between them; the timeout itself is tested in `faults.rs`
    let mut fw_args = vec![
        "--clock".to_string(),
        "realtime".into(),
        "--no-autostart".into(),
        "--json".into(),
        "--sensor-timeout-ms".into(),
        "1000".into(),
    ];
    fw_args.extend(s.ipc_args());
    let mut fw = Proc::spawn(&s, "firmware", &firmware(), &fw_args);
    let mut obs = Observer::new(&s);
    let state = |o: &Observer| o.command.map(|c| c.controller_state());
    assert!(
        obs.until(Duration::from_secs(10), |o| state(o) == Some(S::Idle)),
        "{}",
        fw.output()
    );

    assert_eq!(ctl(&s, "start")["sent"], "start");
    assert!(
        obs.until(Duration::from_secs(5), |o| state(o) == Some(S::Running)),
        "start did not run the gait\n{}",
        fw.output()
    );
    let sent = ctl(&s, "pause");
    assert!(
        obs.until(Duration::from_secs(5), |o| state(o) == Some(S::Paused)),
        "{sent}\n{}",
        fw.output()
    );
    let sent = ctl(&s, "resume");
    assert!(
        obs.until(Duration::from_secs(5), |o| state(o) == Some(S::Running)),
        "{sent}\n{}",
        fw.output()
    );
    assert_eq!(sent["applied"], true, "{sent}");
    // resuming a running gait is refused, although the state after it is one a resume leaves:
    // the firmware's answer says so, not the state
    let e = ctl_refused(&s, "resume");
    assert!(
        e.contains("resume: refused by the controller, which is running"),
        "{e}\n{}",
        fw.output()
    );
    let st = ctl(&s, "status");
    assert_eq!(st["controller"]["state"], "running", "{st}");
    assert_eq!(st["plant"]["braked"], false, "{st}");
    let sent = ctl(&s, "estop");
    assert!(
        obs.until(Duration::from_secs(5), |o| {
            o.command.is_some_and(|c| {
                c.controller_state() == S::Fault
                    && c.controller_fault() == ControllerFault::EmergencyStop
            })
        }),
        "{sent}\n{}",
        fw.output()
    );
    let sent = ctl(&s, "reset");
    assert!(
        obs.until(Duration::from_secs(5), |o| state(o) == Some(S::Idle)),
        "{sent}\n{}",
        fw.output()
    );

    // a command the controller refuses in its state is an error of ctl, with the state
    let e = ctl_refused(&s, "resume");
    assert!(
        e.contains("resume: refused by the controller, which is idle"),
        "{e}"
    );

    fw.terminate();
    fw.wait_success(Duration::from_secs(5));
    let summary = fw.json();
    assert_eq!(summary["operator"]["applied"], 5, "{summary}");
    assert_eq!(summary["operator"]["refused"], 2, "{summary}");
    // with the firmware gone a command has nobody to go to
    let mut args = vec!["ctl".to_string(), "start".into()];
    args.extend(s.ipc_args());
    let mut orphan = Proc::spawn(&s, "ctl-orphan", &sixbar(), &args);
    assert!(!orphan.wait(Duration::from_secs(20)).success());
    assert!(
        orphan.stderr().contains("no firmware"),
        "{}",
        orphan.output()
    );
    plant.terminate();
    plant.wait_success(Duration::from_secs(5));
    drop(obs);
    let c = ctl(&s, "cleanup");
    assert_eq!(c["alive"], 0, "{c}");
    assert!(wait_until(Duration::from_secs(1), || s
        .leftovers()
        .is_empty()));
}

#[test]
fn a_demo_whose_controller_ends_faulted_reports_the_run_and_exits_3() {
    let s = Scratch::new("ctl-faulted-demo");
    // a real-time demo (so that there is time to stop it) with a sensor timeout a loaded
    // machine cannot trip: the only fault is the operator's emergency stop
    let mut args: Vec<String> = [
        "demo",
        "--realtime",
        "--duration",
        "4",
        "--dt",
        "1e-3",
        "--sensor-timeout-ms",
        "1000",
        "--json",
    ]
    .iter()
    .map(|a| a.to_string())
    .collect();
    args.extend(s.ipc_args());
    let mut demo = Proc::spawn(&s, "demo", &sixbar(), &args);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(30), |o| o
            .command
            .is_some_and(|c| c.controller_state() == S::Running)),
        "the demo's gait did not start\n{}",
        demo.output()
    );
    let sent = ctl(&s, "estop");
    drop(obs);
    let status = demo.wait(Duration::from_secs(60));
    assert_eq!(status.code(), Some(3), "{sent}\n{}", demo.output());
    assert!(
        demo.stderr()
            .contains("error: the run ended with the controller in Fault(EmergencyStop)"),
        "{}",
        demo.output()
    );
    // the results are printed all the same
    let out = demo.json();
    assert_eq!(out["controller_state"], "Fault(EmergencyStop)", "{out}");
    assert_eq!(out["firmware"]["final_state_kind"], "fault", "{out}");
    assert!(
        out["metrics"]["duration_s"].as_f64().unwrap() > 3.9,
        "{out}"
    );
}

#[test]
fn status_of_an_instance_with_nothing_on_it_is_an_error() {
    let s = Scratch::new("ctl-empty");
    let mut args = vec![
        "ctl".to_string(),
        "status".into(),
        "--timeout-ms".into(),
        "200".into(),
    ];
    args.extend(s.ipc_args());
    let mut p = Proc::spawn(&s, "ctl-status", &sixbar(), &args);
    assert_eq!(
        p.wait(Duration::from_secs(20)).code(),
        Some(2),
        "{}",
        p.output()
    );
    assert!(
        p.stdout().contains("0 node(s) alive") && p.stderr().contains("no plant or firmware"),
        "{}",
        p.output()
    );
}
