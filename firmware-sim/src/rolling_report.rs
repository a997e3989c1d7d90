//! The rolling gait's own account of a run (`sixbar simulate --gait rolling`, the firmware,
//! `sixbar demo --gait rolling`): its counters, its odometry and every completed action, built
//! the same way wherever the gait runs so that the reports can be compared value for value.

use crate::options::RollingSetup;
use serde::{Deserialize, Serialize};
use sixbar_control::faces::FaceSet;
use sixbar_control::{Goal, RollEvent, RollingGait, RollingStats, TipTable};
use sixbar_plant::face_name;

/// What the rolling gait reports about a run.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RollingReport {
    /// Commanded heading (deg), or the direction of the `--goto` point.
    pub heading_deg: f64,
    /// The `--goto` point (m), if any.
    pub goto_m: Option<[f64; 2]>,
    /// STEP window of one extension (s).
    pub window_s: f64,
    /// Peak bar speed the gait commands (STEP: 1.5 x stroke / window), m/s.
    pub peak_bar_speed_m_s: f64,
    /// The plant actuators' speed limit, m/s.
    pub actuator_speed_limit_m_s: f64,
    /// The controller's rate limit, m/s.
    pub controller_rate_limit_m_s: f64,
    /// Early retraction on.
    pub early_retract: bool,
    /// Overlapping actions on.
    pub overlap: bool,
    /// Actions started while the previous one was still retracting.
    pub overlaps: u32,
    /// Actions started.
    pub actions: u32,
    /// Tips onto the predicted rhombus.
    pub confirmed: u32,
    /// Tips onto another face.
    pub unexpected: u32,
    /// Actions that tipped nothing.
    pub missed: u32,
    /// The gait's odometry at the end (m, from the start).
    pub position_estimate_m: [f64; 2],
    /// Each completed action: gait time (s), bars (`L1+L6`), start, predicted and sensed face
    /// (paper names), verdict.
    pub events: Vec<RollingEventReport>,
}

/// One completed action of the rolling gait.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct RollingEventReport {
    /// Gait time of the confirmation (s).
    pub t_s: f64,
    /// Bars extended.
    pub bars: String,
    /// Face before.
    pub start: String,
    /// Face the model predicted.
    pub expected: String,
    /// Face sensed after.
    pub sensed: String,
    /// `Confirmed`, `Unexpected` or `Missed`.
    pub result: String,
}

/// Follows a rolling gait tick by tick ([`observe`](Self::observe) after every tick) and
/// makes its [`RollingReport`] at the end.
#[derive(Clone, Debug)]
pub struct RollingLog {
    faces: FaceSet,
    events: Vec<RollingEventReport>,
    last: Option<RollEvent>,
    stats: RollingStats,
    position_m: [f64; 2],
}

impl RollingLog {
    /// A log for a gait that runs on `table`.
    pub fn new(table: &TipTable) -> Self {
        Self {
            faces: *table.faces(),
            events: Vec::new(),
            last: None,
            stats: RollingStats::default(),
            position_m: [0.0; 2],
        }
    }

    /// Takes in the gait's state after a tick: a newly completed action, the counters and the
    /// odometry.
    pub fn observe(&mut self, g: &RollingGait<'_>) {
        let e = g.last_event();
        if e != self.last {
            if let Some(e) = e {
                let name = |f: u8| face_name(&self.faces.nodes(f));
                self.events.push(RollingEventReport {
                    t_s: e.confirmed_us as f64 * 1e-6,
                    bars: (0..6)
                        .filter(|b| e.bars & (1 << b) != 0)
                        .map(|b| format!("L{}", b + 1))
                        .collect::<Vec<_>>()
                        .join("+"),
                    start: name(e.start),
                    expected: name(e.expected),
                    sensed: name(e.sensed),
                    result: format!("{:?}", e.result),
                });
            }
            self.last = e;
        }
        self.stats = g.stats();
        self.position_m = g.position_estimate_m();
    }

    /// The report of the run of `setup` against actuators limited to
    /// `actuator_speed_limit_m_s`, under the controller rate limit `controller_rate_limit_m_s`.
    pub fn report(
        self,
        setup: &RollingSetup,
        actuator_speed_limit_m_s: f64,
        controller_rate_limit_m_s: f64,
    ) -> RollingReport {
        let c = &setup.config;
        let (heading_deg, goto_m) = match setup.goal {
            Goal::Heading { unit } => (unit[1].atan2(unit[0]).to_degrees(), None),
            Goal::Point { xy_m, .. } => (xy_m[1].atan2(xy_m[0]).to_degrees(), Some(xy_m)),
        };
        let window_s = c.window_us as f64 * 1e-6;
        RollingReport {
            heading_deg,
            goto_m,
            window_s,
            peak_bar_speed_m_s: f64::from(c.profile.peak_slope_factor())
                * f64::from(c.extended_m - c.retracted_m)
                / window_s,
            actuator_speed_limit_m_s,
            controller_rate_limit_m_s,
            early_retract: c.early_retract,
            overlap: c.overlap,
            overlaps: self.stats.overlaps,
            actions: self.stats.actions,
            confirmed: self.stats.confirmed,
            unexpected: self.stats.unexpected,
            missed: self.stats.missed,
            position_estimate_m: self.position_m,
            events: self.events,
        }
    }
}
