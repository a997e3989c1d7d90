//! `sixbar ctl` against a running plant and firmware (real time, no autostart): start, pause,
//! resume, emergency stop and reset move the controller as the state machine says, and
//! `status` and `cleanup` report on the instance. Against a firmware stalled by its stopped
//! lockstep plant: each command is answered by the firmware's acknowledgement of that very
//! command, or reported unconfirmed (exit 1) when none comes in time.

use sixbar_e2e::{Observer, Proc, Scratch, firmware, sixbar, wait_until};
use sixbar_hal::BankCommand;
use sixbar_ipc::{ActuatorCommandFrame, Endpoint, OperatorAckFrame, OperatorFrame};
use sixbar_msgs::{CommandFlags, ControllerFault, ControllerStateCode as S, OperatorCode};
use std::sync::atomic::{AtomicBool, Ordering};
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
    assert_eq!(
        (&sent["outcome"], &sent["evidence"], &sent["state"]),
        (&"applied".into(), &"ack".into(), &"running".into()),
        "{sent}"
    );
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
    // a command with nobody to take it: exit 2, and the JSON says so
    let mut start = spawn_ctl(&s, "ctl-start", "start", 200);
    assert_eq!(
        start.wait(Duration::from_secs(20)).code(),
        Some(2),
        "{}",
        start.output()
    );
    assert!(
        start.stderr().contains("no firmware is listening"),
        "{}",
        start.output()
    );
    assert_eq!(start.json()["outcome"], "no-firmware", "{}", start.output());
}

/// `sixbar ctl WHAT --json --timeout-ms MS` on the scratch instance, left running.
fn spawn_ctl(s: &Scratch, name: &str, what: &str, timeout_ms: u64) -> Proc {
    let mut args = vec![
        "ctl".to_string(),
        what.to_string(),
        "--json".into(),
        "--timeout-ms".into(),
        timeout_ms.to_string(),
    ];
    args.extend(s.ipc_args());
    Proc::spawn(s, name, &sixbar(), &args)
}

/// A lockstep plant and a firmware without autostart whose ticks wait up to
/// `lockstep_timeout_ms` for the plant's answer (so a stopped plant stalls it), once the
/// controller reports Idle. The firmware prints its summary (`--json`) when terminated.
fn lockstep_pair(s: &Scratch, lockstep_timeout_ms: u64) -> (Proc, Proc, Observer) {
    let mut plant_args = vec!["plant".to_string(), "-q".into()];
    plant_args.extend(s.ipc_args());
    let plant = Proc::spawn(s, "plant", &sixbar(), &plant_args);
    let mut fw_args: Vec<String> = [
        "--no-autostart",
        "--ticks",
        "100000000",
        "--lockstep-timeout-ms",
        &lockstep_timeout_ms.to_string(),
        "--json",
    ]
    .map(String::from)
    .into();
    fw_args.extend(s.ipc_args());
    let fw = Proc::spawn(s, "firmware", &firmware(), &fw_args);
    let mut obs = Observer::new(s);
    assert!(
        obs.until(Duration::from_secs(30), |o| o
            .command
            .is_some_and(|c| c.controller_state() == S::Idle)),
        "{}\n{}",
        plant.output(),
        fw.output()
    );
    (plant, fw, obs)
}

/// The firmware's summary after SIGTERM (the plant resumed first, so that it can end).
fn summary(plant: &mut Proc, fw: &mut Proc) -> serde_json::Value {
    fw.terminate();
    fw.wait_success(Duration::from_secs(10));
    plant.terminate();
    plant.wait_success(Duration::from_secs(10));
    fw.json()
}

/// The audit's case: the lockstep plant stopped (as in a debugger) stalls the firmware in the
/// middle of a tick. A start sent meanwhile is applied once the plant goes on, and ctl says so
/// from the firmware's acknowledgement of it, not from command frames of ticks that began
/// before it (it used to report "refused ... idle" and exit 2).
#[test]
fn a_command_to_a_stalled_firmware_is_confirmed_once_it_ticks_again() {
    let s = Scratch::new("ctl-stalled");
    // a tick waits a minute for its answer: nothing but the plant's return moves the firmware
    let (mut plant, mut fw, _obs) = lockstep_pair(&s, 60_000);
    plant.pause();
    std::thread::sleep(Duration::from_millis(100));
    let mut start = spawn_ctl(&s, "ctl-start", "start", 3000);
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        start.running(),
        "nothing can confirm the start while the plant stands still\n{}",
        start.output()
    );
    plant.resume();
    start.wait_success(Duration::from_secs(20));
    let j = start.json();
    assert_eq!(j["sent"], "start", "{j}");
    assert_eq!(j["outcome"], "applied", "{j}");
    assert_eq!(j["applied"], true, "{j}");
    assert_eq!(j["evidence"], "ack", "{j}");
    assert_eq!(j["state"], "homing", "the state right after the start: {j}");
    let summary = summary(&mut plant, &mut fw);
    assert_eq!(summary["operator"]["applied"], 1, "{summary}");
}

/// A firmware that does not tick within the timeout confirms nothing: exit 1 (not 0, "sent",
/// as it used to be), and the command, unread, goes away with ctl: the firmware never applies
/// it when its plant goes on later.
#[test]
fn a_command_nothing_confirms_in_time_is_an_error_and_is_dropped() {
    let s = Scratch::new("ctl-unconfirmed");
    let (mut plant, mut fw, mut obs) = lockstep_pair(&s, 60_000);
    plant.pause();
    std::thread::sleep(Duration::from_millis(100));
    let last_tick = obs.poll().command.map_or(0, |c| c.tick);
    let mut start = spawn_ctl(&s, "ctl-start", "start", 500);
    assert_eq!(
        start.wait(Duration::from_secs(20)).code(),
        Some(1),
        "{}",
        start.output()
    );
    let e = start.stderr();
    assert!(
        e.contains("start: not confirmed within 500ms")
            && e.contains("stalled")
            && e.contains("dropped when ctl exits"),
        "{e}"
    );
    assert!(
        !e.contains("nothing on the instance publishes acknowledgements"),
        "{e}"
    );
    let j = start.json();
    assert_eq!(j["outcome"], "unconfirmed", "{j}");
    assert_eq!(
        j["fault"],
        serde_json::Value::Null,
        "nothing is known of the fault: {j}"
    );
    assert_eq!(j["applied"], serde_json::Value::Null, "{j}");
    assert_eq!(j["sent"], "start", "{j}");
    // the plant goes on, and so does the firmware, idle: the start is gone
    plant.resume();
    assert!(
        obs.until(Duration::from_secs(10), |o| o
            .command
            .is_some_and(|c| c.tick > last_tick + 200)),
        "{}",
        fw.output()
    );
    assert_eq!(obs.command.unwrap().controller_state(), S::Idle);
    let summary = summary(&mut plant, &mut fw);
    assert_eq!(summary["operator"]["applied"], 0, "{summary}");
    assert_eq!(summary["operator"]["refused"], 0, "{summary}");
}

/// Two commands in flight to a firmware stalled by its plant, ticking once per lockstep timeout:
/// a start, applied at the next tick, and a pause sent while that tick waits for its plant. The
/// pause gets its own answer (refused: the controller is homing), not the start's, which the
/// command frame of the tick it was sent in carries (ctl used to report the pause as applied
/// from that frame, exit 0).
#[test]
fn two_commands_in_flight_each_get_their_own_answer() {
    let s = Scratch::new("ctl-in-flight");
    // one tick per 1.5 s while the plant stands still
    let (mut plant, mut fw, _obs) = lockstep_pair(&s, 1500);
    let node = Endpoint::open(&s.ipc, "e2e-acks").unwrap();
    let acks = node.rx::<OperatorAckFrame>().unwrap();
    plant.pause();
    std::thread::sleep(Duration::from_millis(100));
    let mut start = spawn_ctl(&s, "ctl-start", "start", 5000);
    // the pause goes out as soon as the start was handled, whatever its ctl does meanwhile:
    // the tick that applied the start then waits 1.5 s for its plant
    assert!(
        wait_until(Duration::from_secs(10), || {
            std::iter::from_fn(|| acks.try_recv().unwrap())
                .any(|a| a.command() == Some(OperatorCode::Start))
        }),
        "the start was not acknowledged\n{}\n{}",
        start.output(),
        fw.output()
    );
    let mut pause = spawn_ctl(&s, "ctl-pause", "pause", 5000);
    start.wait_success(Duration::from_secs(20));
    assert_eq!(
        pause.wait(Duration::from_secs(20)).code(),
        Some(2),
        "{}",
        pause.output()
    );
    let (a, b) = (start.json(), pause.json());
    assert_eq!(
        (&a["outcome"], &a["state"]),
        (&"applied".into(), &"homing".into()),
        "{a}"
    );
    assert_eq!(
        (&b["outcome"], &b["applied"], &b["state"]),
        (&"refused".into(), &false.into(), &"homing".into()),
        "{b}"
    );
    assert_eq!(
        b["tick"].as_u64().unwrap(),
        a["tick"].as_u64().unwrap() + 1,
        "the pause is handled in the tick after the start's: {a} {b}"
    );
    assert!(
        pause
            .stderr()
            .contains("pause: refused by the controller, which is homing"),
        "{}",
        pause.output()
    );
    plant.resume();
    let summary = summary(&mut plant, &mut fw);
    assert_eq!(summary["operator"]["applied"], 1, "{summary}");
    assert_eq!(summary["operator"]["refused"], 1, "{summary}");
}

/// A controller of one's own that takes operator frames but acknowledges none (no publisher on
/// the ack service, like an older firmware) is judged by its command frames, as before the
/// acknowledgements; without any such frame nothing is confirmed (exit 1, not 0).
#[test]
fn a_controller_that_acknowledges_nothing_is_judged_by_its_command_frames() {
    let s = Scratch::new("ctl-no-ack");
    {
        // subscribed to the operator frames, and silent
        let node = Endpoint::open(&s.ipc, "e2e-silent").unwrap();
        let _operator = node.rx::<OperatorFrame>().unwrap();
        let mut p = spawn_ctl(&s, "ctl-silent", "start", 300);
        assert_eq!(
            p.wait(Duration::from_secs(20)).code(),
            Some(1),
            "{}",
            p.output()
        );
        assert!(
            p.stderr().contains("start: not confirmed within 300ms")
                && p.stderr()
                    .contains("nothing on the instance publishes acknowledgements"),
            "{}",
            p.output()
        );
        assert_eq!(p.json()["outcome"], "unconfirmed");
    }
    // one that flags each operator frame as refused in its next command frame, every 1 ms
    let stop = AtomicBool::new(false);
    /// Ends the controller's loop however the test ends (a failed assert too).
    struct Stop<'a>(&'a AtomicBool);
    impl Drop for Stop<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
        }
    }
    std::thread::scope(|scope| {
        let _stop = Stop(&stop);
        let (ready_tx, ready) = std::sync::mpsc::channel();
        let (s, stop) = (&s, &stop);
        scope.spawn(move || {
            let node = Endpoint::open(&s.ipc, "e2e-own").unwrap();
            let operator = node.rx::<OperatorFrame>().unwrap();
            let commands = node.tx::<ActuatorCommandFrame>().unwrap();
            ready_tx.send(()).unwrap();
            let cmd = BankCommand {
                target_length_m: [0.18; 6],
            };
            for n in 1.. {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let mut bits = 0;
                while operator.try_recv().unwrap().is_some() {
                    bits = CommandFlags::OPERATOR_REFUSED;
                }
                let f = ActuatorCommandFrame::track(7, n, n, n * 1000, 1000, &cmd)
                    .with_state(S::Idle, ControllerFault::None)
                    .with_operator_outcome(bits);
                commands.send(&f).unwrap();
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        ready.recv().unwrap();
        let mut p = spawn_ctl(s, "ctl-resume", "resume", 5000);
        assert_eq!(
            p.wait(Duration::from_secs(20)).code(),
            Some(2),
            "{}",
            p.output()
        );
        let j = p.json();
        assert_eq!(
            (&j["outcome"], &j["evidence"], &j["state"]),
            (&"refused".into(), &"command-flags".into(), &"idle".into()),
            "{j}"
        );
        assert!(
            p.stderr()
                .contains("resume: refused by the controller, which is idle"),
            "{}",
            p.output()
        );
    });
}
