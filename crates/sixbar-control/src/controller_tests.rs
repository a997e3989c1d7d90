//! State-machine tests: every transition, every refusal, every fault.

use crate::*;
use sixbar_hal::mock::MockBank;
use sixbar_hal::{
    ActuatorBank, ActuatorReading, BAR_COUNT, BankCommand, BankReadings, ErrorKind, ErrorType,
    LinearActuator, Status,
};
use std::vec::Vec;

const PERIOD: u64 = 1_000;
/// Two f32 ulps at 0.26 m: the rounding of a difference of two lengths near the stroke end.
const F32_SLACK: f32 = 3.0e-8;

/// Controller + ideal mock bank + a clock advancing one period per tick.
struct Rig<G: Gait = TimetableGait> {
    ctrl: Controller<G>,
    bank: MockBank,
    t: u64,
}

impl Rig {
    fn paper() -> Self {
        Rig::with(TimetableGait::paper())
    }
}

impl<G: Gait> Rig<G> {
    fn with(gait: G) -> Self {
        Self {
            ctrl: Controller::new(ControllerConfig::default(), gait).unwrap(),
            bank: MockBank::default(),
            t: 0,
        }
    }

    fn tick(&mut self) -> TickOutput {
        self.bank.now_us = self.t;
        let out = drive(&mut self.ctrl, &mut self.bank, self.t);
        self.t += PERIOD;
        out
    }

    fn ticks(&mut self, n: usize) -> Vec<TickOutput> {
        (0..n).map(|_| self.tick()).collect()
    }

    fn cmd(&mut self, c: OperatorCommand) -> Result<(), Refusal> {
        self.ctrl.handle(self.t, c)
    }

    /// Ticks until `pred` holds (at most `limit` ticks); returns the matching output.
    fn until(&mut self, limit: usize, pred: impl Fn(&TickOutput) -> bool) -> TickOutput {
        for _ in 0..limit {
            let o = self.tick();
            if pred(&o) {
                return o;
            }
        }
        panic!(
            "condition not reached within {limit} ticks, state {}",
            self.ctrl.state()
        );
    }

    fn kind(&self) -> StateKind {
        self.ctrl.state().kind()
    }

    fn set_lengths(&mut self, l: f32) {
        self.bank
            .command(&BankCommand {
                target_length_m: [l; BAR_COUNT],
            })
            .unwrap();
    }
}

fn readings(time_us: u64, lengths: [f32; BAR_COUNT]) -> BankReadings {
    let mut r = BankReadings {
        time_us,
        ..Default::default()
    };
    for (a, l) in r.actuators.iter_mut().zip(lengths) {
        *a = ActuatorReading {
            length_m: l,
            force_n: 0.0,
            status: Status(Status::HOMED),
        };
    }
    r
}

/// A controller already `Running` on the paper gait (homed at t = 0, one tick done).
fn running() -> Rig {
    let mut rig = Rig::paper();
    rig.cmd(OperatorCommand::Start).unwrap();
    let o = rig.tick();
    assert_eq!(
        o.state,
        State::Running {
            window: 0,
            time_in_window_us: 0
        }
    );
    rig
}

/// Brings a rig into the state `kind` (Fault: by emergency stop).
fn in_state(kind: StateKind) -> Rig {
    use OperatorCommand::*;
    let mut rig = Rig::paper();
    match kind {
        StateKind::Idle => {
            rig.tick();
        }
        StateKind::Homing => {
            rig.set_lengths(0.2);
            rig.tick();
            rig.cmd(Start).unwrap();
            rig.tick();
        }
        StateKind::Ready => {
            rig.cmd(Start).unwrap();
            rig.tick();
            rig.cmd(Stop).unwrap();
            rig.until(10, |o| o.state == State::Ready);
        }
        StateKind::Running => rig = running(),
        StateKind::Paused => {
            rig = running();
            rig.cmd(Pause).unwrap();
        }
        StateKind::Stopping => {
            rig = running();
            rig.ticks(100);
            rig.cmd(Stop).unwrap();
            rig.tick();
        }
        StateKind::Fault => {
            rig.tick();
            rig.cmd(EmergencyStop).unwrap();
        }
    }
    assert_eq!(rig.kind(), kind);
    rig
}

const KINDS: [StateKind; 7] = [
    StateKind::Idle,
    StateKind::Homing,
    StateKind::Ready,
    StateKind::Running,
    StateKind::Paused,
    StateKind::Stopping,
    StateKind::Fault,
];

#[test]
fn transition_table_is_complete() {
    use OperatorCommand::*;
    use RefusalReason as R;
    use StateKind as S;
    // (state, command) -> Ok(next state) or Err(reason); every pair of the table in docs/control.md.
    let table: [(S, OperatorCommand, Result<S, R>); 42] = [
        (S::Idle, Start, Ok(S::Homing)),
        (S::Idle, Pause, Err(R::NotRunning)),
        (S::Idle, Resume, Err(R::NotPaused)),
        (S::Idle, Stop, Err(R::NotMoving)),
        (S::Idle, EmergencyStop, Ok(S::Fault)),
        (S::Idle, Reset, Err(R::NotFaulted)),
        (S::Homing, Start, Err(R::AlreadyStarted)),
        (S::Homing, Pause, Err(R::NotRunning)),
        (S::Homing, Resume, Err(R::NotPaused)),
        (S::Homing, Stop, Ok(S::Stopping)),
        (S::Homing, EmergencyStop, Ok(S::Fault)),
        (S::Homing, Reset, Err(R::NotFaulted)),
        (S::Ready, Start, Ok(S::Running)),
        (S::Ready, Pause, Err(R::NotRunning)),
        (S::Ready, Resume, Err(R::NotPaused)),
        (S::Ready, Stop, Err(R::NotMoving)),
        (S::Ready, EmergencyStop, Ok(S::Fault)),
        (S::Ready, Reset, Err(R::NotFaulted)),
        (S::Running, Start, Err(R::AlreadyStarted)),
        (S::Running, Pause, Ok(S::Paused)),
        (S::Running, Resume, Err(R::NotPaused)),
        (S::Running, Stop, Ok(S::Stopping)),
        (S::Running, EmergencyStop, Ok(S::Fault)),
        (S::Running, Reset, Err(R::NotFaulted)),
        (S::Paused, Start, Err(R::Paused)),
        (S::Paused, Pause, Err(R::AlreadyPaused)),
        (S::Paused, Resume, Ok(S::Running)),
        (S::Paused, Stop, Ok(S::Stopping)),
        (S::Paused, EmergencyStop, Ok(S::Fault)),
        (S::Paused, Reset, Err(R::NotFaulted)),
        (S::Stopping, Start, Err(R::Stopping)),
        (S::Stopping, Pause, Err(R::Stopping)),
        (S::Stopping, Resume, Err(R::NotPaused)),
        (S::Stopping, Stop, Err(R::Stopping)),
        (S::Stopping, EmergencyStop, Ok(S::Fault)),
        (S::Stopping, Reset, Err(R::NotFaulted)),
        (S::Fault, Start, Err(R::Faulted)),
        (S::Fault, Pause, Err(R::Faulted)),
        (S::Fault, Resume, Err(R::Faulted)),
        (S::Fault, Stop, Err(R::Faulted)),
        (S::Fault, EmergencyStop, Ok(S::Fault)),
        (S::Fault, Reset, Ok(S::Idle)),
    ];
    for k in KINDS {
        for c in OperatorCommand::ALL {
            assert!(
                table.iter().any(|(s, cc, _)| *s == k && *cc == c),
                "missing {k} {c}"
            );
        }
    }
    for (from, c, expect) in table {
        let mut rig = in_state(from);
        let before = rig.ctrl.state();
        let got = rig.cmd(c);
        match expect {
            Ok(next) => {
                assert_eq!(got, Ok(()), "{from} {c}");
                assert_eq!(rig.kind(), next, "{from} {c}");
            }
            Err(reason) => {
                assert_eq!(
                    got,
                    Err(Refusal {
                        command: c,
                        state: from,
                        reason
                    }),
                    "{from} {c}"
                );
                assert_eq!(
                    rig.ctrl.state(),
                    before,
                    "a refused command changes nothing"
                );
            }
        }
    }
}

#[test]
fn idle_follows_measured_lengths_without_moving_them() {
    let mut rig = Rig::paper();
    rig.set_lengths(0.2);
    let o = rig.tick();
    assert_eq!(
        (o.state, o.command_valid, o.gait_time_us),
        (State::Idle, true, None)
    );
    assert_eq!(o.command.target_length_m, [0.2; BAR_COUNT]);
    // a little outside the stroke (within READING_STROKE_MARGIN_M): clamped, flagged neither
    // as moved by the gait nor sent beyond the limits
    rig.bank.actuators[2].max_length_m = 0.3;
    rig.bank.actuators[2].set_target_length_m(0.265).unwrap();
    let o = rig.tick();
    assert_eq!(o.command.target_length_m[2], 0.26);
    assert_eq!(o.state, State::Idle);
    // further out: no bar can be there, the reading is wrong
    rig.bank.actuators[2].set_target_length_m(0.29).unwrap();
    let o = rig.tick();
    assert!(
        matches!(
            o.state,
            State::Fault(FaultReason::ImplausibleReading { bar: 2, .. })
        ),
        "{:?}",
        o.state
    );
}

#[test]
fn without_any_reading_the_command_is_not_valid_and_not_sent() {
    let mut rig = Rig::paper();
    rig.bank.actuators[0].inject_fault(Some(ErrorKind::Timeout));
    let o = rig.tick();
    assert!(!o.command_valid);
    assert_eq!(
        rig.bank.commands, 0,
        "drive() sends nothing while lengths are unknown"
    );
    assert_eq!(o.state, State::Idle);
}

#[test]
fn homing_ramps_to_the_retracted_length_then_runs() {
    let mut rig = Rig::paper();
    rig.set_lengths(0.2);
    rig.tick();
    rig.cmd(OperatorCommand::Start).unwrap();
    let mut prev = 0.2f32;
    let mut homing_ticks = 0;
    let o = loop {
        let o = rig.tick();
        if o.state != State::Homing {
            break o;
        }
        homing_ticks += 1;
        let l = o.command.target_length_m[0];
        assert!(l <= prev && l >= 0.18, "monotone towards 0.18");
        assert!(
            prev - l <= 0.016e-3 + F32_SLACK,
            "at most the ramp rate: {}",
            prev - l
        );
        assert_eq!(o.rate_limited, 0);
        prev = l;
    };
    // 1.5 x 20 mm / 16 mm/s = 1.875 s, plus the tick that confirms the retracted reading.
    assert!((1_875..=1_877).contains(&homing_ticks), "{homing_ticks}");
    assert_eq!(
        o.state,
        State::Running {
            window: 0,
            time_in_window_us: 0
        }
    );
    assert_eq!(o.gait_time_us, Some(0));
    assert_eq!(o.command.target_length_m, [0.18; BAR_COUNT]);
}

/// A bank whose bars do not move: reads fixed lengths, accepts every command.
struct Stuck {
    r: BankReadings,
    refuse: Option<ErrorKind>,
}
impl ErrorType for Stuck {
    type Error = ErrorKind;
}
impl ActuatorBank for Stuck {
    fn read(&mut self) -> Result<BankReadings, ErrorKind> {
        self.r.time_us += 1;
        Ok(self.r)
    }
    fn command(&mut self, _: &BankCommand) -> Result<(), ErrorKind> {
        self.refuse.map_or(Ok(()), Err)
    }
}

#[test]
fn homing_times_out_when_the_bars_do_not_retract() {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    let mut bank = Stuck {
        r: readings(0, [0.1825; BAR_COUNT]),
        refuse: None,
    };
    let mut t = 0;
    drive(&mut ctrl, &mut bank, t);
    ctrl.handle(t, OperatorCommand::Start).unwrap();
    let ramp_us = 235_000; // 1.5 x 2.5 mm / 16 mm/s = 234.4 ms, rounded up to the tick
    while ctrl.state() == State::Homing {
        t += PERIOD;
        drive(&mut ctrl, &mut bank, t);
        assert!(t < 10_000_000);
    }
    assert_eq!(ctrl.state(), State::Fault(FaultReason::HomingTimeout));
    let settle = ControllerConfig::default().settle_timeout_us;
    assert!(
        t > ramp_us + settle - 2 * PERIOD && t <= ramp_us + settle + 2 * PERIOD,
        "{t}"
    );
}

#[test]
fn stopping_times_out_when_the_bars_do_not_retract() {
    // generous tracking limit, so that the stop timeout (not the tracking check) must catch it
    let cfg = ControllerConfig {
        tracking_error_limit_m: 0.1,
        ..Default::default()
    };
    let mut ctrl = Controller::new(cfg, TimetableGait::paper()).unwrap();
    let mut bank = Stuck {
        r: readings(0, [0.18; BAR_COUNT]),
        refuse: None,
    };
    ctrl.handle(0, OperatorCommand::Start).unwrap();
    drive(&mut ctrl, &mut bank, 0);
    bank.r = readings(bank.r.time_us, [0.2; BAR_COUNT]); // the bars freeze at 0.2 m
    let mut t = 0;
    for _ in 0..2_500 {
        t += PERIOD;
        drive(&mut ctrl, &mut bank, t);
    }
    assert!(matches!(ctrl.state(), State::Running { .. }));
    ctrl.handle(t, OperatorCommand::Stop).unwrap();
    let stop_at = t;
    while ctrl.state() == State::Stopping {
        t += PERIOD;
        drive(&mut ctrl, &mut bank, t);
        assert!(t < 100_000_000);
    }
    assert_eq!(ctrl.state(), State::Fault(FaultReason::StopTimeout));
    // ramp from 0.22 m: 1.5 x 40 mm / 16 mm/s = 3.75 s, then the 2 s settle timeout
    let waited = t - stop_at;
    assert!((5_750_000..=5_753_000).contains(&waited), "{waited}");
}

#[test]
fn pause_holds_and_resume_continues_bit_for_bit() {
    let mut reference = running();
    let mut rig = running();
    let straight: Vec<TickOutput> = reference.ticks(5_000);
    let before: Vec<TickOutput> = rig.ticks(2_500);
    assert_eq!(before[..], straight[..2_500]);
    rig.cmd(OperatorCommand::Pause).unwrap();
    let held = before.last().unwrap().command;
    assert_eq!(
        rig.ctrl.state(),
        State::Paused {
            window: 0,
            time_in_window_us: 2_500_000
        }
    );
    for o in rig.ticks(1_000) {
        assert_eq!(o.command, held, "paused: hold");
        assert_eq!(
            o.gait_time_us,
            Some(2_500_000),
            "paused: the gait clock stands still"
        );
        assert!(matches!(o.state, State::Paused { .. }));
    }
    rig.cmd(OperatorCommand::Resume).unwrap();
    let first = rig.tick();
    assert_eq!(first.command, held, "resume re-issues the paused position");
    assert_eq!(first.gait_time_us, Some(2_500_000));
    let after = rig.ticks(2_500);
    assert_eq!(after.len(), straight[2_500..].len());
    for (i, (a, b)) in after.iter().zip(&straight[2_500..]).enumerate() {
        assert_eq!(
            a, b,
            "tick {i} after resume: the gait continues exactly where it paused"
        );
    }
}

#[test]
fn stop_retracts_smoothly_and_ends_ready_then_start_runs_again() {
    let mut rig = running();
    let outs = rig.ticks(5_000); // end of window 1: L1 and L6 at 0.26
    assert_eq!(outs.last().unwrap().command.target_length_m[0], 0.26);
    rig.cmd(OperatorCommand::Stop).unwrap();
    let mut prev = 0.26f32;
    let mut n = 0;
    let ready = loop {
        let o = rig.tick();
        if o.state != State::Stopping {
            break o;
        }
        let l = o.command.target_length_m[0];
        assert!(
            l <= prev && prev - l <= 0.016e-3 + F32_SLACK,
            "smooth retract at <= 16 mm/s: {}",
            prev - l
        );
        assert_eq!(o.command.target_length_m[1], 0.18);
        prev = l;
        n += 1;
    };
    assert_eq!(ready.state, State::Ready);
    assert_eq!(ready.command.target_length_m, [0.18; BAR_COUNT]);
    assert!(
        (7_499..=7_502).contains(&n),
        "1.5 x 80 mm / 16 mm/s = 7.5 s, got {n} ticks"
    );
    // Ready holds; Start runs the gait from its beginning without homing again.
    assert!(rig.ticks(10).iter().all(|o| o.state == State::Ready));
    rig.cmd(OperatorCommand::Start).unwrap();
    let o = rig.tick();
    assert_eq!(
        (o.state, o.gait_time_us),
        (
            State::Running {
                window: 0,
                time_in_window_us: 0
            },
            Some(0)
        )
    );
    assert_eq!(rig.tick().gait_time_us, Some(PERIOD));
}

#[test]
fn stop_while_homing_or_paused_ends_ready() {
    let mut rig = in_state(StateKind::Homing);
    rig.cmd(OperatorCommand::Stop).unwrap();
    let o = rig.until(3_000, |o| o.state != State::Stopping);
    assert_eq!(o.state, State::Ready, "no gait after a stop during homing");
    assert_eq!(rig.bank.read().unwrap().lengths_m(), [0.18; BAR_COUNT]);

    let mut rig = running();
    rig.ticks(1_000);
    rig.cmd(OperatorCommand::Pause).unwrap();
    rig.ticks(10);
    rig.cmd(OperatorCommand::Stop).unwrap();
    let o = rig.until(10_000, |o| o.state != State::Stopping);
    assert_eq!(o.state, State::Ready);
}

#[test]
fn gait_end_stops_and_reports_ready() {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    let mut bank = MockBank::default();
    let mut times = Vec::new();
    let report = run_on_mock(&mut ctrl, &mut bank, PERIOD, 70_000, |t, _| times.push(t)).unwrap();
    assert_eq!(
        report.digest.count(),
        60_001,
        "t = 0 .. 60 s inclusive at 1 kHz"
    );
    assert_eq!(times.first(), Some(&0));
    assert_eq!(times.last(), Some(&60_000_000));
    assert!(times.windows(2).all(|w| w[1] - w[0] == PERIOD));
    assert_eq!(
        report.ticks, 60_002,
        "one more tick confirms the retraction"
    );
    assert_eq!(
        (report.rate_limited_ticks, report.stroke_limited_ticks),
        (0, 0)
    );
    assert_eq!(report.state, State::Ready);
    assert_eq!(ctrl.state(), State::Ready);
}

#[test]
fn window_and_time_in_window_follow_the_gait_clock() {
    let mut rig = running();
    let o = rig.until(20_000, |o| o.gait_time_us == Some(12_345_000));
    assert_eq!(
        o.state,
        State::Running {
            window: 2,
            time_in_window_us: 2_345_000
        }
    );
}

#[test]
fn emergency_stop_holds_the_last_lengths_until_reset() {
    let mut rig = running();
    let last = rig.ticks(1_234).last().unwrap().command;
    rig.cmd(OperatorCommand::EmergencyStop).unwrap();
    for o in rig.ticks(100) {
        assert_eq!(o.state, State::Fault(FaultReason::EmergencyStop));
        assert_eq!(o.command, last);
        assert_eq!(o.gait_time_us, None);
    }
    // a second e-stop is accepted and keeps the first reason
    assert_eq!(rig.cmd(OperatorCommand::EmergencyStop), Ok(()));
    assert_eq!(rig.ctrl.state(), State::Fault(FaultReason::EmergencyStop));
    rig.cmd(OperatorCommand::Reset).unwrap();
    assert_eq!(rig.tick().state, State::Idle);
    // after a reset the controller homes again before running
    rig.cmd(OperatorCommand::Start).unwrap();
    assert_eq!(rig.tick().state, State::Homing);
    let o = rig.until(5_000, |o| o.state.kind() == StateKind::Running);
    assert_eq!(o.gait_time_us, Some(0));
}

/// Runs the paper gait for 2.5 s on crafted readings that follow the commands, then feeds
/// `bad` once and returns the fault.
fn fault_from(bad: Result<BankReadings, ErrorKind>) -> (State, [f32; BAR_COUNT], TickOutput) {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    ctrl.handle(0, OperatorCommand::Start).unwrap();
    let mut cmd = [0.18; BAR_COUNT];
    for i in 0..2_500u64 {
        let o = ctrl.tick(i * PERIOD, Ok(&readings(i * PERIOD, cmd)));
        cmd = o.command.target_length_m;
    }
    let t = 2_500 * PERIOD;
    let o = ctrl.tick(t, bad.as_ref().map_err(|k| *k));
    (ctrl.state(), cmd, o)
}

#[test]
fn actuator_faults_from_status_bits_and_read_errors() {
    let t = 2_500 * PERIOD;
    let mut r = readings(t, [0.22, 0.18, 0.18, 0.18, 0.18, 0.22]);
    r.actuators[4].status = Status(Status::HOMED | Status::FAULT | Status::OVER_FORCE);
    let (s, held, o) = fault_from(Ok(r));
    assert_eq!(
        s,
        State::Fault(FaultReason::Actuator {
            bar: Some(4),
            kind: ErrorKind::OverForce
        })
    );
    assert_eq!(
        o.command.target_length_m, held,
        "hold the last safe lengths"
    );

    for kind in [
        ErrorKind::EndStop,
        ErrorKind::OverForce,
        ErrorKind::NotHomed,
        ErrorKind::Other,
        ErrorKind::InvalidCommand,
    ] {
        let (s, held, o) = fault_from(Err(kind));
        assert_eq!(s, State::Fault(FaultReason::Actuator { bar: None, kind }));
        assert_eq!(o.command.target_length_m, held);
    }
    // transient errors are not faults by themselves
    for kind in [ErrorKind::Timeout, ErrorKind::Communication] {
        let (s, _, o) = fault_from(Err(kind));
        assert!(matches!(s, State::Running { .. }), "{kind}");
        assert!(!o.fresh_readings);
    }
}

#[test]
fn non_finite_readings_fault() {
    let t = 2_500 * PERIOD;
    let base = readings(t, [0.22, 0.18, 0.18, 0.18, 0.18, 0.22]);
    type Corrupt = fn(&mut BankReadings);
    let cases: [(Corrupt, Channel); 5] = [
        (|r| r.actuators[1].length_m = f32::NAN, Channel::Length(1)),
        (
            |r| r.actuators[5].length_m = f32::INFINITY,
            Channel::Length(5),
        ),
        (
            |r| r.actuators[3].force_n = f32::NEG_INFINITY,
            Channel::Force(3),
        ),
        (|r| r.imu.orientation_wxyz[2] = f32::NAN, Channel::Imu),
        (
            |r| r.imu.specific_force_m_s2[0] = f32::INFINITY,
            Channel::Imu,
        ),
    ];
    for (corrupt, ch) in cases {
        let mut r = base;
        corrupt(&mut r);
        let (s, held, o) = fault_from(Ok(r));
        assert_eq!(s, State::Fault(FaultReason::NonFiniteReading(ch)));
        assert_eq!(o.command.target_length_m, held);
        assert!(o.command.target_length_m.iter().all(|l| l.is_finite()));
    }
}

#[test]
fn lengths_far_outside_the_stroke_fault_in_every_state() {
    // Idle: nothing is commanded yet, so no tracking error would ever show a broken encoder
    for bad in [-1.0, 0.0, 0.169, 0.271, 0.5, 1e30] {
        let mut ctrl =
            Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
        let mut lengths = [0.18; BAR_COUNT];
        lengths[3] = bad;
        let o = ctrl.tick(0, Ok(&readings(0, lengths)));
        assert_eq!(
            o.state,
            State::Fault(FaultReason::ImplausibleReading {
                bar: 3,
                length_m: bad
            }),
            "{bad} m"
        );
        assert!(!o.fresh_readings);
        // nothing known to hold: nothing is sent
        assert!(!o.command_valid, "{bad} m");
        assert!(std::format!("{}", o.state).contains("implausible length of L4"));
    }
    // within the margin (a stop a little beyond the nominal stroke, f32 rounding): taken
    for fine in [0.171, 0.18, 0.26, 0.269] {
        let mut ctrl =
            Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
        let o = ctrl.tick(0, Ok(&readings(0, [fine; BAR_COUNT])));
        assert_eq!(o.state, State::Idle, "{fine} m");
    }
    // while running
    let t = 2_500 * PERIOD;
    let (s, held, o) = fault_from(Ok(readings(t, [0.22, 0.18, 0.18, 0.18, 0.18, 2.2])));
    assert_eq!(
        s,
        State::Fault(FaultReason::ImplausibleReading {
            bar: 5,
            length_m: 2.2
        })
    );
    assert_eq!(o.command.target_length_m, held);
}

#[test]
fn tracking_error_beyond_the_limit_faults() {
    let t = 2_500 * PERIOD;
    let (s, _, _) = fault_from(Ok(readings(t, [0.2200, 0.18, 0.18, 0.18, 0.18, 0.22])));
    assert!(matches!(s, State::Running { .. }), "within the limit: {s}");
    let (s, held, o) = fault_from(Ok(readings(t, [0.22, 0.18, 0.18, 0.18, 0.18, 0.2401])));
    let State::Fault(FaultReason::TrackingError { bar, error_m }) = s else {
        panic!("{s}")
    };
    assert_eq!(bar, 5);
    assert!((error_m - (0.2401 - held[5])).abs() < 1e-6, "{error_m}");
    assert_eq!(o.command.target_length_m, held);
}

#[test]
fn sensor_timeout_after_stale_or_missing_readings() {
    let timeout = ControllerConfig::default().sensor_timeout_us;
    for stale_same_timestamp in [false, true] {
        let mut ctrl =
            Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
        ctrl.handle(0, OperatorCommand::Start).unwrap();
        let r = readings(0, [0.18; BAR_COUNT]);
        assert!(ctrl.tick(0, Ok(&r)).fresh_readings);
        let mut t = 0;
        let faulted_at = loop {
            t += PERIOD;
            let o = if stale_same_timestamp {
                ctrl.tick(t, Ok(&r))
            } else {
                ctrl.tick(t, Err(ErrorKind::Timeout))
            };
            assert!(!o.fresh_readings);
            if let State::Fault(reason) = o.state {
                assert_eq!(reason, FaultReason::SensorTimeout { silent_us: t });
                break t;
            }
            assert!(t < 10 * timeout);
        };
        assert_eq!(
            faulted_at,
            timeout + PERIOD,
            "first tick with more than {timeout} us of silence"
        );
    }
    // also in Idle, from the first tick on, when nothing ever arrives
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    let mut t = 5_000_000;
    while ctrl.tick(t, Err(ErrorKind::Communication)).state == State::Idle {
        t += PERIOD;
    }
    assert_eq!(
        ctrl.state(),
        State::Fault(FaultReason::SensorTimeout {
            silent_us: timeout + PERIOD
        })
    );
}

/// One damaged reading stamped at the end of the clock would make every later reading look
/// stale (a sensor timeout that no reset clears). It faults at once with its own reason, is not
/// taken, and `Reset` takes the readings' clock afresh.
#[test]
fn a_reading_from_the_future_faults_and_reset_recovers() {
    let cfg = ControllerConfig::default();
    let mut ctrl = Controller::new(cfg, TimetableGait::paper()).unwrap();
    let l = [0.18; BAR_COUNT];
    let mut t = 0;
    for _ in 0..10 {
        assert!(ctrl.tick(t, Ok(&readings(t, l))).fresh_readings);
        t += PERIOD;
    }
    // a clock that runs ahead by up to the sensor timeout plus the lead is plausible ...
    let limit = (t - PERIOD) + PERIOD + cfg.sensor_timeout_us + READING_CLOCK_LEAD_US;
    assert!(ctrl.clone().tick(t, Ok(&readings(limit, l))).fresh_readings);
    // ... one microsecond more is not
    let o = ctrl.tick(t, Ok(&readings(limit + 1, l)));
    assert!(!o.fresh_readings);
    assert_eq!(
        o.state,
        State::Fault(FaultReason::ReadingClockAhead {
            reading_us: limit + 1,
            limit_us: limit
        })
    );
    assert_eq!(
        ctrl.last_readings().unwrap().time_us,
        t - PERIOD,
        "not taken"
    );
    let far = ctrl.tick(t + PERIOD, Ok(&readings(u64::MAX, l)));
    assert!(!far.fresh_readings);
    assert!(std::format!("{}", far.state).contains("ahead of the controller's clock"));
    // good readings go on (fresh, the fault latched); after Reset they run the robot again
    t += 2 * PERIOD;
    assert!(ctrl.tick(t, Ok(&readings(t, l))).fresh_readings);
    ctrl.handle(t, OperatorCommand::Reset).unwrap();
    // even a reading clock that restarted lower is taken after the reset
    let t_plant = 5;
    let o = ctrl.tick(t + PERIOD, Ok(&readings(t_plant, l)));
    assert!(o.fresh_readings);
    assert_eq!(o.state, State::Idle);
    ctrl.handle(t + PERIOD, OperatorCommand::Start).unwrap();
    let mut now = t + PERIOD;
    for k in 1..=3 * cfg.sensor_timeout_us / PERIOD {
        now += PERIOD;
        let o = ctrl.tick(
            now,
            Ok(&readings(t_plant + k * PERIOD, ctrl.last_command_m())),
        );
        assert!(o.fresh_readings);
        assert!(!matches!(o.state, State::Fault(_)), "{}", o.state);
    }
}

#[test]
fn clock_going_backwards_faults() {
    let mut rig = running();
    rig.ticks(10);
    let last = rig.t - PERIOD;
    let o = rig
        .ctrl
        .tick(last - 1, Ok(&readings(last + 1, rig.ctrl.last_command_m())));
    assert_eq!(
        o.state,
        State::Fault(FaultReason::ClockWentBackwards {
            last_us: last,
            now_us: last - 1
        })
    );
}

#[test]
fn rejected_commands_fault_unless_transient() {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    let mut bank = Stuck {
        r: readings(0, [0.18; BAR_COUNT]),
        refuse: Some(ErrorKind::Communication),
    };
    ctrl.handle(0, OperatorCommand::Start).unwrap();
    let o = drive(&mut ctrl, &mut bank, 0);
    assert!(
        matches!(o.state, State::Running { .. }),
        "a transient send error is retried next tick"
    );
    bank.refuse = Some(ErrorKind::InvalidCommand);
    let o = drive(&mut ctrl, &mut bank, PERIOD);
    assert_eq!(
        o.state,
        State::Fault(FaultReason::CommandRejected {
            kind: ErrorKind::InvalidCommand
        })
    );
}

#[test]
fn commands_that_keep_failing_transiently_fault_after_the_sensor_timeout() {
    let config = ControllerConfig::default();
    let timeout_us = config.sensor_timeout_us;
    // the readings come, but no command gets through (a write path that is down)
    let mut ctrl = Controller::new(config, TimetableGait::paper()).unwrap();
    let mut faulted_at = None;
    for k in 0..(2 * timeout_us / PERIOD) {
        let t = k * PERIOD;
        let o = ctrl.tick(t, Ok(&readings(t, [0.2; BAR_COUNT])));
        if let State::Fault(reason) = o.state {
            assert_eq!(
                reason,
                FaultReason::CommandRejected {
                    kind: ErrorKind::Timeout
                }
            );
            faulted_at = Some(t);
            break;
        }
        assert!(o.command_valid, "tick {k}");
        ctrl.command_failed(t, ErrorKind::Timeout);
    }
    // failing since t = 0: the failure at t > timeout faults, seen by the tick after it
    assert_eq!(faulted_at, Some(timeout_us + 2 * PERIOD));

    // one command in between that goes out restarts the count: no fault in 1 s
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    for k in 0..1000 {
        let t = k * PERIOD;
        let o = ctrl.tick(t, Ok(&readings(t, [0.2; BAR_COUNT])));
        assert!(
            !matches!(o.state, State::Fault(_)),
            "tick {k}: {:?}",
            o.state
        );
        if k % 8 != 7 {
            ctrl.command_failed(t, ErrorKind::Communication);
        }
    }
}

#[test]
fn a_fault_is_latched_and_the_first_reason_kept() {
    let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
    ctrl.tick(0, Ok(&readings(0, [0.2; BAR_COUNT])));
    ctrl.handle(0, OperatorCommand::EmergencyStop).unwrap();
    // later faults (garbage readings, actuator errors, a backwards clock) do not overwrite it
    let o = ctrl.tick(1, Ok(&readings(1, [f32::NAN; BAR_COUNT])));
    assert_eq!(o.command.target_length_m, [0.2; BAR_COUNT]);
    ctrl.tick(2, Err(ErrorKind::OverForce));
    ctrl.tick(0, Ok(&readings(3, [0.2; BAR_COUNT])));
    ctrl.command_failed(3, ErrorKind::EndStop);
    assert_eq!(ctrl.state(), State::Fault(FaultReason::EmergencyStop));
    assert_eq!(ctrl.last_command_m(), [0.2; BAR_COUNT]);
}

/// A gait that returns whatever it is told, to test the limits and gait faults.
struct Scripted(GaitStep);
impl Gait for Scripted {
    fn restart(&mut self) {}
    fn update(&mut self, _: &GaitInput<'_>) -> GaitStep {
        self.0
    }
}

fn scripted(step: GaitStep) -> Rig<Scripted> {
    let mut rig = Rig::with(Scripted(step));
    rig.cmd(OperatorCommand::Start).unwrap();
    rig
}

#[test]
fn commands_stay_in_the_stroke_and_rate_limit() {
    let wild = [0.5, 0.0, -1.0, 0.2, 1e30, 0.18];
    let mut rig = scripted(GaitStep::Continue {
        target_length_m: wild,
        window: 0,
        time_in_window_us: 0,
    });
    let first = rig.tick();
    assert_eq!(first.stroke_limited, 0b01_0111);
    assert_eq!(
        first.rate_limited, 0b01_1001,
        "0.5, 0.2 and 1e30 are more than one step away"
    );
    let max_step = 0.05 * 1e-3;
    let mut prev = [0.18f32; BAR_COUNT];
    for o in core::iter::once(first).chain(rig.ticks(3_000)) {
        for (l, p) in o.command.target_length_m.iter().zip(prev) {
            assert!((0.18..=0.26).contains(l), "{l}");
            assert!(
                (l - p).abs() <= max_step + F32_SLACK,
                "{} > {max_step}",
                (l - p).abs()
            );
        }
        prev = o.command.target_length_m;
    }
    assert_eq!(
        prev,
        [0.26, 0.18, 0.18, 0.2, 0.26, 0.18],
        "converges to the clamped targets"
    );
}

#[test]
fn gait_faults_and_non_finite_targets_hold() {
    let mut rig = scripted(GaitStep::Fault(GaitFault::Code(7)));
    let o = rig.tick();
    assert_eq!(o.state, State::Fault(FaultReason::Gait(GaitFault::Code(7))));
    assert_eq!(o.command.target_length_m, [0.18; BAR_COUNT]);

    let mut t = [0.2; BAR_COUNT];
    t[3] = f32::NAN;
    let mut rig = scripted(GaitStep::Continue {
        target_length_m: t,
        window: 0,
        time_in_window_us: 0,
    });
    let o = rig.tick();
    assert_eq!(
        o.state,
        State::Fault(FaultReason::Gait(GaitFault::NonFiniteTarget { bar: 3 }))
    );
    assert_eq!(o.command.target_length_m, [0.18; BAR_COUNT]);
}

#[test]
fn new_refuses_gaits_outside_the_stroke_or_too_fast() {
    let p = ScheduleParams {
        extended_length_m: 0.3,
        ..Default::default()
    };
    let s = Schedule::new(p, &[[Action::Extend; BAR_COUNT]]).unwrap();
    assert_eq!(
        Controller::new(
            ControllerConfig::default(),
            TimetableGait::new(s, Profile::Step)
        )
        .unwrap_err(),
        ConfigError::GaitOutsideStroke {
            gait_min_m: 0.18,
            gait_max_m: 0.3
        }
    );
    let p = ScheduleParams {
        window_us: 1_000_000,
        ..Default::default()
    };
    let s = Schedule::new(p, &[[Action::Extend; BAR_COUNT]]).unwrap();
    let e = Controller::new(
        ControllerConfig::default(),
        TimetableGait::new(s, Profile::Step),
    )
    .unwrap_err();
    let ConfigError::GaitTooFast { peak_m_per_s, .. } = e else {
        panic!("{e}")
    };
    assert!((peak_m_per_s - 0.12).abs() < 1e-6);
    // a faster limit admits it
    let fast = ControllerConfig {
        max_rate_m_per_s: 0.2,
        ..Default::default()
    };
    assert!(Controller::new(fast, TimetableGait::new(s, Profile::Step)).is_ok());
    let bad = ControllerConfig {
        min_length_m: f32::NAN,
        ..Default::default()
    };
    assert_eq!(
        Controller::new(bad, TimetableGait::paper()).unwrap_err(),
        ConfigError::NotFinite("min_length_m")
    );
}

/// A closed-loop gait driven by the sensors: extends L1 while node n1 touches the ground,
/// retracts it otherwise, finishes when no node touches. Shows that a gait can pick its next
/// action from `readings` instead of a timetable.
struct ContactGait {
    steps: u32,
    last_contact: bool,
    since_us: u64,
}
impl Gait for ContactGait {
    fn restart(&mut self) {
        *self = ContactGait {
            steps: 0,
            last_contact: false,
            since_us: 0,
        };
    }
    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep {
        let c = input.readings.ground_contact;
        if c == 0 {
            return GaitStep::Finished {
                target_length_m: [input.config.min_length_m; BAR_COUNT],
            };
        }
        let touching = input.readings.touches_ground(0);
        if touching != self.last_contact {
            self.steps += 1;
            self.last_contact = touching;
            self.since_us = input.gait_time_us;
        }
        let mut t = *input.last_command_m;
        t[0] = if touching {
            input.config.max_length_m
        } else {
            input.config.min_length_m
        };
        GaitStep::Continue {
            target_length_m: t,
            window: self.steps,
            time_in_window_us: input.gait_time_us - self.since_us,
        }
    }
}

#[test]
fn a_sensor_driven_gait_fits_the_state_machine() {
    let mut rig = Rig::with(ContactGait {
        steps: 0,
        last_contact: false,
        since_us: 0,
    });
    rig.bank.ground_contact = 0b1;
    rig.cmd(OperatorCommand::Start).unwrap();
    let o = rig.tick();
    assert_eq!(
        o.state,
        State::Running {
            window: 1,
            time_in_window_us: 0
        }
    );
    let o = rig.ticks(2_000).pop().unwrap();
    assert_eq!(
        o.command.target_length_m[0], 0.26,
        "extended at the rate limit while n1 touches"
    );
    rig.bank.ground_contact = 0b10;
    let o = rig.tick();
    assert_eq!(
        o.state,
        State::Running {
            window: 2,
            time_in_window_us: 0
        }
    );
    assert!(o.command.target_length_m[0] < 0.26);
    rig.bank.ground_contact = 0;
    let o = rig.tick();
    assert_eq!(o.state, State::Stopping);
    let o = rig.until(10_000, |o| o.state != State::Stopping);
    assert_eq!(o.state, State::Ready);
}

#[test]
fn same_inputs_same_outputs() {
    let run = || {
        let mut ctrl =
            Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
        let mut bank = MockBank::default();
        let mut cmds = Vec::new();
        run_on_mock(&mut ctrl, &mut bank, PERIOD, 70_000, |_, c| cmds.push(*c)).unwrap();
        (digest_commands(&cmds), cmds.len())
    };
    assert_eq!(run(), run());
}
