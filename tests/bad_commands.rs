//! A rogue publisher on the command service of a running plant: frames with an unknown
//! protocol version, an unknown mode, non-finite or out-of-stroke lengths, or a stale sequence
//! number are rejected and counted, never applied; a good frame in between is applied.

use sixbar_e2e::{Observer, Proc, Scratch, sixbar};
use sixbar_hal::BankCommand;
use sixbar_ipc::Endpoint;
use sixbar_msgs::{ActuatorCommandFrame, PROTOCOL_VERSION, PlantFlags, RejectionReason};
use std::time::Duration;

#[test]
fn bad_commands_are_rejected_counted_and_never_applied() {
    let s = Scratch::new("bad-commands");
    let mut args = vec!["plant".to_string(), "--json".into()];
    args.extend(s.ipc_args());
    let mut plant = Proc::spawn(&s, "plant", &sixbar(), &args);
    let mut obs = Observer::new(&s);
    assert!(
        obs.until(Duration::from_secs(10), |o| o.sensor.is_some()),
        "no sensor frame\n{}",
        plant.output()
    );
    let start = obs.sensor.unwrap();
    assert_eq!((start.time_us, start.answers_sequence), (0, 0));

    let rogue = Endpoint::open(&s.ipc, "rogue").unwrap();
    let tx = rogue.tx::<ActuatorCommandFrame>().unwrap();
    let good = BankCommand {
        target_length_m: [0.2; 6],
    };
    let frame = |seq| ActuatorCommandFrame::track(0xbad, seq, 0, 0, 1000, &good);
    let mut v = frame(1);
    v.header.version = PROTOCOL_VERSION + 1;
    let mut nan = frame(1);
    nan.target_length_m[4] = f32::NAN;
    let mut far = frame(1);
    far.target_length_m[0] = 0.5;
    let mut mode = frame(1);
    mode.mode = 77;
    for f in [v, nan, far, mode] {
        tx.send(&f).unwrap();
    }
    // nothing was applied: in lockstep the plant would have advanced and answered
    std::thread::sleep(Duration::from_millis(200));
    let still = obs.poll().sensor.unwrap();
    assert_eq!(
        (still.time_us, still.answers_sequence),
        (0, 0),
        "a rejected frame moved the plant"
    );
    assert_eq!(still.rejected_commands, 4);
    assert!(still.flags().has(PlantFlags::LAST_COMMAND_REJECTED));
    // the frame says why the last one was rejected: its mode byte
    assert_eq!(
        still.flags().rejection(),
        Some((RejectionReason::UnknownMode, None))
    );

    tx.send(&frame(5)).unwrap();
    assert!(
        obs.until(Duration::from_secs(5), |o| o
            .sensor
            .is_some_and(|f| f.answers_sequence == 5)),
        "{}",
        plant.output()
    );
    assert_eq!(
        obs.sensor.unwrap().time_us,
        1000,
        "the good frame was applied: one period"
    );
    tx.send(&frame(3)).unwrap(); // stale
    assert!(
        obs.until(Duration::from_secs(5), |o| o
            .sensor
            .is_some_and(|f| f.rejected_commands == 5)),
        "{}",
        plant.output()
    );
    assert_eq!(obs.sensor.unwrap().answers_sequence, 5);
    assert_eq!(
        obs.sensor.unwrap().flags().rejection(),
        Some((RejectionReason::StaleSequence, None))
    );

    plant.terminate();
    plant.wait_success(Duration::from_secs(5));
    let r = plant.json();
    let c = &r["commands"]["rejected"];
    assert_eq!(
        [
            &c["unknown_version"],
            &c["malformed"],
            &c["non_finite"],
            &c["out_of_stroke"],
            &c["stale_sequence"]
        ],
        [1, 1, 1, 1, 1].map(serde_json::Value::from).each_ref(),
        "{r}"
    );
    assert_eq!(r["commands"]["accepted"], 1);
    assert_eq!(r["periods"], 1, "exactly one command was applied");
    assert!(
        plant.stderr().contains("rejected command"),
        "{}",
        plant.stderr()
    );
    // the good frame was not flagged as a gait command: nothing recorded, and the plant says so
    assert!(r["gait_start_us"].is_null(), "{r}");
    assert!(
        plant
            .stderr()
            .contains("warning: no accepted command carried the GAIT flag"),
        "{}",
        plant.stderr()
    );
    drop((obs, tx, rogue));
    assert_eq!(s.leftovers(), Vec::<std::path::PathBuf>::new());
}
