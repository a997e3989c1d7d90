//! Validation of the plant against physics it must reproduce (issue 3, "Validation").
//!
//! The cheap checks run by default; the long ones (`#[ignore]`) are meant for
//! `cargo test --release -p sixbar-plant -- --ignored` and their results are recorded in
//! `docs/plant.md`.

use sixbar_hal::{BankCommand, Status};
use sixbar_model::{Robot, RobotParams};
use sixbar_plant::world::{BarSpec, V3, World, WorldConfig, step};
use sixbar_plant::{
    ActuatorParams, ContactParams, FrictionParams, Plant, PlantConfig, PlantError, PreloadPose,
    StringLaw, run_lockstep,
};

const G: f64 = 9.81;

/// Table 4 of the paper with the STEP profile of eq. 24 (open loop, for tests only).
fn table4(t: f64, swap_l1_l2: bool) -> BankCommand {
    const T4: [&str; 6] = [
        "+-000000+-00",
        "00+-00000000",
        "0000+-00+-00",
        "000000+-00+-",
        "0000000000+-",
        "+-0000000000",
    ];
    let w = ((t / 5.0).floor() as usize).min(11);
    let t0 = w as f64 * 5.0;
    let mut l: [f32; 6] = core::array::from_fn(|k| {
        (match T4[k].as_bytes()[w] {
            b'+' => step(t, t0, 0.18, t0 + 5.0, 0.26),
            b'-' => step(t, t0, 0.26, t0 + 5.0, 0.18),
            _ => 0.18,
        }) as f32
    });
    if swap_l1_l2 {
        l.swap(0, 1);
    }
    BankCommand { target_length_m: l }
}

fn run_table4(plant: &mut Plant, seconds: f64, swap: bool, mut each: impl FnMut(&Plant)) {
    let periods = (seconds * 1000.0).round() as u64;
    run_lockstep(
        plant,
        periods,
        |t, _| Ok::<_, ()>(Some(table4(t as f64 * 1e-6, swap))),
        |p| each(p),
    )
    .unwrap();
}

fn settled() -> Plant {
    let mut p = Plant::paper();
    p.settle();
    p
}

// ---- 1. free fall ----------------------------------------------------------------------------

#[test]
fn free_fall_com_follows_half_g_t_squared() {
    let cfg = PlantConfig {
        ground: None,
        ..Default::default()
    };
    // the physics step: the COM is sampled every 1 ms control period, after 1 ms / h substeps
    let h = cfg.dt_s;
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let c0 = p.snapshot().com_m;
    for n in 1..=500u64 {
        p.advance(1000);
        let t = n as f64 * 1e-3;
        let c = p.snapshot().com_m;
        // symplectic Euler: z_n = z_0 - g h^2 n (n + 1) / 2 exactly, i.e. g t^2 / 2 + g h t / 2
        let exact = 0.5 * G * t * t;
        let fallen = c0[2] - c[2];
        assert!(
            (fallen - (exact + 0.5 * G * h * t)).abs() < 1e-9,
            "t={t}: fell {fallen}, expected {exact}"
        );
        // internal forces (the unbalanced Table 2 pose relaxes while falling) do not move the COM
        assert!((c[0] - c0[0]).abs() < 1e-12 && (c[1] - c0[1]).abs() < 1e-12);
    }
    let fallen = c0[2] - p.snapshot().com_m[2];
    assert!(
        (fallen / (0.5 * G * 0.25) - 1.0).abs() < 0.005,
        "within 0.5% of g t^2/2 at 0.5 s"
    );
    let v = p.snapshot().com_velocity_m_s;
    assert!((v[2] + G * 0.5).abs() < 1e-9, "v = -g t: {v:?}");
}

// ---- 2. energy -------------------------------------------------------------------------------

fn conservative_plant(dt: f64) -> Plant {
    let params = RobotParams {
        string_damping_n_s_per_m: 0.0,
        static_friction: 0.0,
        dynamic_friction: 0.0,
        ..Default::default()
    };
    let cfg = PlantConfig {
        dt_s: dt,
        ground: None,
        bar_contact: None,
        ..Default::default()
    };
    Plant::new(Robot::new(params).unwrap(), cfg).unwrap()
}

fn total_energy(p: &Plant) -> f64 {
    let s = p.snapshot();
    s.kinetic_energy_j + s.potential_energy_j
}

/// Total energy with the synchronized velocity (symplectic Euler's velocities lag by h/2).
fn synchronized_energy(p: &Plant) -> f64 {
    p.world().synchronized_kinetic_energy() + p.snapshot().potential_energy_j
}

#[test]
fn energy_is_conserved_without_damping_friction_and_ground() {
    // bars held at their length, the Table 2 pose released: the strings oscillate undamped
    let mut p = conservative_plant(1e-4);
    let e0 = synchronized_energy(&p);
    let elastic0 = p.world().elastic_energy();
    assert!(elastic0 > 0.2, "preload stores energy: {elastic0}");
    let mut early = 0.0;
    let mut late = 0.0;
    let mut worst: f64 = 0.0;
    for n in 0..10_000u64 {
        p.advance(1000);
        let e = synchronized_energy(&p);
        worst = worst.max((e - e0).abs());
        if n < 1000 {
            early += e;
        } else if n >= 9000 {
            late += e;
        }
    }
    // bounded error of a symplectic integrator, no drift over 10 s
    assert!(
        worst < 2e-3 * elastic0,
        "energy error {worst} J of {elastic0} J"
    );
    assert!(
        ((late - early) / 1000.0).abs() < 1e-4 * elastic0,
        "drift {} J",
        (late - early) / 1000.0
    );
    assert!(p.snapshot().bar_length_error_m < 1e-12);
}

#[test]
fn energy_only_decreases_with_damping() {
    let cfg = PlantConfig {
        ground: None,
        bar_contact: None,
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let mut e_prev = total_energy(&p);
    let e0 = e_prev;
    for _ in 0..2000 {
        p.advance(1000);
        let e = total_energy(&p);
        assert!(e <= e_prev + 1e-12, "energy rose from {e_prev} to {e}");
        e_prev = e;
    }
    assert!(
        e_prev < e0 - 0.1,
        "damping removed energy: {e0} -> {e_prev}"
    );
}

// ---- 3. statics ------------------------------------------------------------------------------

#[test]
fn settled_robot_is_in_equilibrium_and_does_not_creep() {
    let mut p = Plant::paper();
    let r = p.settle();
    assert!(r.converged, "{r:?}");
    assert_eq!(r.contact_nodes, vec![4, 10, 11], "rests on n5, n11, n12");
    assert!(r.contact_is_rest_face);
    // net force: the ground carries the weight, friction sums to zero (to the 1e-5 m/s of
    // residual motion at which settling stops)
    assert!(
        (r.ground_reaction_n[2] / r.weight_n - 1.0).abs() < 1e-3,
        "{:?} vs {}",
        r.ground_reaction_n,
        r.weight_n
    );
    assert!(
        r.ground_reaction_n[0].abs() < 1e-3 * r.weight_n
            && r.ground_reaction_n[1].abs() < 1e-3 * r.weight_n
    );
    // net torque about the centre of mass: contact forces against the weight acting at the COM
    let s = p.snapshot();
    let c = V3::from(s.com_m);
    let mut torque = V3::zeros();
    for i in 0..12 {
        let f = V3::new(
            s.contact_friction_n[i][0],
            s.contact_friction_n[i][1],
            s.contact_normal_n[i],
        );
        torque += (V3::from(s.nodes_m[i]) - c).cross(&f);
    }
    assert!(
        torque.norm() < 1e-3 * r.weight_n * 0.1,
        "net torque {torque:?} N m"
    );
    // the Table 2 pose is not an equilibrium: 2d - l = 0.22 m, unbalanced node forces
    assert!((r.table2_equilibrium_residual_m - 0.22).abs() < 1e-12);
    assert!(r.table2_max_unbalanced_force_n > 1.0);
    // relaxed: the strings reach their rest length at a spacing of about 195 mm
    for d in r.relaxed_bar_pair_spacing_m {
        assert!((d - 0.195).abs() < 1e-3, "{d}");
    }
    // no creep under the residual prestress: the last micrometres of settling die out in the
    // first 10 s, then nothing moves in the next 10 s (the actuators holding)
    let before = p.snapshot();
    p.advance(10_000_000);
    let mid = p.snapshot();
    p.advance(10_000_000);
    let after = p.snapshot();
    for i in 0..12 {
        let d1 = (V3::from(mid.nodes_m[i]) - V3::from(before.nodes_m[i])).norm();
        let d2 = (V3::from(after.nodes_m[i]) - V3::from(mid.nodes_m[i])).norm();
        assert!(d1 < 1e-5, "node n{} settled {d1:e} m further", i + 1);
        assert!(d2 < 1e-8, "node n{} crept {d2:e} m in 10 s", i + 1);
    }
}

// ---- 4. friction on an incline ---------------------------------------------------------------

/// One bar lying across a slope of `theta` (gravity tilted; downhill is +x), released at rest.
fn bar_on_slope(theta: f64) -> World {
    let bar = BarSpec {
        mass_kg: 0.15,
        min_length_m: 0.18,
        max_length_m: 0.26,
        radius_m: 0.01,
        fixed: false,
    };
    let cfg = WorldConfig {
        gravity_m_s2: V3::new(G * theta.sin(), 0.0, -G * theta.cos()),
        string_law: StringLaw::Bidirectional,
        actuator: ActuatorParams::default(),
        ground: Some(ContactParams::GROUND),
        bar_contact: None,
        friction: FrictionParams::default(),
        static_mu: 0.9,
        dynamic_mu: 0.7,
        solver_iterations: 8,
        dt_s: 1e-3,
    };
    // the bar along y, perpendicular to the slope direction, end caps resting on the ground at
    // their static penetration
    let load = 0.5 * 0.15 * G * theta.cos();
    let z =
        0.01 - (load / ContactParams::GROUND.stiffness).powf(1.0 / ContactParams::GROUND.exponent);
    World::new(
        vec![bar],
        vec![],
        vec![V3::new(0.0, -0.09, z), V3::new(0.0, 0.09, z)],
        cfg,
    )
    .unwrap()
}

/// Tilts the ground of `w` from flat to `theta` over one second (a tilt table), quasi-statically,
/// downhill towards the horizontal unit vector `downhill`.
fn tilt(w: &mut World, theta: f64, downhill: V3) {
    for i in 0..=1000 {
        let th = step(i as f64 * 1e-3, 0.0, 0.0, 1.0, theta);
        w.config_mut().gravity_m_s2 = downhill * (G * th.sin()) - V3::z() * (G * th.cos());
        w.step_period(1e-3, 1);
    }
}

#[test]
fn bar_sticks_below_the_friction_angle() {
    for deg in [20.0, 35.0, 41.0] {
        let mut w = bar_on_slope(0.0);
        for _ in 0..200 {
            w.step_period(1e-3, 1);
        }
        tilt(&mut w, f64::to_radians(deg), V3::x());
        let x0 = w.com().x;
        for _ in 0..2000 {
            w.step_period(1e-3, 1);
        }
        let creep = (w.com().x - x0).abs();
        assert!(creep < 1e-7, "{deg} deg: crept {creep:e} m in 2 s");
    }
}

/// Tilts the ground under `w` to `theta`, lets the bar slide 0.3 s (past the transition
/// velocity, 10 mm/s, the dynamic coefficient applies) and returns its speed then and its
/// mean acceleration over the next 0.5 s, downhill.
fn slide(w: &mut World, theta: f64) -> (f64, f64) {
    tilt(w, theta, V3::x());
    for _ in 0..300 {
        w.step_period(1e-3, 1);
    }
    let (t1, v1) = (w.time_s(), w.com_velocity().x);
    for _ in 0..500 {
        w.step_period(1e-3, 1);
    }
    let (t2, v2) = (w.time_s(), w.com_velocity().x);
    (v1, (v2 - v1) / (t2 - t1))
}

#[test]
fn bar_slides_above_the_friction_angle_with_dynamic_friction() {
    for deg in [43.0, 50.0, 60.0] {
        let th = f64::to_radians(deg);
        let mut w = bar_on_slope(0.0);
        let (v1, a) = slide(&mut w, th);
        let expect = G * (th.sin() - 0.7 * th.cos());
        assert!(v1 > 0.01, "{deg} deg: sliding at {v1} m/s");
        assert!(
            (a / expect - 1.0).abs() < 0.01,
            "{deg} deg: a = {a}, expected {expect}"
        );
        assert!(w.com_velocity().y.abs() < 1e-9, "slides straight down");
    }
}

/// Without dynamic friction (`mu_d` = 0, a valid robot file) a bar that breaks away slides
/// freely, `a = g sin(t)`, and the state stays finite: the implicit friction direction adds no
/// damper of zero gain (it once made the block singular and every slide NaN).
#[test]
fn a_bar_without_dynamic_friction_slides_freely() {
    let th = f64::to_radians(50.0);
    let mut w = bar_on_slope(0.0);
    w.config_mut().dynamic_mu = 0.0;
    assert!(w.config().friction.implicit_direction);
    let (_, a) = slide(&mut w, th);
    assert!(
        w.com()
            .iter()
            .chain(&w.com_velocity())
            .all(|c| c.is_finite())
    );
    let expect = G * th.sin();
    assert!(
        (a / expect - 1.0).abs() < 0.01,
        "a = {a}, expected {expect}"
    );
}

/// The substep in which a sticking contact breaks away reports (and counts) its Coulomb
/// friction like any other: tilting past the friction angle, the friction at each foot never
/// drops out while the bar is loaded downhill.
#[test]
fn friction_is_reported_through_break_away() {
    let mut w = bar_on_slope(0.0);
    let theta = f64::to_radians(50.0);
    let mut slid = false;
    for i in 0..=1500 {
        let th = step(i as f64 * 1e-3, 0.0, 0.0, 1.0, theta);
        w.config_mut().gravity_m_s2 = V3::new(G * th.sin(), 0.0, -G * th.cos());
        w.step_period(1e-3, 1);
        slid |= w.com_velocity().x > 1e-3;
        if th < f64::to_radians(40.0) {
            continue;
        }
        for (n, c) in w.node_contacts().iter().enumerate() {
            assert!(c.touching, "node {n} lifted at step {i}");
            let ratio = c.friction_n.norm() / c.normal_n;
            // sticking: the downhill load (tan 40 deg = 0.84 of N); sliding: 0.7..0.9 of N
            assert!(
                (0.69..=0.901).contains(&ratio),
                "step {i} ({:.2} deg), node {n}: friction {:.3} N for normal {:.3} N",
                th.to_degrees(),
                c.friction_n.norm(),
                c.normal_n
            );
        }
    }
    assert!(slid, "the bar broke away and slid");
}

/// A bar lying along x on a slope tilted sideways by `theta` (downhill +y), extending at
/// `rate`, so that both end caps slide apart along x at `rate / 2` under a sideways load: Coulomb
/// friction opposing the slip gives a sideways creep `v_y = (rate / 2) tan(theta) / mu`.
fn sideways_creep(implicit_direction: bool, theta: f64, rate: f64) -> f64 {
    let mut w = bar_on_slope(0.0);
    let cfg = w.config_mut();
    cfg.static_mu = 0.7;
    cfg.dynamic_mu = 0.7;
    cfg.friction.implicit_direction = implicit_direction;
    cfg.actuator.max_speed_m_s = rate;
    // bar_on_slope lays the bar along y: turn it along x
    let (x, v) = (w.positions().to_vec(), w.velocities().to_vec());
    let turned: Vec<V3> = x.iter().map(|p| V3::new(p.y, -p.x, p.z)).collect();
    w.set_state(&turned, &v);
    for _ in 0..200 {
        w.step_period(1e-3, 1);
    }
    tilt(&mut w, theta, V3::y());
    w.set_target(0, 0.26);
    // past the start of the extension, then average the sideways speed over 2 s
    for _ in 0..500 {
        w.step_period(1e-3, 1);
    }
    let (t0, y0) = (w.time_s(), w.com().y);
    for _ in 0..2000 {
        w.step_period(1e-3, 1);
    }
    (w.com().y - y0) / (w.time_s() - t0)
}

#[test]
fn sliding_friction_turns_with_the_slip_when_implicit() {
    // 5 mm/s of slip per end: across the slip the friction is a damper mu N / |v| = 100 N s/m
    // on an end of 40 g, which a 1 ms step resolves only implicitly
    let (theta, rate) = (f64::to_radians(3.0), 0.01);
    let r = theta.tan() / 0.7;
    let expect = 0.5 * rate * r / (1.0 - r * r).sqrt();
    let implicit = sideways_creep(true, theta, rate);
    let explicit = sideways_creep(false, theta, rate);
    eprintln!(
        "sideways creep: law {expect:.3e}, implicit {implicit:.3e}, explicit {explicit:.3e} m/s"
    );
    // measured: 2.9 % low at 1 ms, 0.6 % at 0.5 ms, 0.1 % at 0.25 ms (first order); the
    // explicit direction is 39 % low at 1 ms and does not converge (64 %, 34 % low)
    assert!(
        (implicit / expect - 1.0).abs() < 0.05,
        "implicit direction: {implicit:e} m/s against {expect:e}"
    );
}

// ---- 5. convergence --------------------------------------------------------------------------

fn com_after(dt: f64, seconds: f64) -> [f64; 3] {
    let cfg = PlantConfig {
        dt_s: dt,
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    run_table4(&mut p, seconds, false, |_| {});
    p.snapshot().com_m
}

#[test]
fn settling_converges_with_the_step() {
    let run = |dt: f64| {
        let mut p = Plant::new(
            Robot::paper(),
            PlantConfig {
                dt_s: dt,
                ..Default::default()
            },
        )
        .unwrap();
        let r = p.settle();
        (r.com_height_m, r.bar_pair_spacing_m)
    };
    let (h1, s1) = run(1e-3);
    let (h2, s2) = run(5e-4);
    assert!((h1 - h2).abs() < 1e-4 * h2, "COM height {h1} vs {h2}");
    for (a, b) in s1.iter().zip(&s2) {
        assert!((a - b).abs() < 1e-4 * b);
    }
}

#[test]
fn first_extension_converges_with_the_step() {
    // bars L1 and L6 extend for 1.5 s: the COM height and the lengths are dt-converged
    let a = com_after(1e-3, 1.5);
    let b = com_after(5e-4, 1.5);
    assert!((a[2] - b[2]).abs() < 1e-3 * b[2], "{a:?} vs {b:?}");
}

#[test]
#[ignore = "60 s of Table 4 at four steps; run with --release -- --ignored"]
fn table4_60s_convergence_study() {
    let d: Vec<[f64; 3]> = [1e-3, 5e-4, 2.5e-4, 1.25e-4]
        .iter()
        .map(|&dt| com_after(dt, 60.0))
        .collect();
    let disp = |c: &[f64; 3]| (c[0] * c[0] + c[1] * c[1]).sqrt();
    for (i, c) in d.iter().enumerate() {
        eprintln!(
            "dt = {} ms: COM ({:.4}, {:.4}, {:.4}), |D| = {:.4} m",
            1.0 / f64::from(1 << i),
            c[0],
            c[1],
            c[2],
            disp(c)
        );
    }
    for w in d.windows(2) {
        let rel = ((w[0][0] - w[1][0]).powi(2) + (w[0][1] - w[1][1]).powi(2)).sqrt() / disp(&w[1]);
        eprintln!(
            "halving dt changes the 60 s COM displacement by {:.1}%",
            100.0 * rel
        );
    }
    // The issue asks for < 1% per halving; Table 4 cannot get there at any step: its 60 s
    // displacement is decided by near-ties (which foot of L6 slips, whether the robot rocks back
    // from an edge) that a 0.1 % change of a friction coefficient flips, moving it by up to
    // 11 % (`study -- ensemble DT`, docs/plant.md). What holds: every step ends on the same
    // resting face (COM height), and the steps of 0.5 ms and below agree within that physical
    // spread; the 1 ms step is the one biased low (about 30 %, documented).
    let dist: Vec<f64> = d.iter().map(disp).collect();
    let fine = sixbar_plant::ensemble::Spread::of(&dist[1..]).expect("finite distances");
    assert!(
        fine.max / fine.min < 1.15,
        "steps <= 0.5 ms disagree: {dist:?}"
    );
    for c in &d[1..] {
        assert!(
            (c[2] - d[0][2]).abs() < 1e-3,
            "ends on another face: {:?}",
            c
        );
    }
}

/// The criterion, on the distribution: at the default step (0.125 ms, implicit friction
/// direction) the mean 60 s Table 4 distance of nine robots that differ by 0.1-0.2 % in friction
/// or bar mass (`sixbar_plant::ensemble`) changes by under 1 % when the step is halved. Single
/// runs do not meet it at any step (the gait's near-ties, above), and the 1 ms step is biased
/// low (`docs/plant.md`, "Convergence and sensitivity"). About a minute on two cores.
#[test]
fn table4_ensemble_mean_converges_at_the_default_step() {
    use sixbar_plant::ensemble::{Spread, perturbed_params};
    let displacement = |params: RobotParams, dt_s: f64| {
        let cfg = PlantConfig {
            dt_s,
            ..Default::default()
        };
        let mut p = Plant::new(Robot::new(params).unwrap(), cfg).unwrap();
        p.settle();
        let start = p.snapshot().com_m;
        run_table4(&mut p, 60.0, false, |_| {});
        let end = p.snapshot().com_m;
        [end[0] - start[0], end[1] - start[1]]
    };
    // the distances' spread, and the mean displacement (m, x and y)
    let ensemble = |dt_s: f64| {
        let robots = perturbed_params(&RobotParams::default());
        let d: Vec<[f64; 2]> = std::thread::scope(|s| {
            let handles: Vec<_> = robots
                .iter()
                .map(|&(_, params)| s.spawn(move || displacement(params, dt_s)))
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let distances: Vec<f64> = d.iter().map(|v| v[0].hypot(v[1])).collect();
        let n = d.len() as f64;
        let mean = [
            d.iter().map(|v| v[0]).sum::<f64>() / n,
            d.iter().map(|v| v[1]).sum::<f64>() / n,
        ];
        (Spread::of(&distances).expect("finite distances"), mean)
    };
    let dt = PlantConfig::default().dt_s;
    assert!(PlantConfig::default().friction.implicit_direction);
    let ((coarse, coarse_v), (fine, fine_v)) = (ensemble(dt), ensemble(dt / 2.0));
    let change = (coarse.mean - fine.mean).abs() / fine.mean;
    let heading = |v: [f64; 2]| v[1].atan2(v[0]).to_degrees();
    let turn = heading(coarse_v) - heading(fine_v);
    println!(
        "{dt} s: D (m) {coarse}, mean displacement towards {:.1} deg\n{} s: D (m) {fine}, \
         towards {:.1} deg\nmean changes by {:.2} %, its direction by {turn:.1} deg",
        heading(coarse_v),
        dt / 2.0,
        heading(fine_v),
        100.0 * change
    );
    assert!(fine.mean > 0.1, "the robot moves: {fine}");
    assert!(
        change < 0.01,
        "halving {dt} s changes the mean 60 s distance by {:.2} %",
        100.0 * change
    );
    // the direction of so short a net displacement (0.19 m of a 0.78 m path) is decided by the
    // near-ties too, and converges less tightly: measured 2.6 deg (159.2 against 156.6)
    assert!(
        turn.abs() < 5.0,
        "halving {dt} s turns the mean displacement by {turn:.1} deg"
    );
}

// ---- 6. mirror symmetry ----------------------------------------------------------------------

/// The COM (m) every control period over `seconds` of Table 4, with L1 and L2 swapped if
/// `swap`, the settled robot translated by `dx_m` along x first.
fn table4_com(
    seconds: f64,
    swap: bool,
    dx_m: f64,
    implicit_friction: bool,
    dt_s: f64,
) -> Vec<[f64; 3]> {
    table4_com_shifted(seconds, swap, [dx_m, 0.0], implicit_friction, dt_s)
}

/// [`table4_com`] with the settled robot translated by `[dx, dy]` (m) before the gait.
fn table4_com_shifted(
    seconds: f64,
    swap: bool,
    [dx_m, dy_m]: [f64; 2],
    implicit_friction: bool,
    dt_s: f64,
) -> Vec<[f64; 3]> {
    let mut cfg = PlantConfig {
        dt_s,
        ..Default::default()
    };
    cfg.friction.implicit_direction = implicit_friction;
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    p.translate_horizontally(dx_m, dy_m);
    let mut com = Vec::new();
    run_table4(&mut p, seconds, swap, |p| com.push(p.snapshot().com_m));
    com
}

/// The mirror error (m) of each COM of `a` against the mirror image (x -> -x) of `b`'s.
fn mirror_errors(a: &[[f64; 3]], b: &[[f64; 3]]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            (x[0] + y[0])
                .abs()
                .max((x[1] - y[1]).abs())
                .max((x[2] - y[2]).abs())
        })
        .collect()
}

/// The largest mirror error (m) of the COM over `seconds` of Table 4 against Table 4 with L1 and
/// L2 swapped, and how far the robot moved sideways (m).
fn mirror_error(seconds: f64, implicit_friction: bool, dt_s: f64) -> (f64, f64) {
    // The default rest face (n5, n11, n12) is symmetric about the world plane x = 0, which maps
    // L1 <-> L2 (n1 <-> n3, n2 <-> n4). Table 4 with L1 and L2 swapped must mirror the motion.
    let a = table4_com(seconds, false, 0.0, implicit_friction, dt_s);
    let b = table4_com(seconds, true, 0.0, implicit_friction, dt_s);
    let worst = mirror_errors(&a, &b).into_iter().fold(0.0, f64::max);
    let moved = a.iter().map(|c| c[0].abs()).fold(0.0, f64::max);
    (worst, moved)
}

#[test]
fn mirrored_gait_gives_the_mirrored_trajectory() {
    // the default (implicit direction, 0.125 ms) and the explicit direction at 1 ms. The explicit
    // direction at 0.125 ms parts from its mirror image by 5 cm within 8 s: its 1e-14 m rounding
    // asymmetry grows at a symmetric, unstable moment of the gait (`docs/plant.md`, "Symmetry")
    for (implicit, dt) in [(true, PlantConfig::default().dt_s), (false, 1e-3)] {
        let (worst, moved) = mirror_error(8.0, implicit, dt);
        eprintln!("implicit friction {implicit}: mirror error {worst:e} m, moved {moved} m");
        assert!(
            moved > 5e-3,
            "the gait moves the robot sideways ({moved} m), so the test is not trivial"
        );
        // measured: 1.5e-14 m (explicit, 1 ms), 1.6e-11 m (default); the row-order dependence of the
        // stop decisions, fixed in session 3, gave 4e-6 m at 1 s
        assert!(
            worst < 1e-6,
            "implicit friction {implicit}: mirror error {worst:e} m"
        );
    }
}

#[test]
fn the_mirror_error_grows_no_faster_than_a_rounding_change() {
    // Past 8 s the default's mirror error grows to 1 mm (by 17 s). A twin run that differs only
    // in rounding (the settled robot translated by 1 nm, physically the same run) parts from the
    // original as fast: the growth is the gait's sensitivity to rounding, not an asymmetry of
    // the solver, which would show as a mirror error far above the twin's (the session-3 row
    // order dependence: 4e-6 m at 1 s against a twin's 4e-14 m). How much a near-tie amplifies
    // a rounding change depends on the change: at 7 s three twins translated by 1 nm along x,
    // along y and diagonally parted by 7.5e-12, 2.1e-11 and 2.4e-12 m, ten times apart, so the
    // twin error is the largest of the three.
    const DX_M: [[f64; 2]; 3] = [[1e-9, 0.0], [0.0, 1e-9], [-1e-9, 1e-9]];
    let dt = PlantConfig::default().dt_s;
    let a = table4_com(20.0, false, 0.0, true, dt);
    let mirror = mirror_errors(&a, &table4_com(20.0, true, 0.0, true, dt));
    let mut twin = vec![0.0f64; a.len()];
    for dx in DX_M {
        let b = table4_com_shifted(20.0, false, dx, true, dt);
        let errs: Vec<f64> = b
            .iter()
            .zip(&a)
            .map(|(z, x)| {
                (z[0] - dx[0] - x[0])
                    .abs()
                    .max((z[1] - dx[1] - x[1]).abs())
                    .max((z[2] - x[2]).abs())
            })
            .collect();
        for (e, d) in twin.iter_mut().zip(errs) {
            *e = e.max(d);
        }
    }
    // the largest of either over each second (after the initial state). Up to 10 s both are at
    // the rounding floor and are compared second by second; after that both are chaotic
    // divergences (which of the two is larger at a given second is itself a draw), so only
    // their largest values over the rest of the run are compared
    let max = |c: &[f64]| c.iter().fold(0.0, |a: f64, b| a.max(*b));
    let per_second: Vec<(f64, f64)> = mirror[1..]
        .chunks(1000)
        .zip(twin[1..].chunks(1000))
        .map(|(m, t)| (max(m), max(t)))
        .collect();
    for (s, (m, t)) in per_second.iter().enumerate() {
        eprintln!(
            "{:>2} s: mirror error {m:.2e} m, rounding twin {t:.2e} m",
            s + 1
        );
    }
    let floor = per_second[..10]
        .iter()
        .map(|(m, t)| m / t.max(1e-13))
        .fold(0.0, f64::max);
    let late = |f: fn(&(f64, f64)) -> f64| per_second[10..].iter().map(f).fold(0.0, f64::max);
    let (late_mirror, late_twin) = (late(|p| p.0), late(|p| p.1));
    eprintln!(
        "up to 10 s: largest ratio {floor:.2}; 10-20 s: largest mirror error {late_mirror:.2e} m, twin {late_twin:.2e} m"
    );
    // measured: ratio at most 1.8 (at 7-10 s, after a near-tie amplified all four by 1000);
    // 10-20 s 3.5 mm against 3.2 mm. A solver asymmetry fails the first (session 3's row-order
    // dependence gave 4e-6 m at 1 s); should a later plant amplify rounding less, the bounds
    // still hold
    assert!(
        floor < 3.0,
        "up to 10 s the mirror error reaches {floor:.1} times the rounding twin's: an asymmetry"
    );
    assert!(
        late_mirror < 3.0 * late_twin.max(1e-13),
        "after 10 s the mirror error ({late_mirror:e} m) outgrows the rounding twin's ({late_twin:e} m)"
    );
}

// ---- 7. bad parameters -----------------------------------------------------------------------

#[test]
fn the_bar_radius_limit_is_the_closest_pair_of_bar_axes_in_the_table2_pose() {
    // the model's closed form against the segment distances of the actual nodes, for bars
    // shorter and longer than the spacing
    for (length, spacing) in [(0.18, 0.2), (0.22, 0.2), (0.1, 0.3)] {
        let params = RobotParams {
            bar_length_m: length,
            bar_max_length_m: length.max(0.26),
            bar_spacing_m: spacing,
            ..RobotParams::default()
        };
        let robot = Robot::new(params).unwrap();
        let node = |i: usize| robot.node(i);
        let mut closest = f64::INFINITY;
        for (a, &(i, j)) in robot.bars().iter().enumerate() {
            for &(k, l) in &robot.bars()[a + 1..] {
                let (_, _, p, q) =
                    sixbar_plant::world::closest_segments(&node(i), &node(j), &node(k), &node(l));
                closest = closest.min((p - q).norm());
            }
        }
        assert!(
            (closest - params.closest_bar_axes_m()).abs() < 1e-12,
            "l {length}, d {spacing}: nodes {closest}, closed form {}",
            params.closest_bar_axes_m()
        );
    }
    // a radius that would overlap the bars of two planes (but not of one) is refused
    let p = RobotParams {
        bar_radius_m: 0.06,
        ..RobotParams::default()
    };
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("bar_radius_m (0.06 m)") && e.contains("100.5 mm"),
        "{e}"
    );
}

#[test]
fn bad_parameters_are_refused_with_clear_errors() {
    let bad_robot = |f: fn(&mut RobotParams)| {
        let mut p = RobotParams::default();
        f(&mut p);
        p.validate().map(|_| ()).map_err(|e| e.to_string())
    };
    assert!(
        bad_robot(|p| p.bar_mass_kg = -0.15)
            .unwrap_err()
            .contains("bar_mass_kg")
    );
    assert!(
        bad_robot(|p| p.string_stiffness_n_per_m = -5.0)
            .unwrap_err()
            .contains("string_stiffness_n_per_m")
    );
    assert!(
        bad_robot(|p| p.string_damping_n_s_per_m = f64::NAN)
            .unwrap_err()
            .contains("not a finite")
    );
    assert!(
        bad_robot(|p| p.bar_max_length_m = 0.1)
            .unwrap_err()
            .contains("bar_max_length_m")
    );

    let cfg_err = |f: fn(&mut PlantConfig)| {
        let mut c = PlantConfig::default();
        f(&mut c);
        Plant::new(Robot::paper(), c).unwrap_err()
    };
    let e = cfg_err(|c| c.dt_s = 3e-4);
    assert!(matches!(e, PlantError::Config { field: "dt_s", .. }), "{e}");
    assert!(e.to_string().contains("whole number of substeps"));
    // a step so small that a run only looks hung (it divides the period: 1e5 substeps)
    let e = cfg_err(|c| c.dt_s = 1e-8);
    assert!(e.to_string().contains("must be >= 1 us"), "{e}");
    assert!(
        cfg_err(|c| c.dt_s = f64::NAN)
            .to_string()
            .contains("not a finite number")
    );
    assert!(
        cfg_err(|c| c.actuator.max_force_n = -1.0)
            .to_string()
            .contains("actuator.max_force_n")
    );
    assert!(
        cfg_err(|c| c.ground = Some(ContactParams {
            stiffness: -1.0,
            ..ContactParams::GROUND
        }))
        .to_string()
        .contains("ground.stiffness")
    );
    assert!(
        cfg_err(|c| c.friction.transition_velocity_m_s = 1e-4)
            .to_string()
            .contains("stiction_velocity")
    );
    assert!(
        cfg_err(|c| c.control_period_us = 0)
            .to_string()
            .contains("control_period_us")
    );

    // an unknown rest face lists the valid ones with the paper's 1-based names
    let e = cfg_err(|c| c.rest_face = Some([0, 1, 2]));
    let msg = e.to_string();
    assert!(msg.starts_with("n1,n2,n3 is not a face"), "{msg}");
    assert!(
        msg.contains("n5,n11,n12") && msg.matches(',').count() >= 40,
        "{msg}"
    );
    assert!(
        matches!(e, PlantError::UnknownRestFace { ref valid, default: false, .. } if valid.len() == 20)
    );
    // a robot whose hull lacks the default face says that the default was used
    let narrow = RobotParams {
        bar_spacing_m: 0.05,
        bar_radius_m: 0.001,
        ..RobotParams::default()
    };
    let e = Plant::new(Robot::new(narrow).unwrap(), PlantConfig::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with("the default rest face n5,n11,n12 is not a face")
            && msg.contains("--rest-face"),
        "{msg}"
    );
    // cables prestressed in the self-stressed form may also rest on that form's faces (n1, n3,
    // n5 is one of them, not a Table 2 face); a triple of neither is still refused
    let cables = |face| PlantConfig {
        string_law: StringLaw::TensionOnly,
        rest_face: Some(face),
        ..Default::default()
    };
    assert!(Plant::new(Robot::paper(), cables([0, 2, 4])).is_ok());
    assert!(matches!(
        Plant::new(
            Robot::paper(),
            PlantConfig {
                preload_pose: Some(PreloadPose::Table2),
                ..cables([0, 2, 4])
            }
        ),
        Err(PlantError::UnknownRestFace { .. })
    ));
    // the faces they list are the form's, the only ones such a robot can rest on
    let e = Plant::new(Robot::paper(), cables([0, 1, 2])).unwrap_err();
    assert!(
        matches!(e, PlantError::RestFaceNotOnRelaxedForm { ref valid, .. } if valid.len() == 20),
        "{e}"
    );
    assert!(e.to_string().contains("n1,n3,n5"), "{e}");
    // and a Table 2 face that is not one of the form's is refused as such, not replaced
    // silently by the form's nearest (which only the default face is)
    let e = Plant::new(Robot::paper(), cables([0, 1, 8])).unwrap_err();
    assert!(
        matches!(e, PlantError::RestFaceNotOnRelaxedForm { face: [0, 1, 8], ref valid } if valid.len() == 20),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("n1,n2,n9 is not a face of the self-stressed form"),
        "{e}"
    );
    assert!(Plant::new(Robot::paper(), cables([4, 10, 11])).is_err());
    assert!(
        cfg_err(|c| c.rest_face = Some([0, 1, 12]))
            .to_string()
            .contains("out of range")
    );
}

#[test]
fn bad_commands_are_refused_and_nothing_is_applied() {
    let mut p = settled();
    let ok = BankCommand {
        target_length_m: [0.2; 6],
    };
    p.apply_command(&ok).unwrap();
    for bad in [f32::NAN, f32::INFINITY, 0.17, 0.27] {
        let mut c = ok;
        c.target_length_m[3] = 0.25;
        c.target_length_m[4] = bad;
        let e = p.apply_command(&c).unwrap_err();
        assert_eq!(e.bar, 4);
        assert!(e.to_string().contains("L5"), "{e}");
        assert_eq!(
            sixbar_hal::Error::kind(&e),
            sixbar_hal::ErrorKind::InvalidCommand
        );
    }
    assert_eq!(p.commands_rejected(), 4);
    p.advance(500_000);
    let s = p.snapshot();
    assert!(
        s.actuator_targets_m
            .iter()
            .all(|&t| (t - 0.2f32 as f64).abs() < 1e-12),
        "{:?}",
        s.actuator_targets_m
    );
    // f32 rounding of the stroke ends is accepted (clamped)
    p.apply_command(&BankCommand {
        target_length_m: [0.18, 0.26, 0.18, 0.26, 0.18, 0.26],
    })
    .unwrap();
}

// ---- actuators, bars, determinism, sensors --------------------------------------------------

#[test]
fn servo_tracks_with_one_period_lag_and_respects_its_speed_limit() {
    let mut p = settled();
    // a step within the speed limit (40 um in 1 ms): reached at the end of the next period
    p.apply_command(&BankCommand {
        target_length_m: [0.18004, 0.18, 0.18, 0.18, 0.18, 0.18],
    })
    .unwrap();
    p.advance(1000);
    assert!((p.snapshot().bar_lengths_m[0] - 0.18004f32 as f64).abs() < 1e-9);
    // a full-stroke step: limited to 50 mm/s
    p.apply_command(&BankCommand {
        target_length_m: [0.18004, 0.26, 0.18, 0.18, 0.18, 0.18],
    })
    .unwrap();
    let mut prev = p.snapshot().bar_lengths_m[1];
    for _ in 0..100 {
        p.advance(1000);
        let l = p.snapshot().bar_lengths_m[1];
        assert!(l - prev <= 0.05 * 1e-3 + 1e-12, "{} m in 1 ms", l - prev);
        prev = l;
    }
    assert!((prev - 0.185).abs() < 1e-6, "100 ms at 50 mm/s: {prev}");
    let r = p.readings();
    assert!(r.actuators[1].status.has(Status::MOVING | Status::HOMED));
    assert!(r.actuators[2].status.has(Status::AT_MIN_STOP));
    p.advance(2_000_000);
    let r = p.readings();
    assert!(r.actuators[1].status.has(Status::AT_MAX_STOP));
    assert!(!r.actuators[1].status.has(Status::MOVING));
    assert!((r.actuators[1].length_m - 0.26).abs() < 1e-6);
}

#[test]
fn bar_lengths_hold_over_60_s() {
    let mut p = settled();
    let mut worst: f64 = 0.0;
    let mut tracking: f64 = 0.0;
    run_table4(&mut p, 60.0, false, |p| {
        let s = p.snapshot();
        worst = worst.max(s.bar_length_error_m);
        for k in 0..6 {
            tracking = tracking.max((s.bar_lengths_m[k] - s.actuator_targets_m[k]).abs());
        }
    });
    eprintln!("60 s: bar length error {worst:e} m, servo tracking error {tracking:e} m");
    assert!(worst < 1e-12, "bar length error {worst:e} m");
}

#[test]
fn same_inputs_give_the_same_bits() {
    let run = || {
        let mut p = settled();
        let mut snaps = Vec::new();
        run_table4(&mut p, 2.0, false, |p| snaps.push(p.snapshot()));
        (snaps, p.readings())
    };
    let (a, ra) = run();
    let (b, rb) = run();
    assert_eq!(a, b);
    assert_eq!(ra, rb);
    // a clone continues identically
    let mut p = settled();
    run_table4(&mut p, 0.5, false, |_| {});
    let mut q = p.clone();
    p.advance(300_000);
    q.advance(300_000);
    assert_eq!(p.snapshot(), q.snapshot());
}

#[test]
fn readings_report_lengths_contacts_and_a_level_imu_at_rest() {
    let p = settled();
    let r = p.readings();
    assert_eq!(r.time_us, 0);
    assert_eq!(r.ground_contact, (1 << 4) | (1 << 10) | (1 << 11));
    for a in &r.actuators {
        assert!((a.length_m - 0.18).abs() < 1e-6);
        assert!(a.status.has(Status::HOMED | Status::AT_MIN_STOP));
        assert!(a.status.fault().is_none());
    }
    let q = r.imu.orientation_wxyz;
    let norm = q.iter().map(|c| c * c).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-6);
    // at rest the accelerometer reads +g along world up, i.e. |f| = g, and no rotation
    let f = r.imu.specific_force_m_s2;
    assert!(
        ((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() - 9.81).abs() < 0.02,
        "{f:?}"
    );
    assert!(r.imu.angular_rate_rad_s.iter().all(|w| w.abs() < 1e-4));
    // world up in the body frame: the body is rolled onto the rest face, so up is not body z
    let qv = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0] as f64,
        q[1] as f64,
        q[2] as f64,
        q[3] as f64,
    ));
    let up_body = qv.inverse() * V3::z();
    let fb = V3::new(f[0] as f64, f[1] as f64, f[2] as f64) / 9.81;
    assert!((up_body - fb).norm() < 3e-3, "{up_body:?} vs {fb:?}");
}

#[test]
fn the_imu_follows_a_rigid_rotation() {
    // weightless, no ground: spin the settled shape about z and read the rate back
    let cfg = PlantConfig {
        ground: None,
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    p.settle();
    let w = 0.5;
    let s = p.snapshot();
    let c = V3::from(s.com_m);
    let v: [[f64; 3]; 12] = core::array::from_fn(|i| {
        let u = V3::z().cross(&(V3::from(s.nodes_m[i]) - c)) * w;
        [u.x, u.y, u.z]
    });
    let mut p2 = p.clone();
    p2.set_state(&s.nodes_m, &v).unwrap();
    let r = p2.readings();
    let q = r.imu.orientation_wxyz;
    let qv = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        q[0] as f64,
        q[1] as f64,
        q[2] as f64,
        q[3] as f64,
    ));
    let rate_world = qv
        * V3::new(
            r.imu.angular_rate_rad_s[0] as f64,
            r.imu.angular_rate_rad_s[1] as f64,
            r.imu.angular_rate_rad_s[2] as f64,
        );
    assert!((rate_world - V3::z() * w).norm() < 1e-5, "{rate_world:?}");
}

#[test]
fn tension_only_strings_with_the_table2_preload_go_slack() {
    let cfg = PlantConfig {
        string_law: StringLaw::TensionOnly,
        preload_pose: Some(PreloadPose::Table2),
        settle_max_s: 2.0,
        ..Default::default()
    };
    let mut p = Plant::new(Robot::paper(), cfg).unwrap();
    let r = p.settle();
    let s = p.snapshot();
    assert!(s.string_tensions_n.iter().all(|&t| t >= 0.0));
    for (t, slack) in s.string_tensions_n.iter().zip(&s.string_slack) {
        if *slack {
            assert_eq!(*t, 0.0);
        }
    }
    // Table 3's prestress is lost in the relaxation: the cable net has no stiffness and the
    // robot sags far below the bidirectional one's 107 mm
    assert!(r.com_height_m < 0.09, "{}", r.com_height_m);
}

#[test]
fn tension_only_cables_prestressed_in_the_self_stressed_form_stand() {
    let cfg = PlantConfig {
        string_law: StringLaw::TensionOnly,
        ..Default::default()
    };
    assert_eq!(cfg.preload_pose(), PreloadPose::SelfStressed);
    let robot = Robot::paper();
    let l = robot.params().bar_length_m;
    let mut p = Plant::new(robot, cfg).unwrap();
    let r = p.settle();
    assert!(r.converged, "{r:?}");
    let s = p.snapshot();
    // every cable taut, tensions around the 10 N preload (gravity loads the lower ones)
    assert!(
        s.string_slack.iter().all(|&slack| !slack),
        "{:?}",
        s.string_tensions_n
    );
    let (lo, hi) = s
        .string_tensions_n
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    assert!(lo > 2.0 && hi < 20.0, "tensions {lo}..{hi} N");
    // the self-stressed form: pair spacing d = l/2 (sagging a few mm under its weight)
    for d in r.bar_pair_spacing_m {
        assert!((d - 0.5 * l).abs() < 0.01, "spacing {d}");
    }
    // it stands on a face of its own hull (the requested n5, n11, n12 is not one in this
    // form), all three nodes down, COM near the form's inscribed height, not collapsed
    assert_ne!(r.placed_face, r.rest_face);
    assert!(r.contact_nodes.len() >= 3, "{:?}", r.contact_nodes);
    assert!(r.com_height_m > 0.08, "{}", r.com_height_m);
    assert!(r.settle_time_s < 2.0, "{}", r.settle_time_s);
    // and stays put
    let com0 = s.com_m;
    p.advance(2_000_000);
    let com1 = p.snapshot().com_m;
    let moved = (0..3)
        .map(|k| (com1[k] - com0[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(moved < 1e-5, "crept {moved} m");
}

// ---- bar-bar contact -------------------------------------------------------------------------

fn weightless(bars: Vec<BarSpec>, x: Vec<V3>) -> World {
    let cfg = WorldConfig {
        gravity_m_s2: V3::zeros(),
        string_law: StringLaw::Bidirectional,
        actuator: ActuatorParams::default(),
        ground: None,
        bar_contact: Some(ContactParams::BAR),
        friction: FrictionParams::default(),
        static_mu: 0.9,
        dynamic_mu: 0.7,
        solver_iterations: 8,
        dt_s: 1e-3,
    };
    World::new(bars, vec![], x, cfg).unwrap()
}

const FREE: BarSpec = BarSpec {
    mass_kg: 0.15,
    min_length_m: 0.18,
    max_length_m: 0.26,
    radius_m: 0.01,
    fixed: false,
};
const POST: BarSpec = BarSpec {
    mass_kg: 1.0,
    min_length_m: 0.2,
    max_length_m: 0.2,
    radius_m: 0.01,
    fixed: true,
};

fn axis_distance(w: &World, a: usize, b: usize) -> f64 {
    let x = w.positions();
    let (_, _, p, q) =
        sixbar_plant::world::closest_segments(&x[2 * a], &x[2 * a + 1], &x[2 * b], &x[2 * b + 1]);
    (p - q).norm()
}

#[test]
fn a_bar_extended_between_two_posts_stops_at_the_sum_of_radii() {
    // bar A along x between fixed posts at x = +-0.111 (1 mm clear of its end caps)
    let x = vec![
        V3::new(-0.09, 0.0, 0.5),
        V3::new(0.09, 0.0, 0.5),
        V3::new(0.111, 0.0, 0.4),
        V3::new(0.111, 0.0, 0.6),
        V3::new(-0.111, 0.0, 0.4),
        V3::new(-0.111, 0.0, 0.6),
    ];
    let mut w = weightless(vec![FREE, POST, POST], x);
    w.set_target(0, 0.26);
    let mut closest: f64 = 1.0;
    let mut saw_limit = false;
    for _ in 0..400 {
        w.step_period(1e-3, 1);
        closest = closest
            .min(axis_distance(&w, 0, 1))
            .min(axis_distance(&w, 0, 2));
        saw_limit |= w.actuators()[0].saturated_in_period;
    }
    let a = w.actuators()[0];
    // jammed: the end caps touch the posts 1 mm further out each, at 182 mm; it pushes on both
    // posts with the actuator's force limit (400 N: 0.25 mm contact deflection each)
    assert!(
        a.length_m > 0.182 && a.length_m < 0.182 + 0.6e-3,
        "length {}",
        a.length_m
    );
    assert!(saw_limit, "the force limit was reached");
    assert!(
        closest > 0.02 - 0.3e-3,
        "axes {closest} m apart, radii sum 0.02 m"
    );
    assert!(closest < 0.02, "in contact");
    // held at the limit longer than 0.2 s: an over-force fault, the bar then holds
    assert_eq!(a.fault, Some(sixbar_hal::ErrorKind::OverForce));
    w.reset_faults();
    assert_eq!(w.actuators()[0].fault, None);
}

#[test]
fn colliding_bars_do_not_pass_through_each_other() {
    // A along x falls at 1 m/s onto B along y, 45 mm below (no gravity, no ground)
    let x = vec![
        V3::new(-0.09, 0.0, 0.5),
        V3::new(0.09, 0.0, 0.5),
        V3::new(0.0, -0.09, 0.455),
        V3::new(0.0, 0.09, 0.455),
    ];
    let v = vec![
        V3::new(0.0, 0.0, -1.0),
        V3::new(0.0, 0.0, -1.0),
        V3::zeros(),
        V3::zeros(),
    ];
    let mut w = weightless(vec![FREE, FREE], x.clone());
    w.set_state(&x, &v);
    let p0 = (w.velocities()[0] + w.velocities()[1] + w.velocities()[2] + w.velocities()[3])
        * (0.15 / 2.0);
    let mut closest: f64 = 1.0;
    for _ in 0..100 {
        w.step_period(1e-3, 1);
        closest = closest.min(axis_distance(&w, 0, 1));
    }
    assert!(closest > 0.02 - 1e-3, "axes {closest} m apart");
    let p1 = (w.velocities()[0] + w.velocities()[1] + w.velocities()[2] + w.velocities()[3])
        * (0.15 / 2.0);
    assert!((p1 - p0).norm() < 1e-12, "momentum {p0:?} -> {p1:?}");
    // A ends above B, moving apart or together, never below
    assert!(w.positions()[0].z > w.positions()[2].z);
    assert!(w.bar_contacts().len() <= 1);
}

/// Bar A (free, held at 0.2 m) across two fixed horizontal posts 1 m long along x, gravity
/// tilted by `tilt_rad` towards +x (along the posts), stepped at the default 0.125 ms: A's
/// displacement along x (m) after each of `samples` spans of `span_s`.
fn bar_on_posts(tilt_rad: f64, span_s: f64, samples: usize) -> Vec<f64> {
    // the posts' axes at z = 0.4, A's 20 mm above them
    let z = 0.42;
    let x = vec![
        V3::new(0.0, -0.1, z),
        V3::new(0.0, 0.1, z),
        V3::new(-0.5, -0.06, 0.4),
        V3::new(0.5, -0.06, 0.4),
        V3::new(-0.5, 0.06, 0.4),
        V3::new(0.5, 0.06, 0.4),
    ];
    let held = BarSpec {
        min_length_m: 0.2,
        max_length_m: 0.2,
        ..FREE
    };
    let post = BarSpec {
        min_length_m: 1.0,
        max_length_m: 1.0,
        ..POST
    };
    let mut w = weightless(vec![held, post, post], x);
    w.config_mut().dt_s = 1.25e-4;
    // come to rest on the posts under vertical gravity, then tilt it
    w.config_mut().gravity_m_s2 = V3::new(0.0, 0.0, -9.81);
    for _ in 0..200 {
        w.step_period(1e-3, 8);
    }
    w.config_mut().gravity_m_s2 = V3::new(tilt_rad.sin(), 0.0, -tilt_rad.cos()) * 9.81;
    let x0 = w.positions()[0].x;
    let periods = (span_s * 1e3).round() as usize;
    (0..samples)
        .map(|_| {
            for _ in 0..periods {
                w.step_period(1e-3, 8);
            }
            assert_eq!(w.bar_contacts().len(), 2, "A rests on both posts");
            w.positions()[0].x - x0
        })
        .collect()
}

#[test]
fn a_bar_resting_on_two_bars_sticks_below_the_friction_angle_and_slides_above_it() {
    // bar-bar friction 0.3: friction angle atan(0.3) = 16.7 deg
    let mu: f64 = FrictionParams::default().bar_bar_mu;
    for tilt_deg in [5.0f64, 10.0, 15.0] {
        let d = bar_on_posts(tilt_deg.to_radians(), 1.0, 4);
        eprintln!("{tilt_deg} deg: {d:?}");
        // held by the stiction spring: within its largest deformation, no creep once loaded
        assert!(d[3].abs() < 5e-5, "{tilt_deg} deg: moved {} m", d[3]);
        assert!(
            (d[3] - d[0]).abs() < 1e-7,
            "{tilt_deg} deg: crept {} m from 1 s to 4 s",
            d[3] - d[0]
        );
    }
    for tilt_deg in [25.0f64, 35.0] {
        let t = tilt_deg.to_radians();
        let d = bar_on_posts(t, 0.2, 1);
        // slides from rest: x = a t^2 / 2, a = g (sin t - mu cos t)
        let expected = 0.5 * 9.81 * (t.sin() - mu * t.cos()) * 0.04;
        assert!(
            (d[0] / expected - 1.0).abs() < 0.02,
            "{tilt_deg} deg: moved {} m in 0.2 s, expected {expected} m",
            d[0]
        );
    }
}

// ---- lockstep and the HAL ---------------------------------------------------------------------

#[test]
fn the_plant_is_an_actuator_bank_and_lockstep_counts_refusals() {
    use sixbar_hal::ActuatorBank;
    let mut p = settled();
    {
        let mut bank = sixbar_plant::PlantBank::new(&mut p);
        let r = bank.read().unwrap();
        assert_eq!(r.time_us, 0);
        bank.command(&BankCommand {
            target_length_m: [0.18005; 6],
        })
        .unwrap();
        let e = bank
            .command(&BankCommand {
                target_length_m: [1.0; 6],
            })
            .unwrap_err();
        assert_eq!(
            sixbar_hal::Error::kind(&e),
            sixbar_hal::ErrorKind::InvalidCommand
        );
    }
    // the pinned order: readings, controller, command, advance; a refusal keeps the old targets
    let mut seen = Vec::new();
    let summary = run_lockstep(
        &mut p,
        10,
        |t, r| {
            seen.push((t, r.time_us));
            if t == 5000 {
                return Ok::<_, ()>(Some(BankCommand {
                    target_length_m: [f32::NAN; 6],
                }));
            }
            Ok((t < 8000).then_some(BankCommand {
                target_length_m: [0.1801; 6],
            }))
        },
        |_| {},
    )
    .unwrap();
    assert_eq!(summary.commands_rejected, 1);
    assert!(summary.stopped_early);
    assert_eq!(summary.periods, 8);
    assert_eq!(seen.len(), 9);
    assert!(
        seen.iter()
            .enumerate()
            .all(|(i, &(t, rt))| t == i as u64 * 1000 && rt == t)
    );
    assert_eq!(p.time_us(), 8000);
    // an error from the controller side aborts the run
    let err = run_lockstep(
        &mut p,
        5,
        |_, _| Err::<Option<BankCommand>, _>("link lost"),
        |_| {},
    )
    .unwrap_err();
    assert_eq!(err, "link lost");
}

#[test]
fn brakes_hold_the_bars() {
    let mut p = settled();
    p.set_brakes(true);
    p.apply_command(&BankCommand {
        target_length_m: [0.26; 6],
    })
    .unwrap();
    p.advance(200_000);
    let r = p.readings();
    for a in &r.actuators {
        assert!((a.length_m - 0.18).abs() < 1e-6);
        assert!(a.status.has(Status::BRAKED));
    }
    p.set_brakes(false);
    p.advance(200_000);
    assert!(p.readings().actuators.iter().all(|a| a.length_m > 0.185));
}
