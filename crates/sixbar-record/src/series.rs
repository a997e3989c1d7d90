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
    /// Start of the gait on the plant clock (microseconds): the sample that first command was
    /// computed from, or the first plant frame at all.
    pub gait_start_plant_us: u64,
    /// End of the gait on the controller clock (microseconds): one control period after the
    /// last command sent while running, or in the fault the run ended in (a faulted run goes
    /// on with the bars held, and `sixbar simulate` measures it to its end); the end of the log
    /// if it never ran.
    pub gait_end_controller_us: u64,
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
        let ran = s
            .commands
            .iter()
            .any(|c| c.controller_state() == ControllerStateCode::Running);
        let end = s
            .commands
            .iter()
            .rev()
            .find(|c| match c.controller_state() {
                ControllerStateCode::Running => true,
                // the run ended faulted: to the end of the log, as simulate measures it
                ControllerStateCode::Fault => ran,
                _ => false,
            })
            .or(s.commands.last());
        s.gait_end_controller_us = end.map_or(u64::MAX, |c| {
            c.time_us.saturating_add(u64::from(c.period_us))
        });
        s
    }

    /// What makes the telemetry unfit for the metrics although every frame decoded: time
    /// going back within one plant session, or non-finite values (a log written by something else than the recorder,
    /// or doctored). `None` when there is nothing to say.
    pub fn inconsistencies(&self) -> Option<String> {
        let mut notes = Vec::new();
        if let Some(i) = self
            .telemetry
            .windows(2)
            // a restarted plant (a new session) starts its clock again: that is no fault
            .position(|w| w[1].header.session == w[0].header.session && w[1].time_us < w[0].time_us)
        {
            notes.push(format!(
                "the telemetry's time goes back at frame {} ({} us after {} us)",
                i + 1,
                self.telemetry[i + 1].time_us,
                self.telemetry[i].time_us
            ));
        }
        let bad = self
            .telemetry
            .iter()
            .filter(|f| {
                !(f.center_of_mass_m.iter())
                    .chain(f.node_position_m.iter().flatten())
                    .chain(f.bar_length_m.iter())
                    .all(|v| v.is_finite())
            })
            .count();
        if bad > 0 {
            notes.push(format!(
                "{bad} telemetry frame(s) hold non-finite positions or lengths"
            ));
        }
        (!notes.is_empty()).then(|| notes.join("; "))
    }

    /// End of the gait on the plant clock (both clocks advance alike from the start on).
    pub fn gait_end_plant_us(&self) -> u64 {
        let span = self
            .gait_end_controller_us
            .saturating_sub(self.gait_start_controller_us);
        self.gait_start_plant_us.saturating_add(span)
    }

    /// Duration of the gait (s), `None` if the log has no commands.
    pub fn gait_duration_s(&self) -> Option<f64> {
        (self.gait_end_controller_us != u64::MAX).then(|| {
            (self.gait_end_controller_us
                - self
                    .gait_start_controller_us
                    .min(self.gait_end_controller_us)) as f64
                * 1e-6
        })
    }

    /// Seconds from the start of the gait of a plant-clock time (negative before it).
    pub fn plant_s(&self, time_us: u64) -> f64 {
        // divided: the nearest double to the decimal (0.05, not 0.049999999999999996)
        (time_us as i128 - self.gait_start_plant_us as i128) as f64 / 1e6
    }

    /// Seconds from the start of the gait of a controller-clock time.
    pub fn controller_s(&self, time_us: u64) -> f64 {
        (time_us as i128 - self.gait_start_controller_us as i128) as f64 / 1e6
    }

    /// Telemetry frames from the start to the end of the gait.
    pub fn gait_telemetry(&self) -> &[TelemetryFrame] {
        within(
            &self.telemetry,
            |f| f.time_us,
            self.gait_start_plant_us,
            self.gait_end_plant_us(),
        )
    }

    /// Sensor frames from the start to the end of the gait.
    pub fn gait_sensors(&self) -> &[SensorFrame] {
        within(
            &self.sensors,
            |f| f.time_us,
            self.gait_start_plant_us,
            self.gait_end_plant_us(),
        )
    }

    /// Commands from the start to the end of the gait.
    pub fn gait_commands(&self) -> &[ActuatorCommandFrame] {
        within(
            &self.commands,
            |f| f.time_us,
            self.gait_start_controller_us,
            self.gait_end_controller_us,
        )
    }
}

/// The frames from the first at or after `start` to the last at or before `end` (log order;
/// times need not be sorted elsewhere, e.g. across a plant restart).
fn within<T>(frames: &[T], time: impl Fn(&T) -> u64, start: u64, end: u64) -> &[T] {
    let Some(i) = frames.iter().position(|f| time(f) >= start) else {
        return &[];
    };
    let j = frames
        .iter()
        .rposition(|f| time(f) <= end)
        .map_or(i, |j| (j + 1).max(i));
    &frames[i..j]
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixbar_msgs::ControllerFault;

    #[test]
    fn telemetry_going_back_or_not_finite_is_named() {
        let (header, records) = crate::synthetic::rolling_run(1.0, 10_000, 1);
        let s = RunSeries::from_records(header.clone(), &records);
        assert_eq!(s.inconsistencies(), None, "a recorded run is consistent");
        let mut doctored = records.clone();
        doctored.reverse();
        let s = RunSeries::from_records(header.clone(), &doctored);
        let note = s.inconsistencies().unwrap();
        assert!(
            note.contains("the telemetry's time goes back at frame 1"),
            "{note}"
        );
        let mut doctored = records;
        for r in &mut doctored {
            if let Record::Telemetry(t) = r {
                t.center_of_mass_m[0] = f64::NAN;
                break;
            }
        }
        let s = RunSeries::from_records(header, &doctored);
        let note = s.inconsistencies().unwrap();
        assert!(
            note.contains("1 telemetry frame(s) hold non-finite"),
            "{note}"
        );
    }

    #[test]
    fn the_gait_window_spans_the_running_commands() {
        let (header, mut records) = crate::synthetic::rolling_run(3.0, 10_000, 1);
        // Mark the first 0.5 s as homing and the last 0.5 s as stopping.
        for r in &mut records {
            if let Record::Command(c) = r {
                let state = match c.time_us {
                    t if t < 500_000 => ControllerStateCode::Homing,
                    t if t > 2_500_000 => ControllerStateCode::Stopping,
                    _ => ControllerStateCode::Running,
                };
                *c = c.with_state(state, ControllerFault::None);
            }
        }
        let s = RunSeries::from_records(header, &records);
        assert_eq!(s.gait_start_controller_us, 500_000);
        assert_eq!(
            s.gait_start_plant_us, 500_000,
            "the sample the first running command used"
        );
        assert_eq!(s.gait_end_controller_us, 2_510_000);
        assert_eq!(s.gait_duration_s(), Some(2.01));
        let tel = s.gait_telemetry();
        assert_eq!(
            (tel[0].time_us, tel[tel.len() - 1].time_us),
            (500_000, 2_510_000)
        );
        assert_eq!(s.gait_commands().len(), 202);
        assert!((s.plant_s(0) + 0.5).abs() < 1e-12);
        assert!(RunSeries::default().gait_telemetry().is_empty());
    }
}
