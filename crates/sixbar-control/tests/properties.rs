//! Properties of the controller under arbitrary inputs: whatever the readings (NaN, infinities,
//! errors, stale or jumping time stamps, faults) and operator commands, every command is finite,
//! inside the stroke and within the rate limit, and nothing panics.

use proptest::prelude::*;
use sixbar_control::*;
use sixbar_hal::{ActuatorReading, BAR_COUNT, BankReadings, ErrorKind, ImuReading, Status};

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.1f32..0.35,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => any::<f32>(),
    ]
}

fn any_kind() -> impl Strategy<Value = ErrorKind> {
    prop::sample::select(vec![
        ErrorKind::OverForce,
        ErrorKind::EndStop,
        ErrorKind::Communication,
        ErrorKind::Timeout,
        ErrorKind::NotHomed,
        ErrorKind::InvalidCommand,
        ErrorKind::Other,
    ])
}

#[derive(Clone, Debug)]
enum Input {
    /// Readings that follow the last command, perturbed per bar by `offset`.
    Follow {
        offset: [f32; BAR_COUNT],
        fresh: bool,
    },
    /// Arbitrary readings (any lengths, forces, status bits, IMU values).
    Garbage {
        lengths: [f32; BAR_COUNT],
        force: f32,
        status: u8,
        imu: f32,
        contact: u16,
    },
    /// The bank failed.
    Error(ErrorKind),
    /// An operator command before the tick.
    Command(OperatorCommand),
}

fn input() -> impl Strategy<Value = Input> {
    prop_oneof![
        8 => (prop::array::uniform6(-0.002f32..0.002), prop::bool::weighted(0.9))
            .prop_map(|(offset, fresh)| Input::Follow { offset, fresh }),
        1 => (prop::array::uniform6(any_f32()), any_f32(), any::<u8>(), any_f32(), any::<u16>())
            .prop_map(|(lengths, force, status, imu, contact)| Input::Garbage { lengths, force, status, imu, contact }),
        1 => any_kind().prop_map(Input::Error),
        2 => prop::sample::select(OperatorCommand::ALL.to_vec()).prop_map(Input::Command),
    ]
}

fn reading(time_us: u64, lengths: [f32; BAR_COUNT]) -> BankReadings {
    let mut r = BankReadings {
        time_us,
        ..Default::default()
    };
    for (a, l) in r.actuators.iter_mut().zip(lengths) {
        *a = ActuatorReading {
            length_m: l,
            force_n: 1.0,
            status: Status(Status::HOMED),
        };
    }
    r
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn commands_always_finite_in_stroke_and_rate_limited(
        inputs in prop::collection::vec((input(), 0u64..5_000), 1..400),
        profile in prop::sample::select(vec![Profile::Step, Profile::Step5]),
    ) {
        let cfg = ControllerConfig::default();
        let gait = TimetableGait::new(Schedule::paper_table4(), profile);
        let mut ctrl = Controller::new(cfg, gait).unwrap();
        let mut now = 0u64;
        let mut stamp = 0u64;
        let mut prev: Option<([f32; BAR_COUNT], StateKind)> = None;
        let mut last_tick = 0u64;
        for (inp, dt) in inputs {
            now += dt;
            let last = ctrl.last_command_m();
            let readings: Result<BankReadings, ErrorKind> = match inp {
                Input::Command(c) => {
                    let before = ctrl.state();
                    if ctrl.handle(now, c).is_err() {
                        prop_assert_eq!(ctrl.state(), before, "a refusal changes nothing");
                    }
                    continue;
                }
                Input::Follow { offset, fresh } => {
                    if fresh { stamp += 1; }
                    let mut l = last;
                    for (x, o) in l.iter_mut().zip(offset) { *x += o; }
                    Ok(reading(stamp, l))
                }
                Input::Garbage { lengths, force, status, imu, contact } => {
                    stamp += 1;
                    let mut r = reading(stamp, lengths);
                    r.actuators[0].force_n = force;
                    r.actuators[1].status = Status(status);
                    r.imu = ImuReading { orientation_wxyz: [imu, 0.0, 0.0, 0.0], ..Default::default() };
                    r.ground_contact = contact;
                    Ok(r)
                }
                Input::Error(k) => Err(k),
            };
            let out = ctrl.tick(now, readings.as_ref().map_err(|k| *k));
            let since_last_tick = now - last_tick;
            last_tick = now;
            let cmd = out.command.target_length_m;
            for &l in &cmd {
                prop_assert!(l.is_finite(), "non-finite command {l}");
                prop_assert!((cfg.min_length_m..=cfg.max_length_m).contains(&l), "outside the stroke: {l}");
            }
            // Rate limit holds in every state that moves the bars on purpose (Idle follows the
            // measured lengths and Fault holds).
            if let Some((p, _)) = prev
                && !matches!(out.state.kind(), StateKind::Idle | StateKind::Fault)
            {
                let max_step = cfg.max_rate_m_per_s * (since_last_tick as f32 * 1e-6) + 3e-8;
                for (a, b) in cmd.iter().zip(p) {
                    prop_assert!((a - b).abs() <= max_step, "{} in {since_last_tick} us", (a - b).abs());
                }
            }
            if let State::Fault(_) = out.state
                && let Some((p, StateKind::Fault)) = prev
            {
                prop_assert_eq!(cmd, p, "a fault holds the last safe lengths");
            }
            // the placeholder sent before any length was known is not a reference for the limit
            prev = out.command_valid.then_some((cmd, out.state.kind()));
        }
    }

    /// Any valid schedule (built by toggling bars) and profile runs to the end on the ideal
    /// mock, every command inside the stroke, never clipped by the rate limit, one command per
    /// tick of the gait.
    #[test]
    fn any_valid_schedule_runs_to_the_end_unclipped(
        toggles in prop::collection::vec(prop::bool::weighted(0.3), BAR_COUNT * 6),
        window_ms in 3_500u64..8_000,
        profile in prop::sample::select(vec![Profile::Step, Profile::Step5]),
    ) {
        let mut text = String::new();
        for bar in 0..BAR_COUNT {
            text += &format!("L{}", bar + 1);
            let mut extended = false;
            for k in 0..6 {
                let sym = match (toggles[bar * 6 + k], extended) {
                    (false, _) => '0',
                    (true, false) => '+',
                    (true, true) => '\u{2013}',
                };
                extended ^= toggles[bar * 6 + k];
                text.push('\t');
                text.push(sym);
            }
            text.push('\n');
        }
        let params = ScheduleParams { window_us: window_ms * 1000, ..Default::default() };
        let schedule = Schedule::parse(&text, params).unwrap();
        let mut ctrl = Controller::new(ControllerConfig::default(), TimetableGait::new(schedule, profile)).unwrap();
        let mut bank = sixbar_hal::mock::MockBank::default();
        let report = run_on_mock(&mut ctrl, &mut bank, 1_000, 200_000, |_, c| {
            assert!(c.target_length_m.iter().all(|l| (0.18..=0.26).contains(l)));
        }).unwrap();
        prop_assert_eq!(report.rate_limited_ticks, 0);
        prop_assert_eq!(report.stroke_limited_ticks, 0);
        prop_assert_eq!(report.digest.count(), 6 * window_ms + 1);
        prop_assert_eq!(bank.read_lengths(), [0.18; BAR_COUNT], "retracted at the end");
    }
}

trait ReadLengths {
    fn read_lengths(&mut self) -> [f32; BAR_COUNT];
}
impl ReadLengths for sixbar_hal::mock::MockBank {
    fn read_lengths(&mut self) -> [f32; BAR_COUNT] {
        use sixbar_hal::ActuatorBank;
        self.read().unwrap().lengths_m()
    }
}
