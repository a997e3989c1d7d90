//! A kinematic stand-in for a recorded run, for tests and for trying the tools without a
//! simulator: the Table 2 robot rolls rigidly along +x at the paper's 0.1 rev/s while its bars
//! follow Table 4 with the cubic STEP of eq. (24). No dynamics: forces are plausible shapes only.

use crate::Header;
use crate::run::Record;
use sixbar_hal::{BankCommand, BankReadings, Status};
use sixbar_model::{NODE_COUNT, Robot, STRING_COUNT};
use sixbar_msgs::{
    ActuatorCommandFrame, ControllerFault, ControllerStateCode, OperatorCode, OperatorFrame,
    SensorFrame, TelemetryFrame,
};

/// Table 4 of the paper, rows `L1..L6`, twelve 5 s windows.
pub const TABLE4: [&str; 6] = [
    "+ - 0 0 0 0 0 0 + - 0 0",
    "0 0 + - 0 0 0 0 0 0 0 0",
    "0 0 0 0 + - 0 0 + - 0 0",
    "0 0 0 0 0 0 + - 0 0 + -",
    "0 0 0 0 0 0 0 0 0 0 + -",
    "+ - 0 0 0 0 0 0 0 0 0 0",
];

/// Cubic STEP of eq. (24): `h0` before `x0`, `h1` after `x1`, a smooth cubic between.
pub fn step(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> f64 {
    if x <= x0 {
        h0
    } else if x >= x1 {
        h1
    } else {
        let u = (x - x0) / (x1 - x0);
        h0 + (h1 - h0) * u * u * (3.0 - 2.0 * u)
    }
}

/// Bar lengths of Table 4 at gait time `t` (s), for stroke `[min, max]` (m).
pub fn table4_lengths(t: f64, min_m: f64, max_m: f64) -> [f64; 6] {
    let w = ((t / 5.0).floor().max(0.0) as usize).min(11);
    let x0 = w as f64 * 5.0;
    core::array::from_fn(|bar| {
        let mark = TABLE4[bar].split_whitespace().nth(w).unwrap_or("0");
        match mark {
            "+" => step(t, x0, min_m, x0 + 5.0, max_m),
            "-" => step(t, x0, max_m, x0 + 5.0, min_m),
            _ => min_m,
        }
    })
}

/// A synthetic run of `duration_s` seconds with control period `period_us` and one telemetry
/// frame every `telemetry_every` ticks; returns the header and the records in log order.
pub fn rolling_run(duration_s: f64, period_us: u64, telemetry_every: u64) -> (Header, Vec<Record>) {
    let robot = Robot::paper();
    let p = *robot.params();
    let header = Header {
        tool: concat!("sixbar-record ", env!("CARGO_PKG_VERSION"), " (synthetic)").into(),
        source: "synthetic".into(),
        robot: p,
        gait_table: TABLE4
            .iter()
            .enumerate()
            .map(|(i, r)| format!("L{} {r}\n", i + 1))
            .collect(),
        string_law: "bidirectional".into(),
        dt_s: period_us as f64 * 1e-6,
        control_period_us: period_us,
        ..Header::default()
    };
    let radius = crate::metrics::rolling_radius_m(&p);
    let omega = 2.0 * std::f64::consts::PI * 0.1;
    let weight_n = 6.0 * p.bar_mass_kg * p.gravity_m_per_s2;
    let nodes0 = robot.nodes();
    let ticks = (duration_s * 1e6 / period_us as f64).round() as u64;
    let mut records = vec![Record::Operator {
        time_us: 0,
        frame: OperatorFrame::new(1, 1, OperatorCode::Start),
        accepted: true,
    }];
    let mut prev_pos: Option<[[f64; 3]; NODE_COUNT]> = None;
    for tick in 0..=ticks {
        let time_us = tick * period_us;
        let t = time_us as f64 * 1e-6;
        let theta = omega * t;
        let (s, c) = theta.sin_cos();
        let mut pos = [[0.0; 3]; NODE_COUNT];
        for (i, out) in pos.iter_mut().enumerate() {
            let (x, y, z) = (nodes0[(0, i)], nodes0[(1, i)], nodes0[(2, i)]);
            // rotation about +y by theta rolls the body towards +x
            *out = [
                c * x + s * z + radius * theta,
                y + 0.002 * t,
                -s * x + c * z,
            ];
        }
        let zmin = pos.iter().map(|n| n[2]).fold(f64::INFINITY, f64::min);
        for n in &mut pos {
            n[2] -= zmin - p.bar_radius_m;
        }
        let contact: u16 = (0..NODE_COUNT)
            .filter(|&i| pos[i][2] < p.bar_radius_m + 0.01)
            .fold(0, |m, i| m | 1 << i);
        let lengths = table4_lengths(t, p.bar_length_m, p.bar_max_length_m);
        let mut readings = BankReadings {
            time_us,
            ground_contact: contact,
            ..BankReadings::default()
        };
        for (b, a) in readings.actuators.iter_mut().enumerate() {
            a.length_m = lengths[b] as f32;
            a.force_n = (20.0 + 5.0 * (theta + b as f64).sin()) as f32;
            a.status = Status(Status::HOMED);
        }
        let seq = tick + 1;
        records.push(Record::Sensor(SensorFrame::new(2, seq, tick, &readings)));
        let command = BankCommand {
            target_length_m: lengths.map(|l| l as f32),
        };
        records.push(Record::Command(
            ActuatorCommandFrame::track(1, seq, tick, time_us, period_us as u32, &command)
                .with_state(ControllerStateCode::Running, ControllerFault::None),
        ));
        if tick % telemetry_every.max(1) == 0 {
            let mut f = TelemetryFrame::new(2, tick / telemetry_every.max(1) + 1);
            f.time_us = time_us;
            f.answers_sequence = tick;
            f.commands_applied = tick;
            f.node_position_m = pos;
            if let Some(prev) = prev_pos {
                let dt = (period_us * telemetry_every.max(1)) as f64 * 1e-6;
                for i in 0..NODE_COUNT {
                    f.node_velocity_m_s[i] =
                        core::array::from_fn(|k| (pos[i][k] - prev[i][k]) / dt);
                }
            }
            prev_pos = Some(pos);
            for k in 0..3 {
                f.center_of_mass_m[k] = pos.iter().map(|n| n[k]).sum::<f64>() / NODE_COUNT as f64;
                f.center_of_mass_velocity_m_s[k] =
                    f.node_velocity_m_s.iter().map(|v| v[k]).sum::<f64>() / NODE_COUNT as f64;
            }
            f.string_tension_n = core::array::from_fn(|k| {
                10.0 + 3.0 * (theta * 2.0 + k as f64 / STRING_COUNT as f64).sin()
            });
            let touching = contact.count_ones().max(1) as f64;
            for i in 0..NODE_COUNT {
                if contact & (1 << i) != 0 {
                    f.contact_normal_n[i] = weight_n / touching;
                    f.contact_friction_n[i] = [0.1, 0.0, 0.0];
                }
            }
            f.bar_length_m = lengths;
            f.actuator_force_n = readings.actuators.map(|a| f64::from(a.force_n));
            f.ground_contact = contact;
            records.push(Record::Telemetry(Box::new(f)));
        }
    }
    (header, records)
}
