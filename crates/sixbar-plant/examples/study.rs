//! Studies of Table 4 in the plant, behind the figures of `docs/plant.md`:
//!
//! * `cargo run --release -p sixbar-plant --example study -- faces DT_S` : metrics and the
//!   sequence of resting faces for one physics step;
//! * `... -- mirror SECONDS` : Table 4 against its mirror image (L1 <-> L2), COM error per
//!   second, beside the error of a twin run that differs only by rounding (translated 1 nm);
//! * `... -- translate DX_M` : the same run translated by DX (pure rounding change), final COM;
//! * `... -- halving DT_S SECONDS [RATIO] [explicit]` : Table 4 at `DT` and `DT/RATIO` (default
//!   2) side by side, the COM gap and the resting face of each every half second (where and how
//!   fast two steps part);
//! * `... -- ensemble DT_S [K C S]` : 60 s of Table 4 for nine robots whose friction
//!   coefficients or bar mass differ from the paper's by 0.1-0.2 %: mean, spread and range of the
//!   distance (how well-conditioned the 60 s displacement is, and what a step converges to in
//!   distribution); optionally with the ground stiffness, the ground damping and the stiction
//!   deformation scaled by K, C and S (how much the result depends on the contact model), and
//!   with `explicit` the explicit friction direction (`FrictionParams::implicit_direction` off;
//!   every mode uses the plant's default, the implicit direction, otherwise);
//! * `... -- feet DT_S [SECONDS] [explicit]` : Table 4 at `DT` and `DT/8` side by side, the
//!   ground contacts' stick/slip state every 50 ms and, per node, how often it switched and how
//!   far it slid (the stick-slip chatter of a coarse step, `docs/plant.md`).

use sixbar_hal::BankCommand;
use sixbar_model::{NODE_COUNT, Robot, RobotParams};
use sixbar_plant::ensemble::{Spread, perturbed_params};
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder};
use sixbar_plant::world::step;
use sixbar_plant::{ContactParams, Plant, PlantConfig, face_name};

const T4: [&str; 6] = [
    "+-000000+-00",
    "00+-00000000",
    "0000+-00+-00",
    "000000+-00+-",
    "0000000000+-",
    "+-0000000000",
];

/// Table 4 with the STEP profile of eq. 24 at gait time `t` (s).
fn table4(t: f64, swap_l1_l2: bool) -> BankCommand {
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

fn settled(dt: f64) -> Plant {
    settled_with(dt, PlantConfig::default().friction.implicit_direction)
}

fn settled_with(dt: f64, implicit_direction: bool) -> Plant {
    let mut cfg = PlantConfig {
        dt_s: dt,
        ..Default::default()
    };
    cfg.friction.implicit_direction = implicit_direction;
    let mut p = Plant::new(Robot::paper(), cfg).expect("valid step");
    p.settle();
    p
}

/// The metrics of 60 s of Table 4 from the settled plant `p`.
fn table4_60s(p: &mut Plant) -> LocomotionMetrics {
    let mut m = MetricsRecorder::new(p.robot().params());
    m.record(&p.snapshot());
    for i in 0..60_000u64 {
        p.apply_command(&table4(i as f64 * 1e-3, false))
            .expect("in stroke");
        p.advance(1000);
        m.record(&p.snapshot());
    }
    m.finish()
}

fn faces(dt: f64) {
    let r = table4_60s(&mut settled(dt));
    let seq: Vec<String> = r.faces_visited.iter().map(face_name).collect();
    println!(
        "dt = {dt} s: D = {:.4} m at {:.1} deg, path {:.3} m, {} tip-overs, peak contact/string/actuator {:.0}/{:.0}/{:.0} N",
        r.distance_m,
        r.direction_deg,
        r.path_length_m,
        r.tip_overs,
        r.peak_contact_force_n,
        r.peak_string_tension_n,
        r.peak_actuator_force_n
    );
    println!("faces: {}", seq.join(" "));
}

fn mirror(seconds: f64) {
    // the twin: the same run translated by 1e-9 m in x, which changes nothing but the rounding
    const TWIN_DX_M: f64 = 1e-9;
    let run = |swap: bool, dx: f64| {
        let mut p = settled(PlantConfig::default().dt_s);
        p.translate_horizontally(dx, 0.0);
        let mut com = Vec::new();
        for i in 0..(seconds * 1000.0) as u64 {
            p.apply_command(&table4(i as f64 * 1e-3, swap))
                .expect("in stroke");
            p.advance(1000);
            if (i + 1) % 1000 == 0 {
                com.push(p.snapshot().com_m);
            }
        }
        com
    };
    let (a, b, c) = (run(false, 0.0), run(true, 0.0), run(false, TWIN_DX_M));
    for (i, ((x, y), z)) in a.iter().zip(&b).zip(&c).enumerate() {
        let err = ((x[0] + y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
        let twin =
            ((x[0] - (z[0] - TWIN_DX_M)).powi(2) + (x[1] - z[1]).powi(2) + (x[2] - z[2]).powi(2))
                .sqrt();
        println!(
            "t = {:>3} s: COM {:+.6} {:+.6} {:.6}, mirror error {err:.2e} m, rounding twin {twin:.2e} m",
            i + 1,
            x[0],
            x[1],
            x[2]
        );
    }
}

fn translate(dx: f64) {
    let mut p = settled(PlantConfig::default().dt_s);
    p.translate_horizontally(dx, 0.0);
    for i in 0..60_000u64 {
        p.apply_command(&table4(i as f64 * 1e-3, false))
            .expect("in stroke");
        p.advance(1000);
    }
    let c = p.snapshot().com_m;
    println!(
        "translated by {dx} m: final COM ({:.6}, {:.6}, {:.6})",
        c[0] - dx,
        c[1],
        c[2]
    );
}

fn ensemble(dt: f64, [k, c, s]: [f64; 3], implicit_direction: bool) {
    let mut cfg = PlantConfig {
        dt_s: dt,
        ..Default::default()
    };
    let g = ContactParams::GROUND;
    cfg.ground = Some(ContactParams {
        stiffness: g.stiffness * k,
        max_damping_n_s_per_m: g.max_damping_n_s_per_m * c,
        ..g
    });
    cfg.friction.stiction_deformation_m *= s;
    cfg.friction.implicit_direction = implicit_direction;
    let mut d = Vec::new();
    for (name, params) in perturbed_params(&RobotParams::default()) {
        let mut p = Plant::new(Robot::new(params).expect("valid perturbed robot"), cfg)
            .expect("valid configuration");
        p.settle();
        let r = table4_60s(&mut p);
        println!(
            "{name:>12}: D = {:.4} m at {:.1} deg, {} tip-overs, peak contact {:.1} N",
            r.distance_m, r.direction_deg, r.tip_overs, r.peak_contact_force_n
        );
        d.push(r.distance_m);
    }
    let spread = Spread::of(&d).expect("finite distances");
    println!(
        "dt = {dt} s, ground stiffness x {k}, damping x {c}, stiction deformation x {s}, implicit friction direction {implicit_direction}: D (m) {spread}"
    );
}

fn halving(dt: f64, seconds: f64, ratio: f64, implicit_direction: bool) {
    let (mut a, mut b) = (
        settled_with(dt, implicit_direction),
        settled_with(dt / ratio, implicit_direction),
    );
    let (mut ma, mut mb) = (
        MetricsRecorder::new(a.robot().params()),
        MetricsRecorder::new(b.robot().params()),
    );
    for i in 0..(seconds * 1000.0) as u64 {
        let cmd = table4(i as f64 * 1e-3, false);
        for (p, m) in [(&mut a, &mut ma), (&mut b, &mut mb)] {
            p.apply_command(&cmd).expect("in stroke");
            p.advance(1000);
            m.record(&p.snapshot());
        }
        if (i + 1) % 500 == 0 {
            let (ca, cb) = (a.snapshot().com_m, b.snapshot().com_m);
            let gap = ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2)).sqrt();
            println!(
                "t = {:>5.1} s: COM ({:+.5}, {:+.5}) vs ({:+.5}, {:+.5}), gap {gap:.2e} m, tips {} vs {}",
                (i + 1) as f64 * 1e-3,
                ca[0],
                ca[1],
                cb[0],
                cb[1],
                ma.clone().finish().tip_overs,
                mb.clone().finish().tip_overs,
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let num = |i: usize, default: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(default);
    // every mode's step defaults to the plant's (0.125 ms)
    let dt0 = PlantConfig::default().dt_s;
    match args.get(1).map(String::as_str) {
        Some("faces") => faces(num(2, dt0)),
        Some("mirror") => mirror(num(2, 30.0)),
        Some("translate") => translate(num(2, 0.5)),
        Some("halving") => halving(
            num(2, dt0),
            num(3, 60.0),
            num(4, 2.0),
            !args.iter().any(|a| a == "explicit"),
        ),
        Some("ensemble") => ensemble(
            num(2, dt0),
            [num(3, 1.0), num(4, 1.0), num(5, 1.0)],
            !args.iter().any(|a| a == "explicit"),
        ),
        Some("feet") => feet(
            num(2, dt0),
            num(3, 1.0),
            !args.iter().any(|a| a == "explicit"),
        ),
        _ => eprintln!(
            "usage: study faces [DT_S] | mirror [SECONDS] | translate [DX_M] | halving [DT_S] [SECONDS] [RATIO] [explicit] | ensemble [DT_S] [K C S] [explicit] | feet [DT_S] [SECONDS] [explicit]"
        ),
    }
}

/// Per node: stick/slip switches seen at the control-period samples and the distance slid.
#[derive(Clone, Copy, Default)]
struct FootLog {
    sticking: Option<bool>,
    switches: u32,
    slid_m: f64,
    last_xy: Option<[f64; 2]>,
}

fn feet(dt: f64, seconds: f64, implicit_direction: bool) {
    let mut runs = [
        (
            settled_with(dt, implicit_direction),
            [FootLog::default(); NODE_COUNT],
        ),
        (
            settled_with(dt / 8.0, implicit_direction),
            [FootLog::default(); NODE_COUNT],
        ),
    ];
    println!(
        "A: dt = {dt} s, B: dt = {} s; S sticking, s sliding (slip speed mm/s)",
        dt / 8.0
    );
    for i in 0..(seconds * 1000.0) as u64 {
        let cmd = table4(i as f64 * 1e-3, false);
        for (tag, (p, log)) in ["A", "B"].iter().zip(runs.iter_mut()) {
            p.apply_command(&cmd).expect("in stroke");
            p.advance(1000);
            let s = p.snapshot();
            let mut line = format!(
                "t = {:.2} s {tag}: COM x {:+.5} m",
                (i + 1) as f64 * 1e-3,
                s.com_m[0]
            );
            for (n, f) in log.iter_mut().enumerate() {
                let xy = [s.nodes_m[n][0], s.nodes_m[n][1]];
                if s.ground_contact & (1 << n) == 0 {
                    *f = FootLog {
                        last_xy: None,
                        sticking: None,
                        ..*f
                    };
                    continue;
                }
                let sticking = p.world().node_contacts()[n].anchor.is_some();
                if f.sticking.is_some_and(|was| was != sticking) {
                    f.switches += 1;
                }
                if let Some(prev) = f.last_xy {
                    f.slid_m += (xy[0] - prev[0]).hypot(xy[1] - prev[1]);
                }
                f.sticking = Some(sticking);
                f.last_xy = Some(xy);
                let v = s.velocities_m_s[n];
                line += &format!(
                    " n{}{}({:.1})",
                    n + 1,
                    if sticking { 'S' } else { 's' },
                    1e3 * v[0].hypot(v[1])
                );
            }
            if (i + 1) % 50 == 0 {
                println!("{line}");
            }
        }
    }
    for (tag, (_, log)) in ["A", "B"].iter().zip(runs.iter()) {
        let mut line = format!("{tag}: switches/slid (mm)");
        for (n, f) in log.iter().enumerate() {
            if f.switches > 0 || f.slid_m > 0.0 {
                line += &format!(" n{} {}/{:.2}", n + 1, f.switches, 1e3 * f.slid_m);
            }
        }
        println!("{line}");
    }
}
