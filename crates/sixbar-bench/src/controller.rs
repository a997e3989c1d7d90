//! Controller cost: CPU time of one `tick` of the gait controller (six bars, Table 4, STEP and
//! STEP5), of the homing ramp and operator commands of the state machine, and of
//! the STEP (eq. 24) and STEP5 profiles themselves.
//!
//! Ticks are timed one by one with the monotonic clock (`Instant`), so each sample includes
//! one clock read pair; that overhead is measured and reported as `timer-overhead`. The
//! profiles and operator commands are too short to time singly and are timed in batches; their
//! samples are batch means.

use crate::stats::{Entry, Kind, latency_histogram, record};
use hdrhistogram::Histogram;
use sixbar_control::{
    Controller, ControllerConfig, OperatorCommand, Profile, Schedule, State, TimetableGait, drive,
    step, step5,
};
use sixbar_hal::ActuatorBank;
use sixbar_hal::mock::MockBank;
use std::hint::black_box;
use std::time::Instant;

/// How much to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControllerBench {
    /// Timed ticks while `Running` per profile (at most one pass of Table 4, 60 000 at 1 kHz).
    pub running_ticks: u64,
    /// Batches for the batch-timed operations.
    pub batches: u64,
    /// Operations per batch.
    pub batch_len: u32,
}

impl ControllerBench {
    /// A full measurement: the whole 60 s gait per profile, 20 000 batches of 256.
    pub const FULL: Self = Self {
        running_ticks: 60_000,
        batches: 20_000,
        batch_len: 256,
    };
    /// A smoke run.
    pub const QUICK: Self = Self {
        running_ticks: 5_000,
        batches: 2_000,
        batch_len: 64,
    };
}

/// Control period of the measured runs (the paper's 1 kHz).
const PERIOD_US: u64 = 1_000;

/// Why a controller measurement could not run (a configuration the controller refused, or an
/// unexpected state; neither happens with the paper's settings).
#[derive(Debug, thiserror::Error)]
pub enum ControllerBenchError {
    /// `Controller::new` refused the configuration.
    #[error("controller configuration refused: {0}")]
    Config(sixbar_control::ConfigError),
    /// An operator command was refused.
    #[error("operator command refused: {0}")]
    Refused(sixbar_control::Refusal),
    /// The controller faulted or did not reach the expected state.
    #[error("controller in an unexpected state: {0}")]
    State(State),
}

fn elapsed_ns(t0: Instant) -> u64 {
    t0.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64
}

/// Cost of two back-to-back clock reads (what every singly timed sample carries).
fn timer_overhead(samples: u64) -> Histogram<u64> {
    let mut h = latency_histogram();
    for _ in 0..samples {
        let t0 = Instant::now();
        record(&mut h, elapsed_ns(black_box(t0)));
    }
    h
}

/// Per-state tick histograms of one controller run.
struct TickCosts {
    homing: Histogram<u64>,
    running: Histogram<u64>,
    drive: Histogram<u64>,
}

/// Runs the controller on the mock bank through homing (from mid stroke) and `running_ticks`
/// gait ticks, timing every `tick`; afterwards times `drive` (read, tick, command on the mock)
/// for as many gait ticks.
fn tick_costs(profile: Profile, running_ticks: u64) -> Result<TickCosts, ControllerBenchError> {
    let config = ControllerConfig {
        control_period_us: PERIOD_US,
        ..ControllerConfig::default()
    };
    let gait = TimetableGait::new(Schedule::paper_table4(), profile);
    let mut ctrl = Controller::new(config, gait).map_err(ControllerBenchError::Config)?;
    let mut bank = MockBank::default();
    // start at mid stroke so that homing has a real ramp to run
    let mid = sixbar_hal::BankCommand {
        target_length_m: [0.22; sixbar_hal::BAR_COUNT],
    };
    bank.command(&mid)
        .map_err(|_| ControllerBenchError::State(ctrl.state()))?;
    let mut costs = TickCosts {
        homing: latency_histogram(),
        running: latency_histogram(),
        drive: latency_histogram(),
    };
    let mut t = 0u64;
    ctrl.handle(t, OperatorCommand::Start)
        .map_err(ControllerBenchError::Refused)?;
    let mut running = 0u64;
    // homing takes ~3.8 s: bounded by the gait ticks plus 20 s
    let limit = running_ticks + 20_000_000 / PERIOD_US;
    for _ in 0..limit {
        bank.now_us = t;
        let r = bank
            .read()
            .map_err(|_| ControllerBenchError::State(ctrl.state()))?;
        let before = ctrl.state();
        let t0 = Instant::now();
        let out = ctrl.tick(t, Ok(black_box(&r)));
        let ns = elapsed_ns(t0);
        if out.command_valid {
            bank.command(&out.command)
                .map_err(|_| ControllerBenchError::State(out.state))?;
        }
        match (before, out.state) {
            (_, State::Fault(_)) => return Err(ControllerBenchError::State(out.state)),
            (State::Homing, _) => record(&mut costs.homing, ns),
            (State::Running { .. }, _) => {
                record(&mut costs.running, ns);
                running += 1;
            }
            _ => {}
        }
        t += PERIOD_US;
        // homing flows into the gait; stop when enough was timed or the gait (60 000 ticks) ended
        if running >= running_ticks || (running > 0 && !matches!(out.state, State::Running { .. }))
        {
            break;
        }
    }
    if costs.running.is_empty() || costs.homing.is_empty() {
        return Err(ControllerBenchError::State(ctrl.state()));
    }

    // the imperative shell: read + tick + command on the mock, as the firmware loop runs it
    let mut ctrl = Controller::new(config, gait).map_err(ControllerBenchError::Config)?;
    let mut bank = MockBank::default();
    ctrl.handle(0, OperatorCommand::Start)
        .map_err(ControllerBenchError::Refused)?;
    let mut t = 0u64;
    let mut timed = 0u64;
    while timed < running_ticks {
        bank.now_us = t;
        let was_running = matches!(ctrl.state(), State::Running { .. });
        let t0 = Instant::now();
        let out = drive(&mut ctrl, black_box(&mut bank), t);
        let ns = elapsed_ns(t0);
        if was_running {
            record(&mut costs.drive, ns);
            timed += 1;
        }
        t += PERIOD_US;
        match out.state {
            State::Ready => ctrl
                .handle(t, OperatorCommand::Start)
                .map_err(ControllerBenchError::Refused)?,
            State::Fault(_) => return Err(ControllerBenchError::State(out.state)),
            _ => {}
        }
    }
    Ok(costs)
}

/// Batch mean of `op` in nanoseconds per call, `batches` times.
fn batched(batches: u64, batch_len: u32, mut op: impl FnMut(u32)) -> Histogram<u64> {
    let mut h = latency_histogram();
    for _ in 0..batches {
        let t0 = Instant::now();
        for i in 0..batch_len {
            op(i);
        }
        record(&mut h, elapsed_ns(t0) / u64::from(batch_len.max(1)));
    }
    h
}

/// The cost of one `handle` call (Pause and Resume alternately) while `Running`.
fn handle_cost(bench: &ControllerBench) -> Result<Histogram<u64>, ControllerBenchError> {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper())
        .map_err(ControllerBenchError::Config)?;
    let mut bank = MockBank::default();
    ctrl.handle(0, OperatorCommand::Start)
        .map_err(ControllerBenchError::Refused)?;
    let mut t = 0;
    // homing ends in Running
    while !matches!(ctrl.state(), State::Running { .. }) {
        drive(&mut ctrl, &mut bank, t);
        t += PERIOD_US;
        if t > 10_000_000 {
            return Err(ControllerBenchError::State(ctrl.state()));
        }
    }
    let mut refused = None;
    let h = batched(bench.batches, bench.batch_len, |i| {
        let cmd = if i % 2 == 0 {
            OperatorCommand::Pause
        } else {
            OperatorCommand::Resume
        };
        if let Err(r) = ctrl.handle(black_box(t), black_box(cmd)) {
            refused = Some(r);
        }
    });
    // an odd batch length leaves it paused: every call must have been accepted either way
    match refused {
        Some(r) => Err(ControllerBenchError::Refused(r)),
        None => Ok(h),
    }
}

/// Measures every controller figure. Entry names: `controller-tick-step`,
/// `controller-tick-step5` (a tick while `Running` Table 4), `controller-tick-homing` (the
/// STEP ramp of the state machine), `controller-drive-mock`
/// (read + tick + command on the mock bank), `controller-handle` (one operator command),
/// `step-eval`, `step5-eval` (one profile evaluation), `timer-overhead`.
pub fn measure(bench: &ControllerBench) -> Result<Vec<Entry>, ControllerBenchError> {
    let mut out = Vec::new();
    let step_costs = tick_costs(Profile::Step, bench.running_ticks)?;
    let step5_costs = tick_costs(Profile::Step5, bench.running_ticks)?;
    out.push(Entry::from_histogram(
        "controller-tick-step",
        Kind::Controller,
        &step_costs.running,
    ));
    out.push(Entry::from_histogram(
        "controller-tick-step5",
        Kind::Controller,
        &step5_costs.running,
    ));
    out.push(Entry::from_histogram(
        "controller-tick-homing",
        Kind::Controller,
        &step_costs.homing,
    ));
    out.push(Entry::from_histogram(
        "controller-drive-mock",
        Kind::Controller,
        &step_costs.drive,
    ));
    out.push(Entry::from_histogram(
        "controller-handle",
        Kind::Controller,
        &handle_cost(bench)?,
    ));

    // STEP over one 5 s window, from h0 = 0.18 m to h1 = 0.26 m (Table 3 stroke), at
    // microsecond-spaced points spread over the window
    let window_us = 5_000_000.0;
    let x = |i: u32| f64::from(i.wrapping_mul(7_919) % 5_000_000);
    let mut sink = 0.0;
    let step_h = batched(bench.batches, bench.batch_len, |i| {
        sink += step(black_box(x(i)), 0.0, 0.18, window_us, 0.26).unwrap_or(0.0);
    });
    let step5_h = batched(bench.batches, bench.batch_len, |i| {
        sink += step5(black_box(x(i)), 0.0, 0.18, window_us, 0.26).unwrap_or(0.0);
    });
    black_box(sink);
    out.push(Entry::from_histogram(
        "step-eval",
        Kind::Controller,
        &step_h,
    ));
    out.push(Entry::from_histogram(
        "step5-eval",
        Kind::Controller,
        &step5_h,
    ));
    out.push(Entry::from_histogram(
        "timer-overhead",
        Kind::Overhead,
        &timer_overhead(bench.running_ticks),
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_controller_figure_is_measured() {
        let bench = ControllerBench {
            running_ticks: 300,
            batches: 50,
            batch_len: 16,
        };
        let entries = measure(&bench).unwrap();
        let names: Vec<_> = entries.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "controller-tick-step",
                "controller-tick-step5",
                "controller-tick-homing",
                "controller-drive-mock",
                "controller-handle",
                "step-eval",
                "step5-eval",
                "timer-overhead"
            ]
        );
        let get = |n: &str| entries.iter().find(|e| e.name == n).unwrap();
        assert_eq!(get("controller-tick-step").samples, 300);
        assert_eq!(get("controller-drive-mock").samples, 300);
        assert_eq!(get("step-eval").samples, 50);
        // homing from 0.22 m at the 16 mm/s ramp takes seconds, i.e. thousands of ticks
        assert!(
            get("controller-tick-homing").samples > 1_000,
            "{:?}",
            get("controller-tick-homing")
        );
        for e in &entries {
            assert!(e.p50_ns <= e.p99_ns && e.p99_ns <= e.max_ns, "{e:?}");
        }
    }
}
