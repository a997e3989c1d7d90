//! The transport end to end inside one process: a fake plant on its own thread (own node)
//! answers the firmware-side bank over real iceoryx2 shared memory. Every test has its own
//! instance and prefix, and checks that nothing is left under `/dev/shm` afterwards.

use sixbar_hal::{ActuatorBank, BankCommand, BankReadings, Error as _, ErrorKind};
use sixbar_ipc::bank::{BankOptions, FirmwarePorts, Pacing};
use sixbar_ipc::cleanup::{leftover_files, remove_domain_if_idle};
use sixbar_ipc::gate::CommandGate;
use sixbar_ipc::{Endpoint, IpcConfig, IpcError, PlantPorts, WaitMode};
use sixbar_msgs::{
    CommandLimits, CommandMode, ControllerFault, ControllerStateCode, FrameKind, OperatorAckFrame,
    OperatorCode, OperatorFrame, OperatorOutcome, PlantInfoFrame, PlantMismatch, SensorFrame,
};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, mpsc};
use std::thread;
use std::time::{Duration, Instant};

fn config(test: &str) -> IpcConfig {
    static N: AtomicU64 = AtomicU64::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    IpcConfig::with_prefix(test, &format!("sxlink{}_{n}_", std::process::id())).unwrap()
}

fn assert_clean(config: &IpcConfig) {
    remove_domain_if_idle(config).unwrap();
    assert_eq!(
        leftover_files(config).unwrap(),
        Vec::<std::path::PathBuf>::new()
    );
}

/// A lockstep plant: answers every admitted command with readings whose lengths are the
/// command's and whose time is one period later. Stops after `answers` answers (then stays
/// silent until `stop`), reports admitted sequence numbers.
fn fake_plant(
    config: IpcConfig,
    mode: WaitMode,
    answers: usize,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<u32>,
    admitted: mpsc::Sender<u64>,
) -> thread::JoinHandle<sixbar_msgs::RejectionCounters> {
    thread::spawn(move || {
        let ports = PlantPorts::open(&config).unwrap();
        let waiter = ports.command_waiter(mode).unwrap();
        let mut gate = CommandGate::new(CommandLimits::PAPER);
        let mut r = BankReadings::default();
        r.actuators.iter_mut().for_each(|a| a.length_m = 0.18);
        let mut seq = 1;
        ports
            .state
            .send(&SensorFrame::new(ports.session(), seq, 0, &r))
            .unwrap();
        ready.send(ports.session()).unwrap();
        let mut answered = 0;
        while !stop.load(Ordering::Relaxed) {
            waiter.wait(Duration::from_millis(5)).unwrap();
            ports.serve_late_joiners().unwrap();
            while let Some(f) = ports.commands.try_recv().unwrap() {
                let Ok(a) = gate.admit(&f) else { continue };
                admitted.send(a.sequence).unwrap();
                if answered == answers || a.mode == CommandMode::Hold {
                    continue;
                }
                r.time_us += 1000;
                r.actuators
                    .iter_mut()
                    .zip(a.command.target_length_m)
                    .for_each(|(x, t)| x.length_m = t);
                seq += 1;
                ports
                    .state
                    .send(&SensorFrame::new(ports.session(), seq, a.sequence, &r))
                    .unwrap();
                answered += 1;
            }
        }
        gate.counters()
    })
}

#[test]
fn lockstep_bank_gets_each_answer_then_times_out() {
    lockstep_answers_then_timeout("lockstep", WaitMode::Event);
}

#[test]
fn hybrid_wait_gets_each_answer_then_times_out() {
    // polls the listener first, then sleeps in the WaitSet: the same answers and the same timeout
    lockstep_answers_then_timeout("hybrid", WaitMode::Hybrid);
}

fn lockstep_answers_then_timeout(name: &str, mode: WaitMode) {
    let cfg = config(name);
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = mpsc::channel();
    let (adm_tx, admitted) = mpsc::channel();
    let plant = fake_plant(cfg.clone(), mode, 3, stop.clone(), ready_tx, adm_tx);
    let plant_session = ready.recv().unwrap();
    {
        let ports = FirmwarePorts::open(&cfg).unwrap();
        let opts = BankOptions {
            wait: mode,
            answer_timeout: Duration::from_millis(200),
            ..BankOptions::default()
        };
        let mut bank = ports.bank(opts).unwrap();
        let first = bank
            .connect(Duration::from_secs(5), &AtomicBool::new(false))
            .unwrap();
        assert_eq!(first.header.session, plant_session);
        assert_eq!(
            bank.read().unwrap().time_us,
            0,
            "the connect frame is the first reading"
        );
        for k in 1..=3u64 {
            let l = 0.18 + 0.01 * k as f32;
            bank.command(&BankCommand {
                target_length_m: [l; 6],
            })
            .unwrap();
            let r = bank.read().unwrap();
            assert_eq!(r.time_us, 1000 * k);
            assert_eq!(
                r.lengths_m(),
                [l; 6],
                "the answer to command {k}, not an older frame"
            );
        }
        // the plant stops answering: a timeout, reported as the HAL's Timeout
        bank.command(&BankCommand {
            target_length_m: [0.2; 6],
        })
        .unwrap();
        let t = Instant::now();
        let e = bank.read().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Timeout);
        assert!(t.elapsed() >= Duration::from_millis(200) && t.elapsed() < Duration::from_secs(2));
        // refused locally like the mock bank: never sent
        let e = bank
            .command(&BankCommand {
                target_length_m: [f32::NAN; 6],
            })
            .unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidCommand);
        let s = bank.stats();
        assert_eq!(
            (s.commands_sent, s.readings, s.timeouts, s.refused_commands),
            (4, 4, 1, 1)
        );
    }
    stop.store(true, Ordering::Relaxed);
    let counters = plant.join().unwrap();
    assert_eq!(admitted.try_iter().collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    assert_eq!(counters.total(), 0);
    assert_clean(&cfg);
}

#[test]
fn a_restarted_firmware_continues_the_plant_sequence_and_stale_frames_are_rejected() {
    let cfg = config("takeover");
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = mpsc::channel();
    let (adm_tx, admitted) = mpsc::channel();
    let plant = fake_plant(
        cfg.clone(),
        WaitMode::Event,
        100,
        stop.clone(),
        ready_tx,
        adm_tx,
    );
    ready.recv().unwrap();
    let opts = BankOptions {
        answer_timeout: Duration::from_millis(500),
        ..BankOptions::default()
    };
    for _run in 0..2 {
        let ports = FirmwarePorts::open(&cfg).unwrap();
        let mut bank = ports.bank(opts).unwrap();
        bank.connect(Duration::from_secs(5), &AtomicBool::new(false))
            .unwrap();
        bank.read().unwrap();
        for _ in 0..2 {
            bank.command(&BankCommand {
                target_length_m: [0.2; 6],
            })
            .unwrap();
            bank.read().unwrap();
        }
    }
    // a rogue publisher replays sequence 1 and sends garbage: rejected and counted
    {
        let rogue = Endpoint::open(&cfg, "rogue").unwrap();
        let tx = rogue.tx::<sixbar_msgs::ActuatorCommandFrame>().unwrap();
        let good = BankCommand {
            target_length_m: [0.2; 6],
        };
        let mut f = sixbar_msgs::ActuatorCommandFrame::track(9, 1, 0, 0, 1000, &good);
        tx.send(&f).unwrap();
        f.header.sequence = 1000;
        f.header.version = 99;
        tx.send(&f).unwrap();
        f.header.version = sixbar_msgs::PROTOCOL_VERSION;
        f.target_length_m[2] = f32::INFINITY;
        tx.send(&f).unwrap();
        f.target_length_m[2] = 0.3;
        tx.send(&f).unwrap();
        thread::sleep(Duration::from_millis(100));
    }
    stop.store(true, Ordering::Relaxed);
    let c = plant.join().unwrap();
    // the second firmware went on from the first one's sequence numbers
    assert_eq!(admitted.try_iter().collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    assert_eq!(
        (
            c.stale_sequence,
            c.unknown_version,
            c.non_finite,
            c.out_of_stroke
        ),
        (1, 1, 1, 1)
    );
    assert_clean(&cfg);
}

/// Newest-reading pacing with a 50 ms answer timeout.
fn latest_50ms() -> BankOptions {
    BankOptions {
        answer_timeout: Duration::from_millis(50),
        pacing: Pacing::Latest,
        ..BankOptions::default()
    }
}

#[test]
fn latest_pacing_detects_silence_and_a_plant_restart() {
    let cfg = config("latest");
    let ports = FirmwarePorts::open(&cfg).unwrap();
    let mut bank = ports.bank(latest_50ms()).unwrap();
    assert_eq!(
        bank.read().unwrap_err().kind(),
        ErrorKind::Timeout,
        "no plant yet"
    );
    let mut sessions = Vec::new();
    for plant_run in 0..2u64 {
        let plant = PlantPorts::open(&cfg).unwrap();
        sessions.push(plant.session());
        // each plant's clock starts near 0; the second one's readings continue after the first's
        for (seq, t) in [(1, 77), (2, 1077)] {
            let r = BankReadings {
                time_us: t,
                ..Default::default()
            };
            plant
                .state
                .send(&SensorFrame::new(plant.session(), seq, 0, &r))
                .unwrap();
            let expect = if plant_run == 0 { t } else { 1078 + (t - 77) };
            assert_eq!(
                bank.read().unwrap().time_us,
                expect,
                "plant run {plant_run}, frame {seq}"
            );
            assert_eq!(bank.take_plant_restart(), plant_run == 1 && seq == 1);
        }
        drop(plant);
        thread::sleep(Duration::from_millis(60));
        assert_eq!(
            bank.read().unwrap_err().kind(),
            ErrorKind::Timeout,
            "a silent plant is a timeout"
        );
    }
    assert_ne!(sessions[0], sessions[1]);
    assert_eq!(bank.stats().plant_restarts, 1);
    drop(bank);
    drop(ports);
    assert_clean(&cfg);
}

/// Damaged or foreign sensor frames (an answer to a sequence number no firmware sends, a time
/// stamp at the end of the clock) are refused or saturate; they never panic the bank.
#[test]
fn damaged_sensor_frames_neither_panic_nor_poison_the_sequence() {
    let cfg = config("damaged");
    let ports = FirmwarePorts::open(&cfg).unwrap();
    let mut bank = ports.bank(latest_50ms()).unwrap();
    let plant = PlantPorts::open(&cfg).unwrap();
    let r = |t| BankReadings {
        time_us: t,
        ..Default::default()
    };
    // answers u64::MAX: counted invalid, connect waits for a sane frame
    plant
        .state
        .send(&SensorFrame::new(plant.session(), 1, u64::MAX, &r(10)))
        .unwrap();
    plant
        .state
        .send(&SensorFrame::new(plant.session(), 2, 41, &r(20)))
        .unwrap();
    let f = bank
        .connect(Duration::from_secs(2), &AtomicBool::new(false))
        .unwrap();
    assert_eq!((f.answers_sequence, bank.stats().invalid_frames), (41, 1));
    assert_eq!(bank.next_sequence(), 42);
    // a frame stamped at the end of the clock, then a new plant: the offset saturates
    plant
        .state
        .send(&SensorFrame::new(plant.session(), 3, 41, &r(u64::MAX)))
        .unwrap();
    assert_eq!(bank.read().unwrap().time_us, u64::MAX);
    drop(plant);
    let plant = PlantPorts::open(&cfg).unwrap();
    plant
        .state
        .send(&SensorFrame::new(plant.session(), 1, 0, &r(1000)))
        .unwrap();
    assert_eq!(bank.read().unwrap().time_us, u64::MAX);
    assert!(bank.take_plant_restart());
    drop(plant);
    drop(bank);
    drop(ports);
    assert_clean(&cfg);
}

#[test]
fn busy_poll_and_operator_frames() {
    let cfg = config("busy");
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready) = mpsc::channel();
    let (adm_tx, _admitted) = mpsc::channel();
    let plant = fake_plant(
        cfg.clone(),
        WaitMode::Event,
        1000,
        stop.clone(),
        ready_tx,
        adm_tx,
    );
    ready.recv().unwrap();
    {
        let ports = FirmwarePorts::open(&cfg).unwrap();
        let opts = BankOptions {
            wait: WaitMode::BusyPoll,
            answer_timeout: Duration::from_secs(1),
            ..BankOptions::default()
        };
        let mut bank = ports.bank(opts).unwrap();
        bank.connect(Duration::from_secs(5), &AtomicBool::new(false))
            .unwrap();
        bank.read().unwrap();
        for _ in 0..50 {
            bank.command(&BankCommand {
                target_length_m: [0.21; 6],
            })
            .unwrap();
            assert_eq!(bank.read().unwrap().lengths_m(), [0.21; 6]);
        }
        let op = Endpoint::open(&cfg, "operator").unwrap();
        let tx = op.tx::<OperatorFrame>().unwrap();
        tx.send(&OperatorFrame::new(1, 1, OperatorCode::Pause))
            .unwrap();
        let mut bad = OperatorFrame::new(1, 2, OperatorCode::Start);
        bad.command = 42;
        tx.send(&bad).unwrap();
        let got = ports.operator_commands().unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].command, Ok(OperatorCode::Pause));
        assert_eq!(
            got[1].command,
            Err(sixbar_msgs::Rejection::UnknownOperatorCommand { found: 42 })
        );
    }
    stop.store(true, Ordering::Relaxed);
    plant.join().unwrap();
    assert_clean(&cfg);
}

/// Each operator frame the firmware takes is answered on the acknowledgement service with the
/// header of that frame, so that every sender finds its own answer; the publisher exists only
/// once the operator frames are taken (a controller that never takes them has none).
#[test]
fn operator_frames_are_acknowledged_each_by_its_header() {
    let cfg = config("ack");
    let ports = FirmwarePorts::open(&cfg).unwrap();
    let op = Endpoint::open(&cfg, "operator").unwrap();
    let acks = op.rx::<OperatorAckFrame>().unwrap();
    let (one, two) = (
        op.tx::<OperatorFrame>().unwrap(),
        op.tx::<OperatorFrame>().unwrap(),
    );
    assert_eq!(
        acks.publishers(),
        0,
        "no publisher before the frames are taken"
    );
    one.send(&OperatorFrame::new(11, 1, OperatorCode::Start))
        .unwrap();
    two.send(&OperatorFrame::new(22, 1, OperatorCode::Pause))
        .unwrap();
    let mut bad = OperatorFrame::new(11, 2, OperatorCode::Stop);
    bad.header.version += 1;
    one.send(&bad).unwrap();
    let got = ports.operator_commands().unwrap();
    assert_eq!(acks.publishers(), 1);
    assert_eq!(got.len(), 3);
    for (i, r) in got.iter().enumerate() {
        let (outcome, state) = match r.command {
            Ok(OperatorCode::Start) => (OperatorOutcome::Applied, ControllerStateCode::Homing),
            Ok(_) => (OperatorOutcome::Refused, ControllerStateCode::Homing),
            Err(_) => (OperatorOutcome::InvalidFrame, ControllerStateCode::Homing),
        };
        let reached = ports
            .acknowledge(r, outcome, (state, ControllerFault::None), 100 + i as u64)
            .unwrap();
        assert_eq!(reached, 1);
    }
    let mut answers = Vec::new();
    while let Some(a) = acks.try_recv().unwrap() {
        answers.push(a);
    }
    assert_eq!(answers.len(), 3);
    for (n, a) in answers.iter().enumerate() {
        assert_eq!(a.header.check(FrameKind::OperatorAck), Ok(()));
        assert_eq!(a.header.session, ports.session());
        assert_eq!(a.header.sequence, n as u64 + 1, "one sequence per ack");
        assert_eq!(a.tick, 100 + n as u64);
    }
    let find = |session, sequence| {
        answers
            .iter()
            .find(|a| a.acknowledges(session, sequence))
            .unwrap_or_else(|| panic!("no ack of {session}/{sequence}: {answers:?}"))
    };
    assert_eq!(find(11, 1).outcome(), Some(OperatorOutcome::Applied));
    assert_eq!(find(11, 1).command(), Some(OperatorCode::Start));
    assert_eq!(find(22, 1).outcome(), Some(OperatorOutcome::Refused));
    assert_eq!(find(22, 1).command(), Some(OperatorCode::Pause));
    assert_eq!(find(11, 2).outcome(), Some(OperatorOutcome::InvalidFrame));
    assert_eq!(find(11, 2).controller_state(), ControllerStateCode::Homing);
    drop((acks, one, two, op, ports));
    assert_clean(&cfg);
}

/// `connect` checks the bank's period, stroke and pacing against the plant's configuration
/// frame, and again after a plant restart (`check_plant`); a plant without a configuration
/// publisher is not checked.
#[test]
fn connect_checks_the_plants_configuration() {
    let cfg = config("plantinfo");
    let ports = FirmwarePorts::open(&cfg).unwrap();
    let stop = AtomicBool::new(false);
    let info = |period_us, lockstep| {
        PlantInfoFrame::new(
            0,
            period_us,
            125_000,
            (0.18, 0.26),
            1e-6,
            0.05,
            400.0,
            lockstep,
        )
    };
    let plant = PlantPorts::open(&cfg).unwrap();
    plant.publish_info(&info(1000, true)).unwrap();
    plant.serve_late_joiners().unwrap();
    let first = |plant: &PlantPorts| {
        plant
            .state
            .send(&SensorFrame::new(
                plant.session(),
                1,
                0,
                &BankReadings::default(),
            ))
            .unwrap();
    };
    first(&plant);

    // the same settings: connected, the plant's values at hand
    let mut bank = ports.bank(BankOptions::default()).unwrap();
    bank.connect(Duration::from_secs(2), &stop).unwrap();
    let got = bank.plant_info().expect("the plant's configuration");
    assert_eq!((got.period_us, got.header.session), (1000, plant.session()));
    drop(bank);

    // another period, a wider stroke, lockstep against a real-time plant: refused
    let refused = |options: BankOptions| {
        // each bank takes the frames from here on
        first(&plant);
        let mut bank = ports.bank(options).unwrap();
        match bank.connect(Duration::from_secs(2), &stop) {
            Err(IpcError::Mismatch(m)) => m,
            other => panic!("{other:?}"),
        }
    };
    assert_eq!(
        refused(BankOptions {
            period_us: 500,
            ..BankOptions::default()
        }),
        PlantMismatch::Period {
            plant_us: 1000,
            controller_us: 500
        }
    );
    let wide = refused(BankOptions {
        limits: CommandLimits {
            min_length_m: 0.18,
            max_length_m: 0.30,
        },
        ..BankOptions::default()
    });
    assert!(matches!(wide, PlantMismatch::Stroke { .. }), "{wide:?}");

    // a restarted plant on its real-time clock: the lockstep bank refuses it after the restart
    first(&plant);
    let mut bank = ports.bank(BankOptions::default()).unwrap();
    bank.connect(Duration::from_secs(2), &stop).unwrap();
    drop(plant);
    let plant = PlantPorts::open(&cfg).unwrap();
    plant.publish_info(&info(1000, false)).unwrap();
    plant.serve_late_joiners().unwrap();
    first(&plant);
    let started = Instant::now();
    while !bank.take_plant_restart() {
        let _ = bank.read();
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "no restart seen"
        );
    }
    // no command reaches the new plant before it is checked
    let cmd = BankCommand {
        target_length_m: [0.18; 6],
    };
    assert!(matches!(
        bank.command(&cmd),
        Err(sixbar_ipc::bank::BankError::Link(IpcError::Mismatch(
            PlantMismatch::LockstepAgainstRealtime
        )))
    ));
    assert!(plant.commands.try_recv().unwrap().is_none());
    assert!(matches!(
        bank.check_plant(&stop),
        Err(IpcError::Mismatch(PlantMismatch::LockstepAgainstRealtime))
    ));
    drop(bank);

    // a plant without a configuration publisher: connected, unchecked
    drop(plant);
    let bare = Endpoint::open(&cfg, "bare-plant").unwrap();
    let state = bare.tx::<SensorFrame>().unwrap();
    state
        .send(&SensorFrame::new(99, 1, 0, &BankReadings::default()))
        .unwrap();
    let mut bank = ports
        .bank(BankOptions {
            period_us: 500,
            ..BankOptions::default()
        })
        .unwrap();
    bank.connect(Duration::from_secs(2), &stop).unwrap();
    assert!(bank.plant_info().is_none());
    drop(bank);
    drop((state, bare, ports));
    assert_clean(&cfg);
}
