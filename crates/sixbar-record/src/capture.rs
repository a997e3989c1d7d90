//! Hooks that record a sixbar run: `sixbar simulate --record` and `sixbar demo --record`.
//!
//! [`RunCapture`] wraps a [`Recorder`] of [`Record`]s, numbers the frames like the wire protocol
//! does, and decimates telemetry. Its methods take `&self` so that the two callbacks of
//! [`sixbar_plant::run_lockstep`] (controller and observer) can both use one capture.
//!
//! ```ignore
//! let capture = args.record.as_deref().map(|p| RunCapture::start(p, header)).transpose()?;
//! let started = ctrl.handle(0, OperatorCommand::Start);
//! if let Some(c) = &capture { c.operator(0, OperatorCommand::Start, started.is_ok()); }
//! run_lockstep(&mut plant, periods,
//!     |t, r| { let out = ctrl.tick(t, Ok(r)); if let Some(c) = &capture { c.tick(t, Ok(r), &out); } ... },
//!     |p| { if let Some(c) = &capture { c.plant(p); } ... })?;
//! if let Some(c) = capture { eprintln!("{}", c.finish()?); }
//! ```

use crate::run::Record;
use crate::{Header, RecordError, RecordStats, Recorder, RecorderConfig};
use serde::{Deserialize, Serialize};
use sixbar_control::{
    ControllerConfig, Goal, ModelError, OperatorCommand, Profile, Repeat, RollingConfig, Schedule,
    ScheduleParams, Strings, TickOutput, TimetableGait, TipTable,
};
use sixbar_hal::{BankReadings, ErrorKind};
use sixbar_model::{Robot, RobotParams, StringLaw};
use sixbar_msgs::control::{fault_code, state_code};
use sixbar_msgs::{ActuatorCommandFrame, CommandMode, OperatorFrame, SensorFrame, TelemetryFrame};
use sixbar_plant::{Plant, PlantConfig, Snapshot};
use std::cell::RefCell;
use std::path::Path;

/// Key of the controller setup in [`Header::extra`].
pub const CONTROLLER_KEY: &str = "controller";
/// Key of the plant configuration in [`Header::extra`].
pub const PLANT_KEY: &str = "plant";
/// Key of the rolling gait's setup in [`Header::extra`] ([`RollingLogSetup`]).
pub const ROLLING_KEY: &str = "rolling";
/// [`Header::gait_table`] of a run of the closed-loop rolling gait (it has no table).
pub const ROLLING_GAIT: &str = "rolling (closed loop)";

/// Everything needed to rebuild the controller of a run for `sixbar replay`. Stored as JSON in
/// `Header::extra["controller"]`; the gait table itself is [`Header::gait_table`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControllerSetup {
    /// Limits and timing.
    pub config: ControllerConfig,
    /// Window length and stroke of the gait table.
    pub schedule: ScheduleParams,
    /// STEP or STEP5.
    pub profile: Profile,
    /// Passes through the table.
    pub repeat: Repeat,
}

impl ControllerSetup {
    /// The setup of a controller built from `config` and `gait`.
    pub fn of(config: &ControllerConfig, gait: &TimetableGait) -> Self {
        Self {
            config: *config,
            schedule: *gait.schedule().params(),
            profile: gait.profile(),
            repeat: gait.repeat(),
        }
    }

    /// Reads the setup of a log; `Err` says what is missing or invalid.
    pub fn from_header(h: &Header) -> Result<(Self, TimetableGait), String> {
        let Some(value) = h.extra.get(CONTROLLER_KEY) else {
            return Err(if h.gait_table == ROLLING_GAIT {
                "the log header has no controller setup: this rolling-gait log was written by a \
                 tool that did not record the gait's setup (before the `rolling` header key); \
                 record the run again to replay it"
                    .into()
            } else {
                "the log header has no controller setup (written by a tool without replay support?)"
                    .into()
            });
        };
        let setup: Self = serde_json::from_value(value.clone())
            .map_err(|e| format!("the log's controller setup is invalid: {e}"))?;
        let schedule = Schedule::parse(&h.gait_table, setup.schedule)
            .map_err(|e| format!("the log's gait table does not parse: {e}"))?;
        let gait = TimetableGait::repeating(schedule, setup.profile, setup.repeat)
            .map_err(|e| format!("the log's gait is invalid: {e}"))?;
        Ok((setup, gait))
    }
}

/// Where the rolling gait of a logged run was going: [`Goal`] as the header stores it (the
/// heading as its unit vector, so that the replayed gait gets the same bits).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum LoggedGoal {
    /// [`Goal::Heading`].
    Heading {
        /// `[cos, sin]` of the heading.
        unit: [f64; 2],
    },
    /// [`Goal::Point`].
    Point {
        /// Target relative to the start (m).
        xy_m: [f64; 2],
        /// Finish this close (m).
        tolerance_m: f64,
    },
}

impl From<Goal> for LoggedGoal {
    fn from(g: Goal) -> Self {
        match g {
            Goal::Heading { unit } => Self::Heading { unit },
            Goal::Point { xy_m, tolerance_m } => Self::Point { xy_m, tolerance_m },
        }
    }
}

impl LoggedGoal {
    /// The goal; `Err` for values the gait would not accept (not finite, not a unit vector,
    /// a tolerance <= 0).
    pub fn goal(&self) -> Result<Goal, String> {
        match *self {
            Self::Heading { unit } => {
                let n = unit[0].hypot(unit[1]);
                if unit.iter().all(|v| v.is_finite()) && (n - 1.0).abs() < 1e-9 {
                    Ok(Goal::Heading { unit })
                } else {
                    Err(format!("the log's heading {unit:?} is not a unit vector"))
                }
            }
            Self::Point { xy_m, tolerance_m } => Goal::point(xy_m[0], xy_m[1], tolerance_m)
                .ok_or_else(|| {
                    format!("the log's goal point {xy_m:?} +- {tolerance_m} is invalid")
                }),
        }
    }
}

/// The inputs of the rolling gait's face/action table, [`TipTable::derive_for`]: the robot is
/// the header's, these are the strings and bar lengths it was derived for.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableInputs {
    /// The strings' law.
    pub string_law: StringLaw,
    /// Their rest length (m), as the plant built them (its preload pose).
    pub string_rest_length_m: f64,
    /// Retracted bar length of the actions (m).
    pub retracted_m: f64,
    /// Extended bar length of the actions (m).
    pub extended_m: f64,
}

impl TableInputs {
    /// The table of `robot` for these strings and bar lengths, as the plant `plant` builds the
    /// strings (its law and preload pose) and with the robot's own stroke: the table every
    /// rolling run derives (`sixbar simulate`, the firmware, `sixbar replay`).
    pub fn of(robot: &Robot, plant: &PlantConfig) -> Self {
        let strings = Strings::of(robot, plant.string_law, plant.preload_pose());
        let p = robot.params();
        Self {
            string_law: strings.law,
            string_rest_length_m: strings.rest_length_m,
            retracted_m: p.bar_length_m,
            extended_m: p.bar_max_length_m,
        }
    }

    /// Derives the table.
    pub fn derive(&self, robot: &Robot) -> Result<TipTable, ModelError> {
        let strings = Strings {
            law: self.string_law,
            rest_length_m: self.string_rest_length_m,
        };
        TipTable::derive_for(robot, strings, self.retracted_m, self.extended_m)
    }
}

/// Everything needed to rebuild the rolling gait of a run for `sixbar replay`, stored as JSON
/// in `Header::extra["rolling"]`. The face/action table is not stored: replay derives it again
/// from the header's robot parameters and [`TableInputs`], as the run did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RollingLogSetup {
    /// The controller's limits and timing.
    pub controller: ControllerConfig,
    /// The gait's configuration.
    pub gait: RollingConfig,
    /// Its goal.
    pub goal: LoggedGoal,
    /// What its face/action table was derived for.
    pub table: TableInputs,
}

impl RollingLogSetup {
    /// The rolling setup of a log: `Ok(None)` when the run was not of the rolling gait,
    /// `Err` when the setup is there but invalid. Fields of [`RollingConfig`] that the log does
    /// not have (written before they existed) take their defaults.
    pub fn from_header(h: &Header) -> Result<Option<Self>, String> {
        let Some(value) = h.extra.get(ROLLING_KEY) else {
            return Ok(None);
        };
        let bad =
            |e: &dyn std::fmt::Display| format!("the log's rolling gait setup is invalid: {e}");
        let mut value = value.clone();
        if let (Some(gait), Ok(serde_json::Value::Object(defaults))) = (
            value
                .get_mut("gait")
                .and_then(serde_json::Value::as_object_mut),
            serde_json::to_value(RollingConfig::default()),
        ) {
            for (k, v) in defaults {
                gait.entry(k).or_insert(v);
            }
        }
        let setup: Self = serde_json::from_value(value).map_err(|e| bad(&e))?;
        setup.goal.goal()?;
        Ok(Some(setup))
    }
}

/// The header of a run of `source` (`"simulate"`, `"demo"`) with these settings.
pub fn run_header(
    source: &str,
    robot: &RobotParams,
    plant: &PlantConfig,
    controller: &ControllerConfig,
    gait: &TimetableGait,
) -> Header {
    let mut h = base_header(source, robot, plant, gait.schedule().to_string());
    if let Ok(v) = serde_json::to_value(ControllerSetup::of(controller, gait)) {
        h.extra.insert(CONTROLLER_KEY.into(), v);
    }
    h
}

/// The header of a run of the closed-loop rolling gait: [`base_header`] with
/// [`ROLLING_GAIT`] as the gait and the [`RollingLogSetup`] that `sixbar replay` rebuilds the
/// gait from (its table is derived again from `robot` and `table`).
pub fn rolling_header(
    source: &str,
    robot: &RobotParams,
    plant: &PlantConfig,
    controller: &ControllerConfig,
    gait: &RollingConfig,
    goal: Goal,
    table: TableInputs,
) -> Header {
    let mut h = base_header(source, robot, plant, ROLLING_GAIT.into());
    let setup = RollingLogSetup {
        controller: *controller,
        gait: *gait,
        goal: goal.into(),
        table,
    };
    if let Ok(v) = serde_json::to_value(setup) {
        h.extra.insert(ROLLING_KEY.into(), v);
    }
    h
}

/// The header of a run whose gait is not a timetable (e.g. a closed-loop gait): everything but
/// the controller setup, so the log can be exported and reported but `sixbar replay` says it
/// cannot rebuild the controller. `gait` describes the gait for people.
pub fn base_header(source: &str, robot: &RobotParams, plant: &PlantConfig, gait: String) -> Header {
    let mut h = Header {
        tool: concat!("sixbar ", env!("CARGO_PKG_VERSION")).into(),
        source: source.into(),
        robot: *robot,
        gait_table: gait,
        string_law: plant.string_law.to_string(),
        dt_s: plant.dt_s,
        control_period_us: plant.control_period_us,
        rest_face: plant.rest_face,
        ..Header::default()
    };
    if let Ok(v) = serde_json::to_value(plant) {
        h.extra.insert(PLANT_KEY.into(), v);
    }
    h
}

/// The telemetry frame of a plant snapshot: the ground truth as observers receive it.
pub fn telemetry_from_snapshot(
    s: &Snapshot,
    session: u32,
    sequence: u64,
    answers_sequence: u64,
) -> TelemetryFrame {
    let mut f = TelemetryFrame::new(session, sequence);
    f.time_us = s.time_us;
    f.answers_sequence = answers_sequence;
    f.node_position_m = s.nodes_m;
    f.node_velocity_m_s = s.velocities_m_s;
    f.center_of_mass_m = s.com_m;
    f.center_of_mass_velocity_m_s = s.com_velocity_m_s;
    f.bar_length_m = s.bar_lengths_m;
    f.actuator_force_n = s.actuator_forces_n;
    f.string_tension_n = s.string_tensions_n;
    f.contact_normal_n = s.contact_normal_n;
    f.contact_friction_n = s.contact_friction_n;
    f.kinetic_energy_j = s.kinetic_energy_j;
    f.potential_energy_j = s.potential_energy_j;
    f.ground_contact = s.ground_contact;
    f
}

struct Inner {
    recorder: Recorder<Record>,
    tick: u64,
    command_seq: u64,
    sensor_seq: u64,
    telemetry_seq: u64,
    operator_seq: u64,
    observed: u64,
    /// Plant time of the last telemetry frame kept by [`RunCapture::telemetry`].
    last_telemetry_us: Option<u64>,
}

/// A run being recorded (see the [module docs](self)).
pub struct RunCapture {
    inner: RefCell<Inner>,
    session: u32,
    period_us: u32,
    telemetry_every: u64,
}

/// Telemetry is recorded every this many control periods by default (100 Hz at 1 kHz).
pub const DEFAULT_TELEMETRY_EVERY: u64 = 10;

/// Session id of the frames the capture writes on the controller's behalf (commands, sensor
/// frames as the controller received them, operator frames).
pub const CONTROLLER_SESSION: u32 = 1;
/// Session id of the telemetry frames the capture makes from plant snapshots.
pub const PLANT_SESSION: u32 = 2;

impl RunCapture {
    /// Starts recording to `path` (created or truncated) with the default recorder settings.
    pub fn start(path: impl AsRef<Path>, header: &Header) -> Result<Self, RecordError> {
        Self::with_config(
            path,
            header,
            RecorderConfig::default(),
            DEFAULT_TELEMETRY_EVERY,
        )
    }

    /// Starts recording with explicit settings; telemetry every `telemetry_every` periods.
    pub fn with_config(
        path: impl AsRef<Path>,
        header: &Header,
        config: RecorderConfig,
        telemetry_every: u64,
    ) -> Result<Self, RecordError> {
        let recorder = Recorder::with_config(path, header, config)?;
        Ok(Self {
            inner: RefCell::new(Inner {
                recorder,
                tick: 0,
                command_seq: 0,
                sensor_seq: 0,
                telemetry_seq: 0,
                operator_seq: 0,
                observed: 0,
                last_telemetry_us: None,
            }),
            session: CONTROLLER_SESSION,
            period_us: u32::try_from(header.control_period_us).unwrap_or(u32::MAX),
            telemetry_every: telemetry_every.max(1),
        })
    }

    /// Records an operator command handed to the controller at `now_us` and whether it was
    /// accepted.
    pub fn operator(&self, now_us: u64, cmd: OperatorCommand, accepted: bool) {
        let mut g = self.inner.borrow_mut();
        g.operator_seq += 1;
        let frame = OperatorFrame::new(self.session, g.operator_seq, cmd.into());
        g.recorder.record(Record::Operator {
            time_us: now_us,
            frame,
            accepted,
        });
    }

    /// Records one control tick: the readings the controller got and what it decided. A
    /// command that was not valid (`command_valid == false`, not sent) is recorded with mode
    /// `Hold`.
    pub fn tick(&self, now_us: u64, readings: Result<&BankReadings, ErrorKind>, out: &TickOutput) {
        let mut g = self.inner.borrow_mut();
        let answers = g.command_seq;
        match readings {
            Ok(r) => {
                g.sensor_seq += 1;
                let f = SensorFrame::new(self.session, g.sensor_seq, answers, r);
                g.recorder.record(Record::Sensor(f));
            }
            Err(kind) => {
                g.recorder.record(Record::SensorFault {
                    time_us: now_us,
                    kind,
                });
            }
        }
        g.command_seq += 1;
        let (state, fault) = (state_code(&out.state), fault_code(&out.state));
        let mut c = ActuatorCommandFrame::track(
            self.session,
            g.command_seq,
            g.tick,
            now_us,
            self.period_us,
            &out.command,
        )
        .with_state(state, fault);
        if !out.command_valid {
            c = c.with_mode(CommandMode::Hold);
        }
        g.tick += 1;
        g.recorder.record(Record::Command(c));
    }

    /// Records that the bank refused the tick's command and the controller was told with
    /// `Controller::command_failed(now_us, kind)` (call it right after [`tick`](Self::tick)).
    pub fn command_failed(&self, now_us: u64, kind: ErrorKind) {
        self.inner
            .borrow_mut()
            .recorder
            .record(Record::CommandFailed {
                time_us: now_us,
                kind,
            });
    }

    /// Records the plant's ground truth every `telemetry_every` calls (call it once per
    /// control period, e.g. from the observer of `run_lockstep`).
    pub fn plant(&self, plant: &Plant) {
        let mut g = self.inner.borrow_mut();
        let n = g.observed;
        g.observed += 1;
        if !n.is_multiple_of(self.telemetry_every) {
            return;
        }
        g.telemetry_seq += 1;
        let f = telemetry_from_snapshot(
            &plant.snapshot(),
            PLANT_SESSION,
            g.telemetry_seq,
            g.command_seq,
        );
        g.recorder.record(Record::Telemetry(Box::new(f)));
    }

    /// Records a wire frame as received by an observer (the demo): commands, sensor frames
    /// and operator frames are recorded as they are, telemetry every `telemetry_every` frames
    /// (counted together with [`plant`](Self::plant) calls: use one or the other).
    pub fn frame(&self, record: Record) {
        let mut g = self.inner.borrow_mut();
        if let Record::Telemetry(_) = record {
            let n = g.observed;
            g.observed += 1;
            if !n.is_multiple_of(self.telemetry_every) {
                return;
            }
        }
        g.recorder.record(record);
    }

    /// Records a telemetry frame received from the plant process (the firmware of `sixbar
    /// demo --record`), decimated by plant time as [`plant`](Self::plant) decimates by period:
    /// a frame is kept when its time is a multiple of `telemetry_every` control periods (the
    /// instants [`plant`](Self::plant) records in a lockstep run from t = 0), or when that long
    /// has passed since the last kept one (frames missed or on another grid), or when the
    /// plant's clock went back (a restarted plant). Returns whether it was recorded.
    pub fn telemetry(&self, frame: TelemetryFrame) -> bool {
        let interval = self.telemetry_every * u64::from(self.period_us.max(1));
        let mut g = self.inner.borrow_mut();
        let t = frame.time_us;
        if g.last_telemetry_us == Some(t) {
            return false;
        }
        let keep = t.is_multiple_of(interval)
            || g.last_telemetry_us
                .is_none_or(|last| t < last || t >= last.saturating_add(interval));
        if keep {
            g.last_telemetry_us = Some(t);
            g.recorder.record(Record::Telemetry(Box::new(frame)));
        }
        keep
    }

    /// Records lost so far (channel full).
    pub fn lost(&self) -> u64 {
        self.inner.borrow().recorder.lost()
    }

    /// Closes the log and returns what was recorded.
    pub fn finish(self) -> Result<RecordStats, RecordError> {
        self.inner.into_inner().recorder.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rolling_log_header(goal: Goal) -> Header {
        let gait = RollingConfig {
            window_us: 2_400_000,
            overlap: true,
            ..RollingConfig::default()
        };
        let plant = PlantConfig {
            string_law: StringLaw::TensionOnly,
            ..PlantConfig::default()
        };
        rolling_header(
            "test",
            &RobotParams::default(),
            &plant,
            &ControllerConfig::default(),
            &gait,
            goal,
            TableInputs::of(&Robot::paper(), &plant),
        )
    }

    #[test]
    fn a_rolling_log_without_a_recorded_heading_measures_against_its_goal() {
        use crate::metrics::DriftReference;
        let h = reread(&rolling_log_header(Goal::heading_deg(90.0).unwrap()));
        assert_eq!(h.metrics_heading_rad, None);
        let (from, rad) = DriftReference::of(&h);
        assert_eq!(from, DriftReference::RollingGoal);
        assert!((rad.unwrap() - 90f64.to_radians()).abs() < 1e-12);
        let h = reread(&rolling_log_header(Goal::point(0.0, -2.0, 0.1).unwrap()));
        assert_eq!(DriftReference::of(&h).1, Some(-90f64.to_radians()));
        // a recorded heading wins, and survives the JSON bit for bit
        let mut h = rolling_log_header(Goal::heading_deg(90.0).unwrap());
        h.metrics_heading_rad = Some(0.1f64.atan2(0.3));
        let h = reread(&h);
        assert_eq!(
            DriftReference::of(&h),
            (DriftReference::Recorded, Some(0.1f64.atan2(0.3)))
        );
    }

    /// The header as a reader gets it: through its JSON text.
    fn reread(h: &Header) -> Header {
        serde_json::from_str(&serde_json::to_string(h).unwrap()).unwrap()
    }

    #[test]
    fn the_rolling_setup_survives_the_header_bit_for_bit() {
        for goal in [
            Goal::heading_deg(45.0).unwrap(),
            Goal::heading_deg(-123.456).unwrap(),
            Goal::point(-0.7, 1.0 / 3.0, 0.05).unwrap(),
        ] {
            let h = reread(&rolling_log_header(goal));
            assert_eq!(h.gait_table, ROLLING_GAIT);
            let s = RollingLogSetup::from_header(&h)
                .unwrap()
                .expect("a rolling setup");
            assert_eq!(s.goal.goal().unwrap(), goal, "exact bits of the goal");
            assert_eq!(s.gait.window_us, 2_400_000);
            assert!(s.gait.overlap);
            assert_eq!(s.controller, ControllerConfig::default());
            let robot = Robot::paper();
            let cables = PlantConfig {
                string_law: StringLaw::TensionOnly,
                ..PlantConfig::default()
            };
            assert_eq!(s.table, TableInputs::of(&robot, &cables));
            assert_eq!(s.table.string_law, StringLaw::TensionOnly);
        }
    }

    #[test]
    fn the_table_inputs_are_the_plants_strings() {
        let robot = Robot::paper();
        let p = robot.params();
        let springs = TableInputs::of(&robot, &PlantConfig::default());
        assert_eq!(
            (springs.string_law, springs.string_rest_length_m),
            (StringLaw::Bidirectional, p.string_rest_length_m()),
            "Table 2 preload: the table of `TipTable::derive`"
        );
        assert_eq!((springs.retracted_m, springs.extended_m), (0.18, 0.26));
        let cables = PlantConfig {
            string_law: StringLaw::TensionOnly,
            ..PlantConfig::default()
        };
        let t = TableInputs::of(&robot, &cables);
        assert_eq!(
            t.string_rest_length_m,
            cables.string_rest_length_m(p),
            "the self-stressed preload the plant uses for cables"
        );
        assert_ne!(t.string_rest_length_m, springs.string_rest_length_m);
    }

    #[test]
    fn a_timetable_log_has_no_rolling_setup_and_the_reverse() {
        let h = run_header(
            "test",
            &RobotParams::default(),
            &PlantConfig::default(),
            &ControllerConfig::default(),
            &TimetableGait::paper(),
        );
        assert_eq!(RollingLogSetup::from_header(&reread(&h)), Ok(None));
        assert!(ControllerSetup::from_header(&reread(&h)).is_ok());
        let r = rolling_log_header(Goal::heading_deg(0.0).unwrap());
        assert!(ControllerSetup::from_header(&r).is_err());
    }

    #[test]
    fn fields_a_log_does_not_have_take_their_defaults() {
        let mut h = rolling_log_header(Goal::heading_deg(10.0).unwrap());
        let gait = h.extra.get_mut(ROLLING_KEY).unwrap()["gait"]
            .as_object_mut()
            .unwrap();
        gait.remove("lost_timeout_us");
        gait.remove("max_actions");
        let s = RollingLogSetup::from_header(&h).unwrap().unwrap();
        let d = RollingConfig::default();
        assert_eq!(
            (s.gait.lost_timeout_us, s.gait.max_actions),
            (d.lost_timeout_us, d.max_actions)
        );
        assert_eq!(s.gait.window_us, 2_400_000, "the others are the log's");
    }

    #[test]
    fn invalid_or_missing_rolling_setups_are_refused_clearly() {
        let mut h = rolling_log_header(Goal::heading_deg(10.0).unwrap());
        h.extra.get_mut(ROLLING_KEY).unwrap()["goal"] =
            serde_json::json!({"kind": "heading", "unit": [2.0, 0.0]});
        let e = RollingLogSetup::from_header(&h).unwrap_err();
        assert!(e.contains("not a unit vector"), "{e}");
        h.extra.get_mut(ROLLING_KEY).unwrap()["goal"] =
            serde_json::json!({"kind": "point", "xy_m": [1.0, 1.0], "tolerance_m": 0.0});
        assert!(
            RollingLogSetup::from_header(&h)
                .unwrap_err()
                .contains("invalid")
        );
        h.extra.get_mut(ROLLING_KEY).unwrap()["controller"] = serde_json::json!("fast");
        let e = RollingLogSetup::from_header(&h).unwrap_err();
        assert!(e.contains("rolling gait setup is invalid"), "{e}");

        // a rolling log from before the setup was recorded
        let old = base_header(
            "simulate",
            &RobotParams::default(),
            &PlantConfig::default(),
            ROLLING_GAIT.into(),
        );
        assert_eq!(RollingLogSetup::from_header(&old), Ok(None));
        let e = ControllerSetup::from_header(&old).unwrap_err();
        assert!(e.contains("did not record the gait's setup"), "{e}");
    }

    #[test]
    fn telemetry_is_kept_on_the_ten_period_grid_and_after_gaps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.log");
        let h = base_header(
            "test",
            &RobotParams::default(),
            &PlantConfig::default(),
            String::new(),
        );
        let c = RunCapture::start(&path, &h).unwrap();
        let at = |t_us: u64| {
            let mut f = TelemetryFrame::new(PLANT_SESSION, 0);
            f.time_us = t_us;
            c.telemetry(f)
        };
        // every 1 ms from 1 ms (t = 0 missed): the first one, then the 10 ms grid
        let kept: Vec<u64> = (1..=35).map(|ms| ms * 1000).filter(|&t| at(t)).collect();
        assert_eq!(kept, [1000, 10_000, 20_000, 30_000]);
        assert!(!at(30_000), "the same instant once");
        // every 3 ms off the grid: 10 ms apart at most
        let kept: Vec<u64> = (0..8)
            .map(|k| 31_000 + 3000 * k)
            .filter(|&t| at(t))
            .collect();
        assert_eq!(kept, [40_000, 52_000]);
        // a restarted plant: its clock starts again
        assert!(at(0) && !at(1000) && at(10_000));
        assert_eq!(c.finish().unwrap().written, 8);
    }
}
