//! The rolling gait of `sixbar-control` (issue 8) against the plant: every tip goes forward,
//! heading and point goals, both string laws, every resting face, friction +/-30 %, sensor noise.
//!
//! The always-run tests are short (a few actions); the sweeps are `#[ignore]` and meant for
//! `cargo test --release -p sixbar-plant --test rolling -- --ignored --nocapture` (their figures
//! are recorded in `docs/gaits.md`).

use std::sync::OnceLock;

use sixbar_control::{
    Confirmation, Controller, ControllerConfig, Goal, OperatorCommand, RollEvent, RollingConfig,
    RollingGait, State, Strings, TipTable,
};
use sixbar_hal::BankReadings;
use sixbar_model::{Robot, RobotParams};
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder};
use sixbar_plant::{Plant, PlantConfig, StringLaw};

fn table() -> &'static TipTable {
    table_for(StringLaw::Bidirectional)
}

/// The paper robot's table for the strings the plant builds under `law` (its default preload
/// pose: Table 2 for bidirectional springs, the self-stressed form for cables).
fn table_for(law: StringLaw) -> &'static TipTable {
    static T: [OnceLock<TipTable>; 2] = [OnceLock::new(), OnceLock::new()];
    let k = usize::from(law == StringLaw::TensionOnly);
    T[k].get_or_init(|| {
        let robot = Robot::paper();
        let cfg = PlantConfig {
            string_law: law,
            ..Default::default()
        };
        let strings = Strings::of(&robot, law, cfg.preload_pose());
        let p = robot.params();
        TipTable::derive_for(&robot, strings, p.bar_length_m, p.bar_max_length_m)
            .expect("the paper's robot has a table")
    })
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
    let e = [
        rng.sym() * n.tilt_rad,
        rng.sym() * n.tilt_rad,
        rng.sym() * n.tilt_rad,
    ];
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
    /// Physics step (s).
    dt_s: f64,
    /// The explicit friction direction (the default before session 5) instead of the implicit.
    explicit_direction: bool,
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
            dt_s: PlantConfig::default().dt_s,
            explicit_direction: false,
        }
    }
}

fn run(s: &Setup) -> Run {
    let mut cfg = PlantConfig {
        string_law: s.law,
        rest_face: s.face,
        dt_s: s.dt_s,
        ..Default::default()
    };
    cfg.friction.implicit_direction = !s.explicit_direction;
    let mut plant = Plant::new(Robot::new(s.params).unwrap(), cfg).unwrap();
    plant.settle();
    let gait = RollingGait::new(table_for(s.law), s.rolling, s.goal).unwrap();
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
    Run {
        metrics: rec.finish(),
        events,
        start_com,
        state,
        estimate: ctrl.gait().position_estimate_m(),
    }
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
            "   #{} L{:06b} {:>2}->{:>2} (exp {:>2}) {:?}{} t={:.1}..{:.1}s tip@{:?} com ({:+.3},{:+.3}) d=({:+.3},{:+.3}) pred ({:+.3},{:+.3}) est ({:+.3},{:+.3})",
            e.index,
            e.bars,
            e.start,
            e.sensed,
            e.expected,
            e.result,
            if e.jammed { " (jammed)" } else { "" },
            e.started_us as f64 * 1e-6,
            e.confirmed_us as f64 * 1e-6,
            e.tip_sensed_us
                .map(|t| (t as f64 * 1e-6 * 10.0).round() / 10.0),
            com[0] - r.start_com[0],
            com[1] - r.start_com[1],
            com[0] - prev[0],
            com[1] - prev[1],
            e.predicted_m[0],
            e.predicted_m[1],
            e.position_m[0],
            e.position_m[1],
        );
        prev = *com;
    }
}

/// The paper's robot with both friction coefficients scaled by `k`.
fn friction_scaled(k: f64) -> RobotParams {
    let p = RobotParams::default();
    RobotParams {
        static_friction: p.static_friction * k,
        dynamic_friction: p.dynamic_friction * k,
        ..p
    }
}

fn heading(deg: f64) -> Goal {
    Goal::heading_deg(deg).unwrap()
}

/// The fastest gait the actuators allow: STEP windows of 2.4 s (peak 1.5 x 80 mm / 2.4 s =
/// 50 mm/s, the plant's servo speed and the controller's rate limit) and overlapping actions.
fn fast() -> RollingConfig {
    RollingConfig {
        window_us: 2_400_000,
        overlap: true,
        ..Default::default()
    }
}

/// 2.4 s windows without overlap.
fn short_windows() -> RollingConfig {
    RollingConfig {
        window_us: 2_400_000,
        ..Default::default()
    }
}

/// Ground-truth progress of every action along the heading (m).
fn progress_per_action(r: &Run, deg: f64) -> Vec<f64> {
    let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
    let mut prev = r.start_com;
    r.events
        .iter()
        .map(|(_, com)| {
            let p = (com[0] - prev[0]) * c + (com[1] - prev[1]) * s;
            prev = *com;
            p
        })
        .collect()
}

fn assert_every_tip_forward(name: &str, r: &Run, deg: f64, min_actions: usize) {
    print(name, r);
    assert!(
        r.events.len() >= min_actions,
        "{name}: {} actions",
        r.events.len()
    );
    for (e, _) in &r.events {
        assert_eq!(e.result, Confirmation::Confirmed, "{name}: {e:?}");
    }
    for (k, p) in progress_per_action(r, deg).iter().enumerate() {
        assert!(
            *p > 0.05,
            "{name}: action {k} progressed {p:.3} m along {deg} deg"
        );
    }
    assert!(!matches!(r.state, State::Fault(_)), "{name}: {:?}", r.state);
}

#[test]
fn every_tip_goes_forward_along_the_diagonal_headings() {
    for deg in [45.0, 135.0, 225.0, 315.0] {
        let r = run(&Setup {
            goal: heading(deg),
            heading_deg: Some(deg),
            rolling: fast(),
            seconds: 16.5,
            ..Default::default()
        });
        assert_every_tip_forward(&format!("heading {deg}"), &r, deg, 3);
        // the odometry (IMU-measured rolls) follows the ground truth
        let last = r.events.last().unwrap().1;
        let truth = [last[0] - r.start_com[0], last[1] - r.start_com[1]];
        let err = ((r.estimate[0] - truth[0]).powi(2) + (r.estimate[1] - truth[1]).powi(2)).sqrt();
        assert!(
            err < 0.06,
            "heading {deg}: estimate {:?} truth {truth:?}",
            r.estimate
        );
    }
}

#[test]
fn at_the_papers_actuator_speed_every_tip_goes_forward() {
    // 80 mm over a 5 s STEP window (peak 24 mm/s): two actions of about 10 s
    let r = run(&Setup {
        seconds: 21.5,
        ..Default::default()
    });
    assert_every_tip_forward("5 s STEP, heading 45", &r, 45.0, 2);
}

#[test]
fn rolls_with_tension_only_cables() {
    // cables prestressed in the self-stressed form (the plant's default for this law), the
    // table derived for them: at the paper's speed every action lands where the model said and
    // the robot makes steady progress along the heading (a tip may trade a little progress for
    // getting back to the line)
    let r = run(&Setup {
        law: StringLaw::TensionOnly,
        seconds: 40.0,
        ..Default::default()
    });
    print("tension-only, 5 s STEP", &r);
    assert!(matches!(r.state, State::Running { .. }), "{:?}", r.state);
    assert!(r.events.len() >= 5, "{} actions", r.events.len());
    assert!(
        r.events
            .iter()
            .all(|(e, _)| e.result == Confirmation::Confirmed),
        "an action missed or went astray"
    );
    let along = r.metrics.along_heading_m;
    assert!(along > 0.3, "along the heading {along} m in 40 s");
    let net: f64 = progress_per_action(&r, 45.0).iter().sum();
    assert!(net > 0.3, "{net}");
}

#[test]
fn cables_keep_rolling_with_friction_varied_and_noisy_sensors() {
    let noise = Noise {
        flip: 0.02,
        tilt_rad: 0.05,
        rate_rad_s: 0.03,
    };
    for (label, k, noise) in [
        ("friction x0.7", 0.7, None),
        ("friction x1.3", 1.3, None),
        ("noisy sensors", 1.0, Some(noise)),
    ] {
        let params = friction_scaled(k);
        let r = run(&Setup {
            law: StringLaw::TensionOnly,
            params,
            noise,
            rolling: fast(),
            seconds: 12.0,
            ..Default::default()
        });
        print(&format!("tension-only, {label}"), &r);
        let progress: f64 = progress_per_action(&r, 45.0).iter().sum();
        assert!(r.events.len() >= 3, "{label}: {} actions", r.events.len());
        assert!(progress > 0.3, "{label}: {progress:.3} m along the heading");
    }
}

#[test]
fn a_point_goal_is_reached() {
    // 0.35 m away along +x+y: two to three tips, then the gait stops
    let s = Setup {
        goal: Goal::point(0.25, 0.25, 0.1).unwrap(),
        heading_deg: None,
        rolling: fast(),
        seconds: 30.0,
        ..Default::default()
    };
    let r = run(&s);
    print("point (0.25, 0.25)", &r);
    assert_eq!(
        r.state,
        State::Ready,
        "the gait finished and the bars retracted"
    );
    let last = r.events.last().unwrap().1;
    let d = [
        last[0] - r.start_com[0] - 0.25,
        last[1] - r.start_com[1] - 0.25,
    ];
    assert!(
        (d[0] * d[0] + d[1] * d[1]).sqrt() < 0.15,
        "ended {d:?} from the point"
    );
}

#[test]
fn a_point_across_the_tip_directions_is_reached_by_a_detour() {
    // on its side the robot tips only about +-y; a point 0.8 m along +x is closer after no
    // single tip, so the gait heads for it with sideways tips instead of finishing at once
    let s = Setup {
        goal: Goal::point(0.8, 0.0, 0.1).unwrap(),
        heading_deg: None,
        rolling: fast(),
        seconds: 30.0,
        ..Default::default()
    };
    let r = run(&s);
    print("point (0.8, 0)", &r);
    assert!(r.events.len() >= 3, "{} actions", r.events.len());
    let last = r.events.last().unwrap().1;
    let d = [last[0] - r.start_com[0] - 0.8, last[1] - r.start_com[1]];
    let left = (d[0] * d[0] + d[1] * d[1]).sqrt();
    assert!(left < 0.45, "ended {d:?} from the point ({left:.3} m)");
}

#[test]
fn keeps_rolling_under_contact_and_imu_noise() {
    // every contact bit flips with probability 2 % per 1 ms reading, the IMU orientation is off
    // by up to 3 degrees per axis and the rate by up to 0.03 rad/s, all independently per tick
    let noise = Noise {
        flip: 0.02,
        tilt_rad: 0.05,
        rate_rad_s: 0.03,
    };
    let r = run(&Setup {
        noise: Some(noise),
        rolling: fast(),
        seconds: 22.0,
        ..Default::default()
    });
    print("noisy, heading 45", &r);
    let progress: f64 = progress_per_action(&r, 45.0).iter().sum();
    assert!(r.events.len() >= 3, "{} actions", r.events.len());
    assert!(progress > 0.3, "{progress:.3} m along the heading");
    assert!(
        r.events
            .iter()
            .filter(|(e, _)| e.result == Confirmation::Confirmed)
            .count()
            >= 3
    );
}

#[test]
fn rolls_from_other_resting_faces() {
    // a closed face (n1, n5, n11) and the other wing of the default rhombus (n7, n11, n12)
    for face in [[0, 4, 10], [6, 10, 11]] {
        let r = run(&Setup {
            face: Some(face),
            rolling: fast(),
            seconds: 11.5,
            ..Default::default()
        });
        assert_every_tip_forward(&format!("from {face:?}"), &r, 45.0, 2);
    }
}

#[test]
fn rolls_with_friction_varied_by_30_percent() {
    for k in [0.7, 1.3] {
        let params = friction_scaled(k);
        let r = run(&Setup {
            params,
            rolling: fast(),
            seconds: 11.5,
            ..Default::default()
        });
        assert_every_tip_forward(&format!("friction x{k}"), &r, 45.0, 2);
    }
}

// ---- the model against the plant ------------------------------------------------------------

/// Runs one action open loop from `face` (STEP extension over `window_s`, STEP retraction, 2 s
/// of rest) and returns the face sensed at the end.
fn plant_outcome(
    face: [usize; 3],
    action: usize,
    window_s: f64,
) -> Option<sixbar_control::faces::FaceId> {
    use sixbar_control::step;
    use sixbar_control::tipmodel::ACTIONS;
    let cfg = PlantConfig {
        rest_face: Some(face),
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    let mask = ACTIONS[action];
    let total = (2.0 * window_s + 2.0) * 1e3;
    for k in 0..total as u64 {
        let t = k as f64 * 1e-3;
        let l = if t < window_s {
            step(t, 0.0, 0.18, window_s, 0.26).unwrap()
        } else {
            step(t - window_s, 0.0, 0.26, window_s, 0.18).unwrap()
        };
        let cmd = core::array::from_fn(|b| if mask & (1 << b) != 0 { l as f32 } else { 0.18 });
        p.apply_command(&sixbar_hal::BankCommand {
            target_length_m: cmd,
        })
        .unwrap();
        p.advance(1000);
    }
    let r = p.readings();
    table()
        .faces()
        .sense(r.ground_contact, r.imu.orientation_wxyz)
        .map(|s| s.face)
}

fn agreement(faces: &[[usize; 3]], actions: &[usize]) -> (usize, usize, Vec<String>) {
    let t = table();
    let fs = t.faces();
    let (mut agree, mut total, mut bad) = (0, 0, Vec::new());
    for &face in faces {
        let f = fs.find(face).unwrap();
        for &a in actions {
            let Some(o) = t.outcome(f, a) else { continue };
            let got = plant_outcome(face, a, 5.0);
            total += 1;
            if got.is_some_and(|g| fs.same_rhombus(g, o.end_face)) {
                agree += 1;
            } else {
                bad.push(format!(
                    "face {face:?} action {a}: model {} plant {got:?}",
                    o.end_face
                ));
            }
        }
    }
    (agree, total, bad)
}

#[test]
fn the_model_predicts_the_plants_big_tips() {
    // the moves the gait relies on: from the default rhombus its bar with either wing bar, and
    // the three single-bar rolls of a closed face
    let (agree, total, bad) = agreement(&[[4, 10, 11]], &[14, 17]);
    let (a2, t2, bad2) = agreement(&[[0, 4, 10]], &[0, 2, 5]);
    assert_eq!((agree + a2, total + t2), (5, 5), "{bad:?} {bad2:?}");
}

#[test]
#[ignore = "all 20 faces x 21 actions (about 8 min of simulated time); --release -- --ignored --nocapture"]
fn model_against_plant_survey() {
    let faces: Vec<[usize; 3]> = (0..20u8).map(|f| table().faces().nodes(f)).collect();
    let actions: Vec<usize> = (0..sixbar_control::tipmodel::ACTION_COUNT).collect();
    let (agree, total, bad) = agreement(&faces, &actions);
    println!("model vs plant, end rhombus: {agree}/{total} agree");
    // only the moving predictions
    let t = table();
    let fs = t.faces();
    let mut moving = (0, 0);
    for &face in &faces {
        let f = fs.find(face).unwrap();
        for &a in &actions {
            if let Some(o) = t.outcome(f, a)
                && !fs.same_rhombus(o.end_face, f)
            {
                moving.1 += 1;
                if !bad
                    .iter()
                    .any(|b| b.starts_with(&format!("face {face:?} action {a}:")))
                {
                    moving.0 += 1;
                }
            }
        }
    }
    println!(
        "predicted rolls confirmed by the plant: {}/{}",
        moving.0, moving.1
    );
    for b in &bad {
        println!("  {b}");
    }
}

// ---- sweeps for docs/gaits.md ----------------------------------------------------------------

fn sweep_line(name: &str, r: &Run) {
    let m = &r.metrics;
    let n = r.events.len();
    let conf = r
        .events
        .iter()
        .filter(|(e, _)| e.result == Confirmation::Confirmed)
        .count();
    println!(
        "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {conf}/{n} | {:.4} | {:.2} | {:.0} |",
        m.along_heading_m,
        m.lateral_drift_final_m,
        m.lateral_drift_max_m,
        m.path_length_m,
        m.tip_overs,
        m.body_lengths_per_s,
        m.stroke_per_distance,
        m.peak_actuator_force_n
    );
}

#[test]
#[ignore = "60 s runs for docs/gaits.md; --release -- --ignored --nocapture"]
fn sweep_headings_and_speeds() {
    for (label, cfg) in [
        (
            "5 s STEP, full stroke",
            RollingConfig {
                early_retract: false,
                ..Default::default()
            },
        ),
        ("5 s STEP", RollingConfig::default()),
        ("2.4 s STEP", short_windows()),
        ("2.4 s STEP, overlap", fast()),
    ] {
        for deg in [0.0, 30.0, 45.0, 90.0, 135.0, 200.0] {
            let r = run(&Setup {
                goal: heading(deg),
                heading_deg: Some(deg),
                rolling: cfg,
                seconds: 60.0,
                ..Default::default()
            });
            sweep_line(&format!("{label}, {deg} deg"), &r);
        }
    }
}

#[test]
#[ignore = "every resting face, friction, noise; --release -- --ignored --nocapture"]
fn sweep_robustness() {
    robustness_sweep(StringLaw::Bidirectional, "");
}

#[test]
#[ignore = "tension-only: every resting face, friction, noise; --release -- --ignored --nocapture"]
fn sweep_robustness_tension_only() {
    robustness_sweep(StringLaw::TensionOnly, "cables, ");
}

/// 60 s runs at 45 deg for docs/gaits.md with strings of `law`: from every face of the table's
/// hull at both speeds, with the friction coefficients scaled, and under sensor noise.
fn robustness_sweep(law: StringLaw, prefix: &str) {
    let table = table_for(law);
    let faces: Vec<[usize; 3]> = (0..20u8).map(|f| table.faces().nodes(f)).collect();
    let setup = |s: Setup| Setup {
        law,
        seconds: 60.0,
        ..s
    };
    for (label, cfg) in [
        ("2.4 s STEP, overlap", fast()),
        ("5 s STEP", RollingConfig::default()),
    ] {
        for &face in &faces {
            let r = run(&setup(Setup {
                face: Some(face),
                rolling: cfg,
                ..Default::default()
            }));
            sweep_line(
                &format!("{prefix}{label}, face {:?}", face.map(|i| i + 1)),
                &r,
            );
        }
    }
    for k in [0.7, 0.85, 1.15, 1.3] {
        let params = friction_scaled(k);
        let r = run(&setup(Setup {
            params,
            rolling: fast(),
            ..Default::default()
        }));
        sweep_line(&format!("{prefix}friction x{k}"), &r);
    }
    for (flip, tilt) in [(0.01, 0.02), (0.02, 0.05), (0.05, 0.1)] {
        let noise = Noise {
            flip,
            tilt_rad: tilt,
            rate_rad_s: 0.03,
        };
        let r = run(&setup(Setup {
            noise: Some(noise),
            rolling: fast(),
            ..Default::default()
        }));
        sweep_line(&format!("{prefix}noise flip {flip} tilt {tilt} rad"), &r);
    }
}

/// One rolling run set by environment variables, printing every action: `HEADING` (deg, 45),
/// `SECS` (60), `WIN` (window, us), `LAW=t` (tension-only), `DT` (physics step, s; the plant's
/// default), `EXPLICIT=1` (explicit friction direction), `FULL=1` (full strokes), `OVERLAP=1`,
/// `ORATE` (rad/s), `FACE=i,j,k` (1-based), `NOISE=flip,tilt_rad,rate_rad_s`.
#[test]
#[ignore = "exploration; run with --release -- --ignored --nocapture"]
fn explore() {
    let env = |k: &str| std::env::var(k).ok();
    let h: f64 = env("HEADING").and_then(|s| s.parse().ok()).unwrap_or(45.0);
    let secs: f64 = env("SECS").and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let win: u64 = env("WIN").and_then(|s| s.parse().ok()).unwrap_or(5_000_000);
    let law = if env("LAW").as_deref() == Some("t") {
        StringLaw::TensionOnly
    } else {
        StringLaw::Bidirectional
    };
    let s = Setup {
        goal: heading(h),
        heading_deg: Some(h),
        seconds: secs,
        law,
        dt_s: env("DT")
            .and_then(|s| s.parse().ok())
            .unwrap_or(PlantConfig::default().dt_s),
        explicit_direction: env("EXPLICIT").is_some(),
        rolling: RollingConfig {
            window_us: win,
            early_retract: env("FULL").is_none(),
            overlap: env("OVERLAP").is_some(),
            overlap_rate_rad_s: env("ORATE").and_then(|s| s.parse().ok()).unwrap_or(0.5),
            ..Default::default()
        },
        face: env("FACE").map(|s| {
            let v: Vec<usize> = s
                .split(',')
                .map(|x| x.parse::<usize>().unwrap() - 1)
                .collect();
            [v[0], v[1], v[2]]
        }),
        noise: env("NOISE").map(|s| {
            let v: Vec<f64> = s.split(',').map(|x| x.parse().unwrap()).collect();
            Noise {
                flip: v[0],
                tilt_rad: v[1],
                rate_rad_s: v[2],
            }
        }),
        ..Default::default()
    };
    print(&format!("heading {h}"), &run(&s));
}

/// Convergence in distribution: a single 60 s result is decided by near-ties (a 0.1 % change of
/// a friction coefficient moves it by 10-20 %, `docs/plant.md`), so the default step (0.125 ms)
/// is judged on the mean progress of nine such robots, against half of it (62.5 us) and against
/// the coarse 1 ms step (a bias like Table 4's 24 % at 1 ms would be over 5 standard errors; 3
/// are allowed). Release, about a minute: `cargo test --release -p sixbar-plant --test
/// rolling -- --ignored --nocapture converges`.
#[test]
#[ignore = "long: 27 runs of 60 s"]
fn rolling_progress_converges_in_distribution_with_the_step() {
    use sixbar_plant::ensemble::{Spread, perturbed_params};
    let ensemble = |dt_s: f64| {
        let along: Vec<f64> = perturbed_params(&RobotParams::default())
            .iter()
            .map(|(name, params)| {
                let r = run(&Setup {
                    params: *params,
                    seconds: 60.0,
                    dt_s,
                    ..Default::default()
                });
                assert!(
                    matches!(r.state, State::Running { .. }),
                    "{name} at {dt_s} s: {:?}",
                    r.state
                );
                print(&format!("dt {dt_s} s, {name}"), &r);
                r.metrics.along_heading_m
            })
            .collect();
        Spread::of(&along).expect("finite")
    };
    let dt = PlantConfig::default().dt_s;
    let (coarse, default, fine) = (ensemble(1e-3), ensemble(dt), ensemble(dt / 2.0));
    println!(
        "1 ms: along (m) {coarse}\ndefault step: along (m) {default}\nhalf of it: along (m) {fine}"
    );
    assert!(
        coarse.mean > 0.5 && default.mean > 0.5 && fine.mean > 0.5,
        "the robot rolls"
    );
    for (name, other) in [("half the default", fine), ("1 ms", coarse)] {
        let sep = default.separation(&other);
        assert!(
            sep < 3.0,
            "the default step's mean progress is {sep:.1} standard errors from the {name} step's"
        );
    }
}
