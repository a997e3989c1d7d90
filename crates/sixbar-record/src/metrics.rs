//! The locomotion metrics of the paper's section 3.2, measured from a recorded run.
//!
//! The measurement itself is the plant's [`MetricsRecorder`] (the same code that prints the
//! metrics of `sixbar simulate`), fed with snapshots rebuilt from the log's telemetry frames;
//! this module adds the figures that need the commands (the commanded stroke of eq. 31) and
//! renders the section 3.2 table beside the paper's claims.

use crate::capture::{LoggedGoal, RollingLogSetup};
use crate::format::Header;
use crate::series::RunSeries;
use serde::Serialize;
use sixbar_model::{BAR_COUNT, RobotParams, STRING_COUNT};
use sixbar_msgs::{ControllerStateCode, TelemetryFrame};
use sixbar_plant::Snapshot;
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder, PAPER_CLAIMS, PaperClaims};

/// Rolling radius of eq. (25), `R = sqrt((d/2)^2 + (l_s/2)^2)`, for the given robot.
pub fn rolling_radius_m(p: &RobotParams) -> f64 {
    p.node_radius_m()
}

/// The plant snapshot a telemetry frame carries (fields the frame lacks are zero: servo
/// targets, status, slack flags, bar-bar contacts).
pub fn snapshot_from_telemetry(t: &TelemetryFrame) -> Snapshot {
    Snapshot {
        time_us: t.time_us,
        nodes_m: t.node_position_m,
        velocities_m_s: t.node_velocity_m_s,
        bar_lengths_m: t.bar_length_m,
        bar_length_error_m: 0.0,
        actuator_targets_m: [0.0; BAR_COUNT],
        actuator_forces_n: t.actuator_force_n,
        actuator_status: [0; BAR_COUNT],
        string_tensions_n: t.string_tension_n,
        string_slack: [false; STRING_COUNT],
        contact_normal_n: t.contact_normal_n,
        contact_friction_n: t.contact_friction_n,
        bar_contacts: (0, 0.0),
        com_m: t.center_of_mass_m,
        com_velocity_m_s: t.center_of_mass_velocity_m_s,
        ground_contact: t.ground_contact,
        kinetic_energy_j: t.kinetic_energy_j,
        potential_energy_j: t.potential_energy_j,
    }
}

/// Where the reference line of the lateral drift (and "along heading") comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DriftReference {
    /// The heading recorded in the header ([`Header::metrics_heading_rad`]): what `sixbar
    /// simulate` measured against.
    Recorded,
    /// The rolling gait's goal in a log written before the heading was recorded: the same
    /// heading that `sixbar simulate` derived from it.
    RollingGoal,
    /// No heading in the log: the net direction of travel (as `sixbar simulate` without
    /// `--heading`; a log written before the heading was recorded may have had one).
    NetDirection,
}

impl DriftReference {
    /// Where the reference of a log's metrics comes from and its heading (rad), as `sixbar
    /// simulate` chose it: the recorded heading, else the direction of the rolling gait's goal,
    /// else none (the net direction of travel).
    pub fn of(h: &Header) -> (Self, Option<f64>) {
        if let Some(rad) = h.metrics_heading_rad {
            return (Self::Recorded, Some(rad));
        }
        match RollingLogSetup::from_header(h) {
            Ok(Some(setup)) => {
                let rad = match setup.goal {
                    LoggedGoal::Heading { unit } => unit[1].atan2(unit[0]),
                    LoggedGoal::Point { xy_m, .. } => xy_m[1].atan2(xy_m[0]),
                };
                (Self::RollingGoal, Some(rad))
            }
            _ => (Self::NetDirection, None),
        }
    }

    /// The reference in words, for `metrics.md`.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Recorded => "the run's heading",
            Self::RollingGoal => "the rolling gait's goal",
            Self::NetDirection => "net direction of travel: the log records no heading",
        }
    }
}

/// Section 3.2 measured from a run, from the start of the gait to the last telemetry frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// What the plant's metrics recorder measured (distance, speed, stroke from the bar
    /// lengths, tip-overs, peaks, drift).
    pub locomotion: LocomotionMetrics,
    /// Sum of |change| of the commanded lengths (m): the counterpart of eq. (31).
    pub stroke_commanded_m: f64,
    /// Commanded stroke per distance (eq. 32 with the commanded stroke).
    pub spd_commanded: f64,
    /// Revolutions per second of a wheel of radius `R` covering the distance (eq. 28).
    pub rotations_per_s: f64,
    /// Median interval of the telemetry frames measured (s): the peaks of contact force and
    /// string tension are sampled at this rate (the actuator force peak too, from the sensor
    /// frames at every control period where those were recorded).
    pub telemetry_interval_s: f64,
    /// Largest |actuator force| over the sensor frames of the gait (N), at the control rate.
    pub peak_actuator_force_sensed_n: f64,
    /// Where the drift's reference heading (`locomotion.reference_heading_deg`) comes from.
    pub drift_reference: DriftReference,
    /// The first controller fault after the gait started: seconds from the gait start and
    /// the fault's name (the bars were held from there).
    pub first_fault: Option<(f64, &'static str)>,
}

fn stroke<I: Iterator<Item = [f32; BAR_COUNT]>>(mut it: I) -> f64 {
    let Some(mut prev) = it.next() else {
        return 0.0;
    };
    let mut sum = 0.0;
    for now in it {
        sum += now
            .iter()
            .zip(prev.iter())
            .map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs())
            .sum::<f64>();
        prev = now;
    }
    sum
}

impl Metrics {
    /// Measures a run; `None` without at least two telemetry frames after the gait started.
    pub fn measure(s: &RunSeries) -> Option<Self> {
        let tel = s.gait_telemetry();
        if tel.len() < 2 {
            return None;
        }
        let (drift_reference, heading_rad) = DriftReference::of(&s.header);
        let mut rec = MetricsRecorder::new(&s.header.robot);
        if let Some(h) = heading_rad {
            rec = rec.with_heading(h);
        }
        for t in tel {
            rec.record(&snapshot_from_telemetry(t));
        }
        let locomotion = rec.finish();
        let mut intervals: Vec<u64> = tel
            .windows(2)
            .map(|w| w[1].time_us.saturating_sub(w[0].time_us))
            .collect();
        intervals.sort_unstable();
        let telemetry_interval_s = intervals
            .get(intervals.len() / 2)
            .map_or(0.0, |&us| us as f64 * 1e-6);
        let peak_actuator_force_sensed_n = s
            .gait_sensors()
            .iter()
            .flat_map(|r| r.force_n)
            .filter(|f| f.is_finite())
            .fold(0.0f64, |m, f| m.max(f64::from(f).abs()));
        let stroke_commanded_m = stroke(s.gait_commands().iter().map(|c| c.target_length_m));
        let d = locomotion.distance_m;
        let circumference = 2.0 * std::f64::consts::PI * rolling_radius_m(&s.header.robot);
        Some(Self {
            spd_commanded: if d > 0.0 {
                stroke_commanded_m / d
            } else {
                f64::INFINITY
            },
            rotations_per_s: if locomotion.duration_s > 0.0 {
                d / circumference / locomotion.duration_s
            } else {
                0.0
            },
            stroke_commanded_m,
            locomotion,
            telemetry_interval_s,
            peak_actuator_force_sensed_n,
            drift_reference,
            first_fault: s
                .gait_commands()
                .iter()
                .find(|c| c.controller_state() == ControllerStateCode::Fault)
                .map(|c| (s.controller_s(c.time_us), c.controller_fault().name())),
        })
    }

    /// The section 3.2 table as Markdown, measured beside the paper's claims, with a plain
    /// account of how they differ.
    pub fn markdown(&self) -> String {
        use std::fmt::Write as _;
        let m = &self.locomotion;
        let c: &PaperClaims = &PAPER_CLAIMS;
        let mut s = String::new();
        let ratio = |a: f64, b: f64| {
            if b != 0.0 && a.is_finite() {
                format!("{:.2}", a / b)
            } else {
                "-".into()
            }
        };
        let rows: [(&str, f64, f64, usize); 9] = [
            ("Duration (s)", m.duration_s, c.duration_s, 2),
            ("Net COM displacement D (m)", m.distance_m, c.distance_m, 4),
            ("Mean speed (m/s)", m.mean_speed_m_s, c.mean_speed_m_s, 4),
            (
                "Speed (BL/s, BL = 2R)",
                m.body_lengths_per_s,
                c.body_lengths_per_s,
                4,
            ),
            (
                "Speed (bar lengths/s)",
                m.bar_lengths_per_s,
                c.bar_lengths_per_s,
                4,
            ),
            (
                "Rotation rate (rev/s of a wheel of radius R)",
                self.rotations_per_s,
                0.1,
                4,
            ),
            (
                "Total stroke, commanded (m)",
                self.stroke_commanded_m,
                c.total_stroke_m,
                4,
            ),
            (
                "Total stroke, measured bar lengths (m)",
                m.total_stroke_m,
                c.total_stroke_m,
                4,
            ),
            (
                "Stroke per distance SPD (commanded stroke)",
                self.spd_commanded,
                c.stroke_per_distance,
                4,
            ),
        ];
        let _ = writeln!(
            s,
            "| Metric (section 3.2) | Measured | Paper | Measured / paper |"
        );
        let _ = writeln!(s, "| --- | ---: | ---: | ---: |");
        for (name, measured, claimed, digits) in rows {
            let _ = writeln!(
                s,
                "| {name} | {measured:.digits$} | {claimed:.digits$} | {} |",
                ratio(measured, claimed)
            );
        }
        let _ = writeln!(s, "\n| Measured only | Value |\n| --- | ---: |");
        let extra: [(&str, String); 11] = [
            (
                "Displacement dx, dy (m)",
                format!(
                    "{:.4}, {:.4}",
                    m.net_displacement_m[0], m.net_displacement_m[1]
                ),
            ),
            (
                "Direction of travel (deg from +x)",
                format!("{:.1}", m.direction_deg),
            ),
            ("COM path length (m)", format!("{:.4}", m.path_length_m)),
            ("Body length 2R (m)", format!("{:.4}", m.body_length_m)),
            ("Tip-overs (resting-face changes)", m.tip_overs.to_string()),
            (
                "Lateral drift, largest / final (m)",
                format!(
                    "{:.4} / {:+.4}",
                    m.lateral_drift_max_m, m.lateral_drift_final_m
                ),
            ),
            (
                "Drift reference heading (deg)",
                format!(
                    "{:.1} ({})",
                    m.reference_heading_deg,
                    self.drift_reference.describe()
                ),
            ),
            (
                "Peak ground normal force on a node (N, telemetry samples)",
                format!("{:.2}", m.peak_contact_force_n),
            ),
            (
                "Peak string tension (N, telemetry samples)",
                format!("{:.2}", m.peak_string_tension_n),
            ),
            (
                "Peak actuator force (N, every control period)",
                format!("{:.2}", self.peak_actuator_force_sensed_n),
            ),
            (
                "Telemetry sample interval (s)",
                format!("{:.3}", self.telemetry_interval_s),
            ),
        ];
        for (name, v) in extra {
            let _ = writeln!(s, "| {name} | {v} |");
        }
        if let Some((t, name)) = self.first_fault {
            let _ = writeln!(
                s,
                "| Controller fault | {name} fault at {t:.3} s; the bars were held from there |"
            );
        }
        let _ = writeln!(s, "\n{}", self.verdict());
        s
    }

    /// How the run compares with the paper, in plain words.
    pub fn verdict(&self) -> String {
        let m = &self.locomotion;
        let c = &PAPER_CLAIMS;
        let r = m.mean_speed_m_s / c.mean_speed_m_s;
        let how = if (0.9..=1.1).contains(&r) {
            "within 10% of".to_owned()
        } else if r < 1.0 {
            format!("{:.0}% of", 100.0 * r)
        } else {
            format!("{r:.2} times")
        };
        format!(
            "Over {:.1} s the centre of mass moved {:.3} m at {:.1} deg, a mean speed {how} the paper's {} m/s. \
             The paper does not measure D: it assumes the robot rolls like a wheel of radius R = {} m making \
             six revolutions per 60 s cycle without slip (D = 6 x 2 pi R = {} m); the figures here are measured \
             on the simulated centre of mass. The commanded stroke is {:.3} m (paper: 18 x 80 mm = {} m), so \
             SPD is {:.3} against the paper's {}.",
            m.duration_s,
            m.distance_m,
            m.direction_deg,
            c.mean_speed_m_s,
            c.rolling_radius_m,
            c.distance_m,
            self.stroke_commanded_m,
            c.total_stroke_m,
            self.spd_commanded,
            c.stroke_per_distance
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{Record, RunLog};
    use crate::{LogWriter, OnDamage, read_log, synthetic};

    /// A synthetic run (rolls along +x, drifts 2 mm/s towards +y) written with `header_edit`
    /// applied and read back from the file.
    fn measured(edit: impl FnOnce(&mut Header)) -> Metrics {
        let (mut header, records) = synthetic::rolling_run(10.0, 10_000, 2);
        edit(&mut header);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.log");
        let mut w = LogWriter::new(std::fs::File::create(&path).unwrap(), &header).unwrap();
        for r in &records {
            w.record(r).unwrap();
        }
        w.finish().unwrap();
        let log: RunLog = read_log::<Record>(&path, OnDamage::Stop).unwrap();
        Metrics::measure(&RunSeries::from_log(&log)).unwrap()
    }

    #[test]
    fn the_drift_is_measured_against_the_recorded_heading() {
        let net = measured(|_| {});
        assert_eq!(net.drift_reference, DriftReference::NetDirection);
        let along_x = measured(|h| h.metrics_heading_rad = Some(0.0));
        assert_eq!(along_x.drift_reference, DriftReference::Recorded);
        let l = &along_x.locomotion;
        assert_eq!(l.reference_heading_deg, 0.0);
        // against +x the drift is the 2 mm/s sideways motion: 20 mm over 10 s
        assert!(
            (l.lateral_drift_final_m - 0.02).abs() < 1e-6,
            "{}",
            l.lateral_drift_final_m
        );
        assert!(net.locomotion.reference_heading_deg > 0.1);
        assert!(net.locomotion.lateral_drift_final_m.abs() < 1e-3);
        let md = along_x.markdown();
        assert!(
            md.contains("| Drift reference heading (deg) | 0.0 (the run's heading) |"),
            "{md}"
        );
        assert!(
            net.markdown()
                .contains("(net direction of travel: the log records no heading)")
        );
    }
}
