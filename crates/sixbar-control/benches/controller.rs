//! Criterion benchmarks of the controller's pure functions: STEP (eq. 24) and STEP5, the
//! Table 4 timetable, one `tick` of the controller for six bars while running the gait, a tick
//! of the homing ramp, and an operator command through the state machine.
//!
//! `cargo bench -p sixbar-control --bench controller`; `sixbar bench` measures the same
//! operations in its own run (see docs/benchmarks.md).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use sixbar_control::{
    Controller, ControllerConfig, OperatorCommand, Profile, Schedule, State, TimetableGait, drive,
    step, step5,
};
use sixbar_hal::mock::MockBank;
use sixbar_hal::{ActuatorBank, BankCommand, BankReadings};
use std::hint::black_box;

const PERIOD_US: u64 = 1_000;

fn profiles(c: &mut Criterion) {
    let mut g = c.benchmark_group("profile");
    // mid-window of a 5 s window, stroke 0.18 -> 0.26 m
    g.bench_function("step", |b| {
        b.iter(|| step(black_box(2_345_678.0), 0.0, 0.18, 5e6, 0.26))
    });
    g.bench_function("step5", |b| {
        b.iter(|| step5(black_box(2_345_678.0), 0.0, 0.18, 5e6, 0.26))
    });
    g.finish();
}

fn timetable(c: &mut Criterion) {
    let gait = TimetableGait::paper();
    c.bench_function("timetable/at", |b| {
        b.iter(|| gait.at(black_box(27_654_321)))
    });
}

/// A controller running Table 4 with `profile`, `t_us` into the gait, and the bank's readings.
fn running(profile: Profile, t_us: u64) -> (Controller<TimetableGait>, MockBank, u64) {
    let gait = TimetableGait::new(Schedule::paper_table4(), profile);
    let mut ctrl = Controller::new(ControllerConfig::default(), gait).expect("paper configuration");
    let mut bank = MockBank::default();
    ctrl.handle(0, OperatorCommand::Start)
        .expect("Start from Idle");
    let mut t = 0;
    // homing (instant from the retracted mock) flows into the gait
    while !matches!(ctrl.state(), State::Running { .. }) || ctrl.gait_time_us() < t_us {
        bank.now_us = t;
        drive(&mut ctrl, &mut bank, t);
        t += PERIOD_US;
        assert!(!matches!(ctrl.state(), State::Fault(_)), "{}", ctrl.state());
    }
    (ctrl, bank, t)
}

fn tick(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");
    for profile in [Profile::Step, Profile::Step5] {
        let (ctrl, mut bank, t) = running(profile, 12_500_000);
        bank.now_us = t;
        let readings: BankReadings = bank.read().expect("mock readings");
        // each iteration ticks a fresh copy of the same controller: the same tick every time
        g.bench_function(format!("running-{profile}"), |b| {
            b.iter_batched_ref(
                || ctrl.clone(),
                |ctrl| ctrl.tick(black_box(t), Ok(black_box(&readings))),
                BatchSize::SmallInput,
            )
        });
    }

    // homing from mid stroke: a STEP ramp of every bar
    let mut ctrl =
        Controller::new(ControllerConfig::default(), TimetableGait::paper()).expect("paper");
    let mut bank = MockBank::default();
    bank.command(&BankCommand {
        target_length_m: [0.22; 6],
    })
    .expect("in stroke");
    ctrl.handle(0, OperatorCommand::Start)
        .expect("Start from Idle");
    let first = bank.read().expect("mock readings");
    ctrl.tick(0, Ok(&first));
    bank.now_us = 1_000_000;
    let r = bank.read().expect("mock readings");
    g.bench_function("homing", |b| {
        b.iter_batched_ref(
            || ctrl.clone(),
            |ctrl| ctrl.tick(black_box(1_000_000), Ok(&r)),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn state_machine(c: &mut Criterion) {
    let (ctrl, _, t) = running(Profile::Step, 1_000_000);
    c.bench_function("handle/pause", |b| {
        b.iter_batched_ref(
            || ctrl.clone(),
            |ctrl| ctrl.handle(black_box(t), OperatorCommand::Pause),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, profiles, timetable, tick, state_machine);
criterion_main!(benches);
