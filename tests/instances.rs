//! Two demos side by side on the same iceoryx2 prefix, told apart only by the instance name:
//! both complete, and since lockstep is deterministic they produce the same bits. Also: SIGINT
//! and SIGTERM shut both processes down cleanly, leaving nothing under /dev/shm.

use sixbar_e2e::{Proc, Scratch, firmware, sixbar, wait_until};
use std::time::Duration;

#[test]
fn two_demos_side_by_side_never_cross() {
    let s = Scratch::new("pair");
    let demo = |name: &str| {
        let args: Vec<String> = [
            "demo",
            "--json",
            "--duration",
            "1.5",
            "--instance",
            name,
            "--prefix",
            s.ipc.prefix(),
        ]
        .map(String::from)
        .into();
        Proc::spawn(&s, name, &sixbar(), &args)
    };
    let (mut a, mut b) = (demo("left"), demo("right"));
    a.wait_success(Duration::from_secs(120));
    b.wait_success(Duration::from_secs(120));
    let (ja, jb) = (a.json(), b.json());
    assert_eq!(ja["instance"], "left");
    assert_eq!(jb["instance"], "right");
    for j in [&ja, &jb] {
        assert_eq!(j["firmware"]["ticks"], 1500, "{j}");
        assert_eq!(j["firmware"]["bank"]["timeouts"], 0, "{j}");
        assert_eq!(
            j["plant"]["commands"]["firmware_sessions"], 1,
            "one firmware each: {j}"
        );
        assert_eq!(
            j["plant"]["commands"]["rejected"]["stale_sequence"], 0,
            "{j}"
        );
    }
    assert_eq!(
        ja["metrics"], jb["metrics"],
        "deterministic: the same run twice"
    );
    assert_eq!(ja["firmware"]["gait_digest"], jb["firmware"]["gait_digest"]);
    assert_eq!(s.leftovers(), Vec::<std::path::PathBuf>::new());
}

#[test]
fn sigint_and_sigterm_shut_down_cleanly() {
    let s = Scratch::new("signals");
    let mut args = vec![
        "plant".to_string(),
        "--clock".into(),
        "realtime".into(),
        "--json".into(),
    ];
    args.extend(s.ipc_args());
    let mut plant = Proc::spawn(&s, "plant", &sixbar(), &args);
    let mut fw_args = vec!["--clock".to_string(), "realtime".into(), "--json".into()];
    fw_args.extend(s.ipc_args());
    let mut fw = Proc::spawn(&s, "firmware", &firmware(), &fw_args);
    assert!(
        wait_until(Duration::from_secs(10), || fw
            .stderr()
            .contains("connected")),
        "{}",
        fw.output()
    );
    std::thread::sleep(Duration::from_millis(300));
    fw.interrupt();
    fw.wait_success(Duration::from_secs(5));
    assert_eq!(fw.json()["terminated_by_signal"], true);
    plant.terminate();
    plant.wait_success(Duration::from_secs(5));
    let r = plant.json();
    assert_eq!(r["terminated_by_signal"], true, "{r}");
    assert!(r["commands"]["accepted"].as_u64().unwrap() > 100, "{r}");
    assert!(
        plant.stderr().contains("Hold command"),
        "the firmware's last frame asked the plant to brake"
    );
    // both released everything; only the prefix's domain segment was left, and it goes
    assert_eq!(s.leftovers(), Vec::<std::path::PathBuf>::new());
}

/// One plant per instance: a second one is refused (it would answer the firmware in turn with
/// the first, each answer a plant restart to it); after the first is killed, a new one starts.
#[test]
fn a_second_plant_on_an_instance_is_refused() {
    let s = Scratch::new("two-plants");
    let plant = |name: &str| {
        let mut args = vec!["plant".to_string()];
        args.extend(s.ipc_args());
        Proc::spawn(&s, name, &sixbar(), &args)
    };
    let mut first = plant("first");
    let mut observer = sixbar_e2e::Observer::new(&s);
    assert!(
        observer.until(Duration::from_secs(20), |o| o.sensor.is_some()),
        "{}",
        first.output()
    );
    drop(observer);
    let mut second = plant("second");
    assert_eq!(
        second.wait(Duration::from_secs(20)).code(),
        Some(2),
        "{}",
        second.output()
    );
    assert!(
        second.stderr().contains("already has a plant"),
        "{}",
        second.output()
    );
    assert!(first.running(), "the first plant goes on");
    first.kill9();
    let mut third = plant("third");
    let mut observer = sixbar_e2e::Observer::new(&s);
    assert!(
        observer.until(Duration::from_secs(20), |o| o.sensor.is_some()),
        "a plant after a killed one must start\n{}",
        third.output()
    );
    drop(observer);
    assert!(third.running(), "{}", third.output());
    third.terminate();
    third.wait_success(Duration::from_secs(10));
}

/// One firmware per instance: a second one is refused (two would drive the plant in turn and
/// fault each other with tracking errors); after the first is killed, a new one takes over.
#[test]
fn a_second_firmware_on_an_instance_is_refused() {
    let s = Scratch::new("two-firmwares");
    let mut args = vec!["plant".to_string(), "--clock".into(), "realtime".into()];
    args.extend(s.ipc_args());
    let mut plant = Proc::spawn(&s, "plant", &sixbar(), &args);
    let firmware_proc = |name: &str| {
        // a sensor timeout no scheduling stall of a loaded machine reaches: not tested here
        let mut args: Vec<String> = ["--clock", "realtime", "--sensor-timeout-ms", "1000"]
            .iter()
            .map(|a| a.to_string())
            .collect();
        args.extend(s.ipc_args());
        Proc::spawn(&s, name, &firmware(), &args)
    };
    let mut first = firmware_proc("firmware1");
    let mut observer = sixbar_e2e::Observer::new(&s);
    assert!(
        observer.until(Duration::from_secs(20), |o| o.command.is_some()),
        "{}",
        first.output()
    );
    let first_session = observer.command.map(|c| c.header.session);
    drop(observer);
    let mut second = firmware_proc("firmware2");
    assert_eq!(
        second.wait(Duration::from_secs(20)).code(),
        Some(1),
        "{}",
        second.output()
    );
    assert!(
        second.stderr().contains("already has a firmware"),
        "{}",
        second.output()
    );
    assert!(first.running(), "the first firmware goes on");
    first.kill9();
    let mut third = firmware_proc("firmware3");
    let mut observer = sixbar_e2e::Observer::new(&s);
    assert!(
        observer.until(Duration::from_secs(20), |o| o
            .command
            .is_some_and(|c| Some(c.header.session) != first_session)),
        "a firmware after a killed one must start\n{}",
        third.output()
    );
    drop(observer);
    assert!(third.running(), "{}", third.output());
    third.terminate();
    third.wait(Duration::from_secs(10));
    plant.terminate();
    plant.wait_success(Duration::from_secs(10));
}
