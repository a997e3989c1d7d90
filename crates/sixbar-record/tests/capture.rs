//! Recording a real lockstep run (controller + plant) and replaying it bit for bit.

use sixbar_control::{Controller, ControllerConfig, OperatorCommand, TimetableGait};
use sixbar_plant::{Plant, PlantConfig, run_lockstep};
use sixbar_record::capture::{ControllerSetup, RunCapture, run_header};
use sixbar_record::replay::{Divergence, replay, replay_with};
use sixbar_record::run::{Record, RunLog};
use sixbar_record::series::RunSeries;
use sixbar_record::{OnDamage, read_log};
use std::convert::Infallible;
use std::path::Path;

/// Records `periods` control periods of the paper's gait on the paper's plant into `path`, the
/// way `sixbar simulate --record` does.
fn record_run(path: &Path, periods: u64) -> RunLog {
    let robot = sixbar_model::Robot::paper();
    let plant_cfg = PlantConfig::default();
    let ctrl_cfg = ControllerConfig::default();
    let gait = TimetableGait::paper();
    let mut plant = Plant::new(robot.clone(), plant_cfg).unwrap();
    plant.settle();
    let mut ctrl = Controller::new(ctrl_cfg, gait).unwrap();
    let capture = RunCapture::start(
        path,
        &run_header("test", robot.params(), &plant_cfg, &ctrl_cfg, &gait),
    )
    .unwrap();
    let started = ctrl.handle(plant.time_us(), OperatorCommand::Start);
    capture.operator(plant.time_us(), OperatorCommand::Start, started.is_ok());
    run_lockstep(
        &mut plant,
        periods,
        |t, r| {
            let out = ctrl.tick(t, Ok(r));
            capture.tick(t, Ok(r), &out);
            Ok::<_, Infallible>(Some(out.command))
        },
        |p| capture.plant(p),
    )
    .unwrap();
    let stats = capture.finish().unwrap();
    assert_eq!(stats.lost, 0);
    let log = read_log::<Record>(path, OnDamage::Stop).unwrap();
    assert!(log.is_complete(), "{:?}", log.problems());
    log
}

#[test]
fn a_recorded_lockstep_run_replays_bit_for_bit_and_a_changed_command_is_found() {
    let dir = tempfile::tempdir().unwrap();
    let mut log = record_run(&dir.path().join("run.log"), 3000);
    let s = RunSeries::from_log(&log);
    assert_eq!(s.commands.len(), 3000);
    assert_eq!(s.sensors.len(), 3000);
    assert_eq!(s.telemetry.len(), 301, "every 10th period plus the start");
    assert_eq!(s.operators.len(), 1);
    // The gait is running by the end (homing from the settled pose is quick).
    assert_eq!(
        s.commands.last().unwrap().controller_state(),
        sixbar_msgs::ControllerStateCode::Running
    );

    let report = replay(&log).unwrap();
    assert!(report.identical(), "{:?}", report.first_divergence);
    assert_eq!(
        (report.commands, report.operators, report.without_readings),
        (3000, 1, 0)
    );
    assert_eq!(report.recorded_digest, report.replayed_digest);

    // Flip the last bit of one bar of command #2000: the replay names that tick.
    let mut seen = 0;
    for r in &mut log.records {
        if let Record::Command(c) = r {
            if seen == 2000 {
                c.target_length_m[3] = f32::from_bits(c.target_length_m[3].to_bits() ^ 1);
                break;
            }
            seen += 1;
        }
    }
    let report = replay(&log).unwrap();
    assert!(!report.identical());
    assert_eq!(
        report.divergent_commands, 1,
        "the controller does not read its own past commands back"
    );
    match report.first_divergence.unwrap() {
        Divergence::Command {
            index, tick, bars, ..
        } => assert_eq!((index, tick, bars), (2000, 2000, vec![3])),
        d => panic!("{d}"),
    }
    assert_ne!(report.recorded_digest, report.replayed_digest);
}

#[test]
fn a_different_controller_diverges_at_the_first_tick_it_acts_differently() {
    let dir = tempfile::tempdir().unwrap();
    let log = record_run(&dir.path().join("run.log"), 1500);
    let (setup, gait) = ControllerSetup::from_header(&log.header).unwrap();
    assert_eq!(setup.config, ControllerConfig::default());
    // The same table with the quintic STEP5 instead of the cubic STEP.
    let step5 = TimetableGait::new(*gait.schedule(), sixbar_control::Profile::Step5);
    let report = replay_with(&log, setup.config, step5).unwrap();
    let Some(Divergence::Command { index, .. }) = report.first_divergence.clone() else {
        panic!("no divergence: {report:?}");
    };
    assert!(index > 0 && index < 1500, "{index}");
    assert_eq!(
        report.identical, index,
        "every command before the first divergence matched"
    );
    let s = RunSeries::from_log(&log);
    let running_from = s
        .commands
        .iter()
        .position(|c| c.controller_state() == sixbar_msgs::ControllerStateCode::Running)
        .unwrap();
    assert!(
        index as usize > running_from,
        "homing is the same; the gait differs once it runs"
    );
}

#[test]
fn a_log_without_controller_setup_is_refused_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let mut log = record_run(&dir.path().join("run.log"), 10);
    log.header.extra.clear();
    let e = replay(&log).unwrap_err();
    assert!(e.contains("no controller setup"), "{e}");
    log.header.gait_table = "L7 + -".into();
    log.header
        .extra
        .insert("controller".into(), serde_json::json!({"config": 1}));
    let e = replay(&log).unwrap_err();
    assert!(e.contains("invalid"), "{e}");
}

/// A mock bank whose reads fail with `Timeout` in one tick range and whose commands are refused
/// with `InvalidCommand` at one tick.
struct FaultyBank {
    inner: sixbar_hal::mock::MockBank,
    tick: u64,
    failing_reads: std::ops::Range<u64>,
    refused_command: u64,
}

impl sixbar_hal::ErrorType for FaultyBank {
    type Error = sixbar_hal::ErrorKind;
}

impl sixbar_hal::ActuatorBank for FaultyBank {
    fn read(&mut self) -> Result<sixbar_hal::BankReadings, sixbar_hal::ErrorKind> {
        if self.failing_reads.contains(&self.tick) {
            return Err(sixbar_hal::ErrorKind::Timeout);
        }
        self.inner.read()
    }
    fn command(&mut self, c: &sixbar_hal::BankCommand) -> Result<(), sixbar_hal::ErrorKind> {
        if self.tick == self.refused_command {
            return Err(sixbar_hal::ErrorKind::InvalidCommand);
        }
        self.inner.command(c)
    }
}

#[test]
fn read_faults_and_refused_commands_replay_exactly() {
    use sixbar_hal::{ActuatorBank, Error as _};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("faults.log");
    let robot = sixbar_model::Robot::paper();
    let (ctrl_cfg, gait) = (ControllerConfig::default(), TimetableGait::paper());
    let header = run_header(
        "test",
        robot.params(),
        &PlantConfig::default(),
        &ctrl_cfg,
        &gait,
    );
    let capture = RunCapture::start(&path, &header).unwrap();
    let mut ctrl = Controller::new(ctrl_cfg, gait).unwrap();
    let mut bank = FaultyBank {
        inner: Default::default(),
        tick: 0,
        failing_reads: 500..540,
        refused_command: 900,
    };
    let ok = ctrl.handle(0, OperatorCommand::Start).is_ok();
    capture.operator(0, OperatorCommand::Start, ok);
    for tick in 0..1200u64 {
        let now = tick * 1000;
        bank.tick = tick;
        bank.inner.now_us = now;
        // what `sixbar_control::drive` does, with the capture hooks in between
        let readings = bank.read().map_err(|e| e.kind());
        let out = ctrl.tick(now, readings.as_ref().map_err(|k| *k));
        capture.tick(now, readings.as_ref().map_err(|k| *k), &out);
        if out.command_valid
            && let Err(e) = bank.command(&out.command)
        {
            ctrl.command_failed(now, e.kind());
            capture.command_failed(now, e.kind());
        }
    }
    capture.finish().unwrap();
    assert!(
        matches!(ctrl.state(), sixbar_control::State::Fault(_)),
        "the refused command latched a fault"
    );

    let mut log = read_log::<Record>(&path, OnDamage::Stop).unwrap();
    let s = RunSeries::from_log(&log);
    assert_eq!((s.sensor_faults.len(), s.command_faults.len()), (40, 1));
    let report = replay(&log).unwrap();
    assert!(report.identical(), "{:?}", report.first_divergence);

    // Without the record of the refusal the replayed controller keeps running: found at tick 901.
    log.records
        .retain(|r| !matches!(r, Record::CommandFailed { .. }));
    match replay(&log).unwrap().first_divergence {
        Some(Divergence::Command { tick, .. }) => assert_eq!(tick, 901),
        d => panic!("{d:?}"),
    }
}
