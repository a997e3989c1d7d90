//! The record of a sixbar run: the wire frames of `sixbar-msgs`, in the order the controller
//! saw them.
//!
//! Order of a recorded control tick (what [`sixbar replay`] relies on):
//! 1. any [`Record::Operator`] commands handled before the tick,
//! 2. the readings the controller was given: [`Record::Sensor`], or [`Record::SensorFault`] when
//!    the bank read failed,
//! 3. the controller's output: [`Record::Command`],
//! 4. if the bank refused that command and the controller was told: [`Record::CommandFailed`].
//!
//! [`Record::Telemetry`] (the plant's ground truth, for figures) may come anywhere, usually
//! decimated (every 10 ms by default).

use serde::{Deserialize, Serialize};
use sixbar_hal::ErrorKind;
use sixbar_msgs::{ActuatorCommandFrame, OperatorFrame, SensorFrame, TelemetryFrame};

pub use sixbar_msgs;

/// One entry of a run log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// Readings handed to the controller for one tick (plant -> firmware).
    Sensor(SensorFrame),
    /// The bank read failed for one tick: the controller was given `Err(kind)`.
    SensorFault {
        /// Controller clock of the tick (microseconds).
        time_us: u64,
        /// What failed.
        kind: ErrorKind,
    },
    /// The controller's output for one tick (firmware -> plant).
    Command(ActuatorCommandFrame),
    /// The plant's ground truth (plant -> observers). Boxed: it is 1384 bytes, the other
    /// variants are at most 144 (the sensor frame), and the recorder's channel holds thousands of records.
    Telemetry(Box<TelemetryFrame>),
    /// An operator command handed to the controller.
    Operator {
        /// Controller clock when it was handled (microseconds).
        time_us: u64,
        /// The frame (carries the [`OperatorCode`](sixbar_msgs::OperatorCode)).
        frame: OperatorFrame,
        /// Whether the controller accepted it (`handle` returned `Ok`).
        accepted: bool,
    },
    /// The bank refused the tick's command and the controller was told
    /// (`Controller::command_failed`), as `sixbar_control::drive` does. Follows the command.
    CommandFailed {
        /// Controller time of the tick (microseconds).
        time_us: u64,
        /// What failed.
        kind: ErrorKind,
    },
}

impl Record {
    /// A short name of the variant, for messages and CSV file names.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Sensor(_) => "sensor",
            Self::SensorFault { .. } => "sensor-fault",
            Self::Command(_) => "command",
            Self::Telemetry(_) => "telemetry",
            Self::Operator { .. } => "operator",
            Self::CommandFailed { .. } => "command-failed",
        }
    }
}

/// A log of a sixbar run.
pub type RunLog = crate::Log<Record>;
/// A recorder of a sixbar run.
pub type RunRecorder = crate::Recorder<Record>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_small_enough_for_a_deep_channel() {
        assert!(
            core::mem::size_of::<Record>() <= 152,
            "{}",
            core::mem::size_of::<Record>()
        );
    }

    #[test]
    fn every_variant_round_trips_through_postcard_bit_exactly() {
        let mut r = sixbar_hal::BankReadings {
            time_us: 7,
            ground_contact: 0x0C01,
            ..Default::default()
        };
        r.actuators[3].length_m = 0.2134567;
        r.actuators[5].force_n = -f32::MIN_POSITIVE;
        let mut t = TelemetryFrame::new(1, 2);
        t.node_position_m[11] = [1.0 / 3.0, -0.0, 1e-300];
        let cmd = sixbar_hal::BankCommand {
            target_length_m: [0.18, 0.26, 0.2, 0.19, 0.1800001, 0.2],
        };
        let records = [
            Record::Sensor(SensorFrame::new(1, 1, 0, &r)),
            Record::SensorFault {
                time_us: 9,
                kind: ErrorKind::Timeout,
            },
            Record::Command(ActuatorCommandFrame::track(1, 1, 0, 0, 1000, &cmd)),
            Record::Telemetry(Box::new(t)),
            Record::Operator {
                time_us: 0,
                frame: OperatorFrame::new(0, 1, sixbar_msgs::OperatorCode::Start),
                accepted: true,
            },
            Record::CommandFailed {
                time_us: 3,
                kind: ErrorKind::InvalidCommand,
            },
        ];
        for rec in records {
            let bytes = postcard::to_stdvec(&rec).unwrap();
            let back: Record = postcard::from_bytes(&bytes).unwrap();
            assert_eq!(back, rec, "{}", rec.kind());
            // PartialEq on floats is not bit equality: compare the bytes once more.
            assert_eq!(postcard::to_stdvec(&back).unwrap(), bytes);
        }
    }
}
