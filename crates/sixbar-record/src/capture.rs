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
    ControllerConfig, OperatorCommand, Profile, Repeat, Schedule, ScheduleParams, TickOutput,
    TimetableGait,
};
use sixbar_hal::{BankReadings, ErrorKind};
use sixbar_model::RobotParams;
use sixbar_msgs::control::{fault_code, state_code};
use sixbar_msgs::{ActuatorCommandFrame, CommandMode, OperatorFrame, SensorFrame, TelemetryFrame};
use sixbar_plant::{Plant, PlantConfig, Snapshot};
use std::cell::RefCell;
use std::path::Path;

/// Key of the controller setup in [`Header::extra`].
pub const CONTROLLER_KEY: &str = "controller";
/// Key of the plant configuration in [`Header::extra`].
pub const PLANT_KEY: &str = "plant";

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
        let value = h.extra.get(CONTROLLER_KEY).ok_or(
            "the log header has no controller setup (written by a tool without replay support?)",
        )?;
        let setup: Self = serde_json::from_value(value.clone())
            .map_err(|e| format!("the log's controller setup is invalid: {e}"))?;
        let schedule = Schedule::parse(&h.gait_table, setup.schedule)
            .map_err(|e| format!("the log's gait table does not parse: {e}"))?;
        let gait = TimetableGait::repeating(schedule, setup.profile, setup.repeat)
            .map_err(|e| format!("the log's gait is invalid: {e}"))?;
        Ok((setup, gait))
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

    /// Records lost so far (channel full).
    pub fn lost(&self) -> u64 {
        self.inner.borrow().recorder.lost()
    }

    /// Closes the log and returns what was recorded.
    pub fn finish(self) -> Result<RecordStats, RecordError> {
        self.inner.into_inner().recorder.finish()
    }
}
