//! A run log sorted into per-frame-kind tables with a common time origin, for export, figures
//! and metrics.

use crate::Header;
use crate::run::{Record, RunLog};
use sixbar_hal::ErrorKind;
use sixbar_msgs::{
    ActuatorCommandFrame, ControllerStateCode, OperatorFrame, SensorFrame, TelemetryFrame,
};

/// The frames of a run, by kind, in log order.
#[derive(Clone, Debug, Default)]
pub struct RunSeries {
    /// The log header.
    pub header: Header,
    /// Readings given to the controller.
    pub sensors: Vec<SensorFrame>,
    /// Controller outputs.
    pub commands: Vec<ActuatorCommandFrame>,
    /// Plant ground truth.
    pub telemetry: Vec<TelemetryFrame>,
    /// Operator commands: (controller time in microseconds, frame, accepted).
    pub operators: Vec<(u64, OperatorFrame, bool)>,
    /// Failed bank reads: (controller time in microseconds, kind).
    pub sensor_faults: Vec<(u64, ErrorKind)>,
    /// Refused commands the controller was told about: (controller time, kind).
    pub command_faults: Vec<(u64, ErrorKind)>,
    /// Start of the gait on the controller clock (microseconds): the first command sent while
    /// the controller was running, or the first command at all.
    pub gait_start_controller_us: u64,
    /// Start of the gait on the plant clock (microseconds): the first sensor or telemetry frame
    /// answering that command, or the first plant frame at all.
    pub gait_start_plant_us: u64,
}

impl RunSeries {
    /// Sorts the records of a log.
    pub fn from_log(log: &RunLog) -> Self {
        Self::from_records(log.header.clone(), &log.records)
    }

    /// Sorts `records`.
    pub fn from_records(header: Header, records: &[Record]) -> Self {
        let mut s = Self {
            header,
            ..Self::default()
        };
        for r in records {
            match r {
                Record::Sensor(f) => s.sensors.push(*f),
                Record::SensorFault { time_us, kind } => s.sensor_faults.push((*time_us, *kind)),
                Record::Command(f) => s.commands.push(*f),
                Record::Telemetry(f) => s.telemetry.push(**f),
                Record::Operator {
                    time_us,
                    frame,
                    accepted,
                } => s.operators.push((*time_us, *frame, *accepted)),
                Record::CommandFailed { time_us, kind } => s.command_faults.push((*time_us, *kind)),
            }
        }
        let start = s
            .commands
            .iter()
            .find(|c| c.controller_state() == ControllerStateCode::Running)
            .or(s.commands.first());
        s.gait_start_controller_us = start.map_or(0, |c| c.time_us);
        // The plant-clock start is the sample the first running command was computed from: the
        // last plant frame that answers an earlier command.
        let start_seq = start.map(|c| c.header.sequence);
        let before = |answers: u64| start_seq.is_some_and(|q| answers < q);
        s.gait_start_plant_us = s
            .sensors
            .iter()
            .rev()
            .find(|f| before(f.answers_sequence))
            .map(|f| f.time_us)
            .or_else(|| {
                s.telemetry
                    .iter()
                    .rev()
                    .find(|f| before(f.answers_sequence))
                    .map(|f| f.time_us)
            })
            .or_else(|| s.sensors.first().map(|f| f.time_us))
            .or_else(|| s.telemetry.first().map(|f| f.time_us))
            .unwrap_or(0);
        s
    }

    /// Seconds from the start of the gait of a plant-clock time (negative before it).
    pub fn plant_s(&self, time_us: u64) -> f64 {
        (time_us as i128 - self.gait_start_plant_us as i128) as f64 * 1e-6
    }

    /// Seconds from the start of the gait of a controller-clock time.
    pub fn controller_s(&self, time_us: u64) -> f64 {
        (time_us as i128 - self.gait_start_controller_us as i128) as f64 * 1e-6
    }

    /// Telemetry frames from the start of the gait on.
    pub fn gait_telemetry(&self) -> &[TelemetryFrame] {
        let i = self
            .telemetry
            .iter()
            .position(|f| f.time_us >= self.gait_start_plant_us)
            .unwrap_or(self.telemetry.len());
        &self.telemetry[i..]
    }

    /// Sensor frames from the start of the gait on.
    pub fn gait_sensors(&self) -> &[SensorFrame] {
        let i = self
            .sensors
            .iter()
            .position(|f| f.time_us >= self.gait_start_plant_us)
            .unwrap_or(self.sensors.len());
        &self.sensors[i..]
    }

    /// Commands from the start of the gait on.
    pub fn gait_commands(&self) -> &[ActuatorCommandFrame] {
        let i = self
            .commands
            .iter()
            .position(|f| f.time_us >= self.gait_start_controller_us)
            .unwrap_or(self.commands.len());
        &self.commands[i..]
    }
}
