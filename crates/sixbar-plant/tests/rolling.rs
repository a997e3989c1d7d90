//! The rolling gait of `sixbar-control` (issue 8) against the plant: every tip goes forward,
//! heading and point goals, both string laws, every resting face, friction +/-30 %, sensor noise.
//!
//! The always-run tests are short (a few actions); the sweeps are `#[ignore]` and meant for
//! `cargo test --release -p sixbar-plant --test rolling -- --ignored --nocapture` (their figures
//! are recorded in `docs/gaits.md`).

use std::sync::OnceLock;

use sixbar_control::{
    Confirmation, Controller, ControllerConfig, Goal, OperatorCommand, RollEvent, RollingConfig, RollingGait,
    State, TipTable,
};
use sixbar_hal::BankReadings;
use sixbar_model::{Robot, RobotParams};
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder};
use sixbar_plant::{Plant, PlantConfig, StringLaw};

fn table() -> &'static TipTable {
    static T: OnceLock<TipTable> = OnceLock::new();
    T.get_or_init(|| TipTable::derive(&Robot::paper()).expect("the paper's robot has a table"))
}

/// Sensor noise: each contact bit flips with probability `flip`, the IMU quaternion gets a
/// random rotation of up to `tilt_rad`, the rate `rate_rad_s` of white noise.
#[derive(Clone, Copy, Debug)]
struct Noise {
    flip: f64,
    tilt_rad: f64,
    rate_rad_s: f64,
}

/// A small deterministic PRNG (xorshift64*), so the noisy runs are reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn sym(&mut self) -> f64 {
        2.0 * self.next() - 1.0
    }
}

fn add_noise(r: &mut BankReadings, n: &Noise, rng: &mut Rng) {
    for i in 0..12 {
        if rng.next() < n.flip {
            r.ground_contact ^= 1 << i;
        }
    }
    // small rotation: q <- q * (1, e/2)
    let e = [rng.sym() * n.tilt_rad, rng.sym() * n.tilt_rad, rng.sym() * n.tilt_rad];
    let q = r.imu.orientation_wxyz.map(f64::from);
    let d = [1.0, 0.5 * e[0], 0.5 * e[1], 0.5 * e[2]];
    let m = [
        q[0] * d[0] - q[1] * d[1] - q[2] * d[2] - q[3] * d[3],
        q[0] * d[1] + q[1] * d[0] + q[2] * d[3] - q[3] * d[2],
        q[0] * d[2] - q[1] * d[3] + q[2] * d[0] + q[3] * d[1],
        q[0] * d[3] + q[1] * d[2] - q[2] * d[1] + q[3] * d[0],
    ];
    let norm = m.iter().map(|c| c * c).sum::<f64>().sqrt();
    r.imu.orientation_wxyz = m.map(|c| (c / norm) as f32);
    for w in &mut r.imu.angular_rate_rad_s {
        *w += (rng.sym() * n.rate_rad_s) as f32;
    }
}

struct Run {
    metrics: LocomotionMetrics,
    events: Vec<(RollEvent, [f64; 2])>,
    start_com: [f64; 2],
    state: State,
    estimate: [f64; 2],
}

struct Setup {
    law: StringLaw,
    face: Option<[usize; 3]>,
    params: RobotParams,
    rolling: RollingConfig,
    goal: Goal,
    seconds: f64,
    noise: Option<Noise>,
    heading_deg: Option<f64>,
}

impl Default for Setup {
    fn default() -> Self {
        Self {
            law: StringLaw::Bidirectional,
            face: None,
            params: RobotParams::default(),
            rolling: RollingConfig::default(),
            goal: Goal::heading_deg(45.0).unwrap(),
            seconds: 30.0,
            noise: None,
            heading_deg: Some(45.0),
        }
    }
}

fn run(s: &Setup) -> Run {
    let cfg = PlantConfig { string_law: s.law, rest_face: s.face, ..Default::default() };
    let mut plant = Plant::new(Robot::new(s.params).unwrap(), cfg).unwrap();
    plant.settle();
    let gait = RollingGait::new(table(), s.rolling, s.goal).unwrap();
    let ccfg = ControllerConfig::default();
    let mut ctrl = Controller::new(ccfg, gait).unwrap();
    ctrl.handle(0, OperatorCommand::Start).unwrap();
    let mut rec = MetricsRecorder::new(plant.robot().params());
    if let Some(h) = s.heading_deg {
        rec = rec.with_heading(h.to_radians());
    }
    let snap = plant.snapshot();
    rec.record(&snap);
    let start_com = [snap.com_m[0], snap.com_m[1]];
    let period = plant.config().control_period_us;
    let periods = (s.seconds * 1e6) as u64 / period;
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut events = Vec::new();
    let mut last: Option<RollEvent> = None;
    let mut state = State::Idle;
    for _ in 0..periods {
        let t = plant.time_us();
        let mut r = plant.readings();
        if let Some(n) = &s.noise {
            add_noise(&mut r, n, &mut rng);
        }
        let out = ctrl.tick(t, Ok(&r));
        state = out.state;
        if out.command_valid {
            plant.apply_command(&out.command).unwrap();
        }
        plant.advance(period);
        let snap = plant.snapshot();
        rec.record(&snap);
        let ev = ctrl.gait().last_event();
        if ev != last {
            if let Some(e) = ev {
                events.push((e, [snap.com_m[0], snap.com_m[1]]));
            }
            last = ev;
        }
        if matches!(state, State::Fault(_) | State::Ready) {
            break;
        }
    }
    Run { metrics: rec.finish(), events, start_com, state, estimate: ctrl.gait().position_estimate_m() }
}

fn print(name: &str, r: &Run) {
    let m = &r.metrics;
    println!(
        "{name}: along {:.3} m, distance {:.3} m, drift max {:.3} final {:.3}, tips {}, {:.4} BL/s, SPD {:.2}, peak F act {:.0} N string {:.0} N contact {:.0} N, state {:?}, est ({:.3},{:.3})",
        m.along_heading_m,
        m.distance_m,
        m.lateral_drift_max_m,
        m.lateral_drift_final_m,
        m.tip_overs,
        m.body_lengths_per_s,
        m.stroke_per_distance,
        m.peak_actuator_force_n,
        m.peak_string_tension_n,
        m.peak_contact_force_n,
        r.state,
        r.estimate[0],
        r.estimate[1],
    );
    let mut prev = r.start_com;
    for (e, com) in &r.events {
        println!(
            "   #{} L{:06b} {:>2}->{:>2} (exp {:>2}) {:?} t={:.1}..{:.1}s tip@{:?} com ({:+.3},{:+.3}) d=({:+.3},{:+.3}) est ({:+.3},{:+.3})",
            e.index,
            e.bars,
            e.start,
            e.sensed,
            e.expected,
            e.result,
            e.started_us as f64 * 1e-6,
            e.confirmed_us as f64 * 1e-6,
            e.tip_sensed_us.map(|t| (t as f64 * 1e-6 * 10.0).round() / 10.0),
            com[0] - r.start_com[0],
            com[1] - r.start_com[1],
            com[0] - prev[0],
            com[1] - prev[1],
            e.position_m[0],
            e.position_m[1],
        );
        prev = *com;
    }
}

#[test]
#[ignore = "exploration; run with --release -- --ignored --nocapture"]
fn explore() {
    let h: f64 = std::env::var("HEADING").ok().and_then(|s| s.parse().ok()).unwrap_or(45.0);
    let secs: f64 = std::env::var("SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let win: u64 = std::env::var("WIN").ok().and_then(|s| s.parse().ok()).unwrap_or(5_000_000);
    let early = std::env::var("EARLY").is_ok();
    let law = if std::env::var("LAW").as_deref() == Ok("t") { StringLaw::TensionOnly } else { StringLaw::Bidirectional };
    let s = Setup {
        goal: Goal::heading_deg(h).unwrap(),
        heading_deg: Some(h),
        seconds: secs,
        law,
        rolling: RollingConfig { window_us: win, early_retract: early, ..Default::default() },
        ..Default::default()
    };
    let r = run(&s);
    print(&format!("heading {h}"), &r);
    let _ = Confirmation::Confirmed;
}
