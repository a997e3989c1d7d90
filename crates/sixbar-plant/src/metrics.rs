//! Locomotion metrics of the paper's section 3.2, measured from a run, and the paper's claimed
//! figures for comparison.
//!
//! Feed a [`MetricsRecorder`] one [`Snapshot`] per control period (from the gait start on);
//! [`MetricsRecorder::finish`] gives the [`LocomotionMetrics`].

use serde::Serialize;
use sixbar_hal::BAR_COUNT;
use sixbar_model::{NODE_COUNT, RobotParams};

use crate::Snapshot;

/// The figures the paper claims for Table 4 (eq. 25-33), computed by treating the robot as a
/// wheel of radius `R` that makes six revolutions in 60 s.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PaperClaims {
    /// Rolling radius `R` (eq. 25), m.
    pub rolling_radius_m: f64,
    /// Distance per cycle `D = 6 * 2 pi R` (eq. 27), m.
    pub distance_m: f64,
    /// Mean speed `D / 60 s` (eq. 27), m/s.
    pub mean_speed_m_s: f64,
    /// Body lengths per second with `BL = 2R` (eq. 29).
    pub body_lengths_per_s: f64,
    /// Bar lengths per second (eq. 30).
    pub bar_lengths_per_s: f64,
    /// Total actuator stroke `18 x 80 mm` (eq. 31), m.
    pub total_stroke_m: f64,
    /// Stroke per distance (eq. 32), m/m.
    pub stroke_per_distance: f64,
    /// Cycle duration, s.
    pub duration_s: f64,
}

/// The values printed in the paper.
pub const PAPER_CLAIMS: PaperClaims = PaperClaims {
    rolling_radius_m: 0.134_53,
    distance_m: 5.0718,
    mean_speed_m_s: 0.0845,
    body_lengths_per_s: 0.314,
    bar_lengths_per_s: 0.4696,
    total_stroke_m: 1.44,
    stroke_per_distance: 0.284,
    duration_s: 60.0,
};

/// The smallest net displacement that gives a stroke per distance (m): below it the robot did
/// not move, and the SPD is infinite.
pub const MIN_DISTANCE_FOR_SPD_M: f64 = 1e-9;

/// An `f64` that JSON writes as `null` when it is infinite (serde_json has no infinity).
fn null_is_infinite<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// Measured locomotion metrics of one run.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct LocomotionMetrics {
    /// Duration covered by the samples (s).
    pub duration_s: f64,
    /// Net horizontal displacement of the centre of mass (m, world x and y).
    pub net_displacement_m: [f64; 2],
    /// Its length (m): the distance travelled.
    pub distance_m: f64,
    /// Its direction (degrees from world +x towards +y).
    pub direction_deg: f64,
    /// Length of the horizontal centre-of-mass path, sampled every 10 ms (m).
    pub path_length_m: f64,
    /// Distance over duration (m/s).
    pub mean_speed_m_s: f64,
    /// Body length `2R` (m), `R` from eq. 25.
    pub body_length_m: f64,
    /// Mean speed in body lengths per second.
    pub body_lengths_per_s: f64,
    /// Mean speed in (retracted) bar lengths per second.
    pub bar_lengths_per_s: f64,
    /// Sum over bars of the measured length changes `sum |dL|` (m).
    pub total_stroke_m: f64,
    /// Stroke per distance (m/m); infinite if the robot did not move (net displacement under
    /// [`MIN_DISTANCE_FOR_SPD_M`]; `null` in JSON, which reads back as infinite).
    #[serde(deserialize_with = "null_is_infinite")]
    pub stroke_per_distance: f64,
    /// Changes of the resting face (the three lowest nodes), each held at least 100 ms.
    pub tip_overs: u32,
    /// Resting faces in the order visited (0-based, sorted).
    pub faces_visited: Vec<[usize; 3]>,
    /// Largest ground normal force at one node (N), of the states at the end of each control
    /// period (1 kHz; the peak over every substep is a few percent higher, 40.1 against 38.9 N
    /// in Table 4 once measured).
    pub peak_contact_force_n: f64,
    /// Largest string tension (N), sampled as the contact force.
    pub peak_string_tension_n: f64,
    /// Largest actuator force magnitude (N): of the force averaged over each control period,
    /// the actuators' sensor reading.
    pub peak_actuator_force_n: f64,
    /// Reference line of the drift: the commanded heading if given, else the net direction (deg).
    pub reference_heading_deg: f64,
    /// Largest distance of the centre-of-mass path from the straight reference line (m).
    pub lateral_drift_max_m: f64,
    /// Distance of the final position from the reference line (m, signed, left positive).
    pub lateral_drift_final_m: f64,
    /// Displacement along the reference heading (m).
    pub along_heading_m: f64,
}

/// Accumulates [`LocomotionMetrics`] from snapshots.
#[derive(Clone, Debug)]
pub struct MetricsRecorder {
    body_length_m: f64,
    bar_length_m: f64,
    heading_rad: Option<f64>,
    start: Option<(u64, [f64; 2])>,
    last: Option<(u64, [f64; 2])>,
    last_path_sample: Option<(u64, [f64; 2])>,
    path_length_m: f64,
    path: Vec<[f64; 2]>,
    last_lengths: Option<[f64; BAR_COUNT]>,
    stroke_m: f64,
    face: Option<[usize; 3]>,
    candidate: Option<([usize; 3], u64)>,
    faces: Vec<[usize; 3]>,
    tip_overs: u32,
    peak_contact: f64,
    peak_string: f64,
    peak_actuator: f64,
}

const PATH_SAMPLE_US: u64 = 10_000;
const FACE_HOLD_US: u64 = 100_000;

/// The three lowest nodes (by height, ties by index), sorted by index. One insertion pass that
/// keeps the three smallest in order: the key is a total order, so they are the first three of
/// a full sort.
fn lowest_three(nodes: &[[f64; 3]; NODE_COUNT]) -> [usize; 3] {
    let below = |a: usize, b: usize| nodes[a][2].total_cmp(&nodes[b][2]).then(a.cmp(&b)).is_lt();
    let mut f = [usize::MAX; 3];
    for i in 0..NODE_COUNT {
        if let Some(p) = f.iter().position(|&j| j == usize::MAX || below(i, j)) {
            f.copy_within(p..2, p + 1);
            f[p] = i;
        }
    }
    f.sort_unstable();
    f
}

impl MetricsRecorder {
    /// A recorder for a robot with these parameters (for `R` and the bar length).
    pub fn new(params: &RobotParams) -> Self {
        Self {
            body_length_m: 2.0 * params.node_radius_m(),
            bar_length_m: params.bar_length_m,
            heading_rad: None,
            start: None,
            last: None,
            last_path_sample: None,
            path_length_m: 0.0,
            path: Vec::new(),
            last_lengths: None,
            stroke_m: 0.0,
            face: None,
            candidate: None,
            faces: Vec::new(),
            tip_overs: 0,
            peak_contact: 0.0,
            peak_string: 0.0,
            peak_actuator: 0.0,
        }
    }

    /// Measures drift and progress against a commanded heading (rad from +x towards +y)
    /// instead of the net direction.
    pub fn with_heading(mut self, heading_rad: f64) -> Self {
        self.heading_rad = Some(heading_rad);
        self
    }

    /// Adds one sample (call once per control period).
    pub fn record(&mut self, s: &Snapshot) {
        let xy = [s.com_m[0], s.com_m[1]];
        if self.start.is_none() {
            self.start = Some((s.time_us, xy));
            self.path.push(xy);
            self.last_path_sample = Some((s.time_us, xy));
        }
        self.last = Some((s.time_us, xy));
        if let Some((t, p)) = self.last_path_sample
            && s.time_us >= t + PATH_SAMPLE_US
        {
            self.path_length_m += ((xy[0] - p[0]).powi(2) + (xy[1] - p[1]).powi(2)).sqrt();
            self.last_path_sample = Some((s.time_us, xy));
            self.path.push(xy);
        }
        if let Some(prev) = self.last_lengths {
            self.stroke_m += prev
                .iter()
                .zip(&s.bar_lengths_m)
                .map(|(a, b)| (b - a).abs())
                .sum::<f64>();
        }
        self.last_lengths = Some(s.bar_lengths_m);
        let f = lowest_three(&s.nodes_m);
        match (self.face, self.candidate) {
            (None, _) => {
                self.face = Some(f);
                self.faces.push(f);
            }
            (Some(cur), _) if cur == f => self.candidate = None,
            (Some(_), Some((c, since))) if c == f => {
                if s.time_us >= since + FACE_HOLD_US {
                    self.face = Some(f);
                    self.faces.push(f);
                    self.tip_overs += 1;
                    self.candidate = None;
                }
            }
            (Some(_), _) => self.candidate = Some((f, s.time_us)),
        }
        self.peak_contact = s
            .contact_normal_n
            .iter()
            .fold(self.peak_contact, |m, &v| m.max(v));
        self.peak_string = s
            .string_tensions_n
            .iter()
            .fold(self.peak_string, |m, &v| m.max(v));
        self.peak_actuator = s
            .actuator_forces_n
            .iter()
            .fold(self.peak_actuator, |m, &v| m.max(v.abs()));
    }

    /// The metrics of the samples so far.
    pub fn finish(&self) -> LocomotionMetrics {
        let (t0, p0) = self.start.unwrap_or((0, [0.0; 2]));
        let (t1, p1) = self.last.unwrap_or((t0, p0));
        let mut path = self.path.clone();
        if path.last() != Some(&p1) {
            path.push(p1);
        }
        // samples are in time order; a log whose aren't must not wrap (or panic)
        let duration_s = t1.saturating_sub(t0) as f64 * 1e-6;
        let d = [p1[0] - p0[0], p1[1] - p0[1]];
        let distance = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let speed = if duration_s > 0.0 {
            distance / duration_s
        } else {
            0.0
        };
        let heading = self.heading_rad.unwrap_or_else(|| {
            if distance > 0.0 {
                d[1].atan2(d[0])
            } else {
                0.0
            }
        });
        let (c, s) = (heading.cos(), heading.sin());
        let lateral = |p: &[f64; 2]| -(p[0] - p0[0]) * s + (p[1] - p0[1]) * c;
        let last_path_length = {
            let tail = self
                .last_path_sample
                .map(|(_, q)| ((p1[0] - q[0]).powi(2) + (p1[1] - q[1]).powi(2)).sqrt());
            tail.unwrap_or(0.0)
        };
        LocomotionMetrics {
            duration_s,
            net_displacement_m: d,
            distance_m: distance,
            direction_deg: d[1].atan2(d[0]).to_degrees(),
            path_length_m: self.path_length_m + last_path_length,
            mean_speed_m_s: speed,
            body_length_m: self.body_length_m,
            body_lengths_per_s: speed / self.body_length_m,
            bar_lengths_per_s: speed / self.bar_length_m,
            total_stroke_m: self.stroke_m,
            // below a nanometre the "distance" is rounding, not motion (a frictionless robot
            // that stays put: 3e-17 m), and the ratio would be a meaningless 1e15
            stroke_per_distance: if distance > MIN_DISTANCE_FOR_SPD_M {
                self.stroke_m / distance
            } else {
                f64::INFINITY
            },
            tip_overs: self.tip_overs,
            faces_visited: self.faces.clone(),
            peak_contact_force_n: self.peak_contact,
            peak_string_tension_n: self.peak_string,
            peak_actuator_force_n: self.peak_actuator,
            reference_heading_deg: heading.to_degrees(),
            lateral_drift_max_m: path.iter().map(|p| lateral(p).abs()).fold(0.0, f64::max),
            lateral_drift_final_m: lateral(&p1),
            along_heading_m: d[0] * c + d[1] * s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(t_us: u64, com: [f64; 3], lowest: [usize; 3], lengths: [f64; BAR_COUNT]) -> Snapshot {
        let mut nodes = [[0.0, 0.0, 0.1]; NODE_COUNT];
        for &i in &lowest {
            nodes[i][2] = 0.01;
        }
        Snapshot {
            time_us: t_us,
            nodes_m: nodes,
            velocities_m_s: [[0.0; 3]; NODE_COUNT],
            bar_lengths_m: lengths,
            bar_length_error_m: 0.0,
            actuator_targets_m: lengths,
            actuator_forces_n: [1.0, -7.0, 0.0, 0.0, 0.0, 0.0],
            actuator_status: [0; BAR_COUNT],
            string_tensions_n: [3.0; 24],
            string_slack: [false; 24],
            contact_normal_n: [2.0; NODE_COUNT],
            contact_friction_n: [[0.0; 3]; NODE_COUNT],
            bar_contacts: (0, 0.0),
            com_m: com,
            com_velocity_m_s: [0.0; 3],
            ground_contact: 0,
            kinetic_energy_j: 0.0,
            potential_energy_j: 0.0,
        }
    }

    #[test]
    fn straight_motion_gives_distance_speed_and_spd() {
        let p = RobotParams::default();
        let mut r = MetricsRecorder::new(&p);
        // 1 m along +y in 10 s, bar L1 stroking 0.18 -> 0.26 -> 0.18
        for i in 0..=10_000u64 {
            let t = i as f64 * 1e-3;
            let l1 = 0.18 + 0.08 * (1.0 - (t / 5.0 - 1.0).abs());
            r.record(&snap(
                i * 1000,
                [0.0, t / 10.0, 0.1],
                [4, 10, 11],
                [l1, 0.18, 0.18, 0.18, 0.18, 0.18],
            ));
        }
        let m = r.finish();
        assert!((m.duration_s - 10.0).abs() < 1e-12);
        assert!((m.distance_m - 1.0).abs() < 1e-12);
        assert!((m.direction_deg - 90.0).abs() < 1e-9);
        assert!((m.path_length_m - 1.0).abs() < 1e-9);
        assert!((m.mean_speed_m_s - 0.1).abs() < 1e-12);
        assert!((m.body_lengths_per_s - 0.1 / (2.0 * p.node_radius_m())).abs() < 1e-12);
        assert!((m.bar_lengths_per_s - 0.1 / 0.18).abs() < 1e-12);
        assert!(
            (m.total_stroke_m - 0.16).abs() < 1e-9,
            "{}",
            m.total_stroke_m
        );
        assert!((m.stroke_per_distance - 0.16).abs() < 1e-9);
        assert_eq!(m.tip_overs, 0);
        assert!(m.lateral_drift_max_m < 1e-12);
        assert_eq!(m.peak_actuator_force_n, 7.0);
        assert_eq!(m.peak_string_tension_n, 3.0);
        assert_eq!(m.peak_contact_force_n, 2.0);
    }

    #[test]
    fn drift_is_measured_against_the_heading_and_tips_need_to_hold() {
        let p = RobotParams::default();
        let mut r = MetricsRecorder::new(&p).with_heading(0.0);
        let l = [0.18; BAR_COUNT];
        // along +x with a 5 cm bulge in y; a 50 ms flicker to another face, then a real tip
        for i in 0..=1000u64 {
            let t = i as f64 / 1000.0;
            let y = 0.05 * (core::f64::consts::PI * t).sin();
            let face = match i {
                300..=349 => [4, 6, 10],
                600.. => [4, 6, 11],
                _ => [4, 10, 11],
            };
            r.record(&snap(i * 1000, [t, y, 0.1], face, l));
        }
        let m = r.finish();
        assert_eq!(m.tip_overs, 1, "the 50 ms flicker does not count");
        assert_eq!(m.faces_visited, vec![[4, 10, 11], [4, 6, 11]]);
        assert!((m.lateral_drift_max_m - 0.05).abs() < 1e-3);
        assert!(m.lateral_drift_final_m.abs() < 1e-9);
        assert!((m.along_heading_m - 1.0).abs() < 1e-12);
        assert!(m.path_length_m > 1.0);
    }

    #[test]
    fn a_robot_that_does_not_move_has_infinite_spd() {
        let mut r = MetricsRecorder::new(&RobotParams::default());
        r.record(&snap(0, [0.0; 3], [4, 10, 11], [0.18; 6]));
        r.record(&snap(1000, [0.0; 3], [4, 10, 11], [0.19; 6]));
        let m = r.finish();
        assert_eq!(m.distance_m, 0.0);
        assert!(m.stroke_per_distance.is_infinite());
        // nor does one whose centre of mass moved by rounding only
        let mut r = MetricsRecorder::new(&RobotParams::default());
        r.record(&snap(0, [0.0; 3], [4, 10, 11], [0.18; 6]));
        r.record(&snap(1000, [3e-17, 0.0, 0.0], [4, 10, 11], [0.19; 6]));
        assert!(r.finish().stroke_per_distance.is_infinite());
        // a plant report says so in JSON (`null`), and the demo reads it back
        let json = serde_json::to_value(&m).unwrap();
        assert!(json["stroke_per_distance"].is_null());
        let back: LocomotionMetrics = serde_json::from_value(json).unwrap();
        assert!(back.stroke_per_distance.is_infinite());
    }

    #[test]
    fn paper_claims_are_eq_25_to_33() {
        let p = RobotParams::default();
        let r = p.node_radius_m();
        assert!((PAPER_CLAIMS.rolling_radius_m - r).abs() < 1e-5);
        assert!((PAPER_CLAIMS.distance_m - 12.0 * core::f64::consts::PI * r).abs() < 1e-3);
        assert!((PAPER_CLAIMS.mean_speed_m_s - PAPER_CLAIMS.distance_m / 60.0).abs() < 1e-4);
        assert!((PAPER_CLAIMS.stroke_per_distance - 1.44 / PAPER_CLAIMS.distance_m).abs() < 1e-3);
    }

    #[test]
    fn lowest_three_is_the_first_three_of_a_full_sort() {
        // heights with ties, signed zeros and a spread, in many permutations
        let zs = [
            0.3, -0.0, 0.0, 0.1, 0.1, -1.0, 2.0, 0.1, 0.0, 5.0, -1.0, 0.25,
        ];
        for shift in 0..NODE_COUNT {
            for stride in [1, 5, 7, 11] {
                let nodes: [[f64; 3]; NODE_COUNT] =
                    core::array::from_fn(|i| [0.0, 0.0, zs[(shift + stride * i) % NODE_COUNT]]);
                let mut idx: [usize; NODE_COUNT] = core::array::from_fn(|i| i);
                idx.sort_by(|&a, &b| nodes[a][2].total_cmp(&nodes[b][2]).then(a.cmp(&b)));
                let mut want = [idx[0], idx[1], idx[2]];
                want.sort_unstable();
                assert_eq!(lowest_three(&nodes), want, "shift {shift} stride {stride}");
            }
        }
    }
}
