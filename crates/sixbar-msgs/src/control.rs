//! Between the controller's types (`sixbar-control`) and the wire codes, for every side that
//! speaks both: the firmware, the recorder, replay. Behind the `control` feature.

use crate::{ControllerFault, ControllerStateCode, OperatorCode};
use sixbar_control::{FaultReason, OperatorCommand, State, StateKind};

/// The wire code of a controller state.
pub fn state_code(state: &State) -> ControllerStateCode {
    match state.kind() {
        StateKind::Idle => ControllerStateCode::Idle,
        StateKind::Homing => ControllerStateCode::Homing,
        StateKind::Ready => ControllerStateCode::Ready,
        StateKind::Running => ControllerStateCode::Running,
        StateKind::Paused => ControllerStateCode::Paused,
        StateKind::Stopping => ControllerStateCode::Stopping,
        StateKind::Fault => ControllerStateCode::Fault,
    }
}

/// The wire code of a fault reason (`None` outside `Fault`).
pub fn fault_code(state: &State) -> ControllerFault {
    match state.fault() {
        None => ControllerFault::None,
        Some(FaultReason::SensorTimeout { .. }) => ControllerFault::SensorTimeout,
        Some(FaultReason::TrackingError { .. }) => ControllerFault::TrackingError,
        Some(FaultReason::Actuator { .. }) => ControllerFault::Actuator,
        Some(FaultReason::CommandRejected { .. }) => ControllerFault::CommandRejected,
        Some(FaultReason::EmergencyStop) => ControllerFault::EmergencyStop,
        Some(FaultReason::NonFiniteReading(_)) => ControllerFault::NonFiniteReading,
        Some(FaultReason::HomingTimeout | FaultReason::StopTimeout) => ControllerFault::RampTimeout,
        Some(FaultReason::Gait(_)) => ControllerFault::Gait,
        Some(FaultReason::ImplausibleReading { .. }) => ControllerFault::ImplausibleReading,
        Some(FaultReason::ClockWentBackwards { .. } | FaultReason::ReadingClockAhead { .. }) => {
            ControllerFault::Other
        }
    }
}

impl From<OperatorCommand> for OperatorCode {
    fn from(cmd: OperatorCommand) -> Self {
        match cmd {
            OperatorCommand::Start => Self::Start,
            OperatorCommand::Pause => Self::Pause,
            OperatorCommand::Resume => Self::Resume,
            OperatorCommand::Stop => Self::Stop,
            OperatorCommand::EmergencyStop => Self::EmergencyStop,
            OperatorCommand::Reset => Self::Reset,
        }
    }
}

impl From<OperatorCode> for OperatorCommand {
    fn from(code: OperatorCode) -> Self {
        match code {
            OperatorCode::Start => Self::Start,
            OperatorCode::Pause => Self::Pause,
            OperatorCode::Resume => Self::Resume,
            OperatorCode::Stop => Self::Stop,
            OperatorCode::EmergencyStop => Self::EmergencyStop,
            OperatorCode::Reset => Self::Reset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operator_codes_round_trip() {
        for cmd in OperatorCommand::ALL {
            assert_eq!(OperatorCommand::from(OperatorCode::from(cmd)), cmd);
        }
    }

    #[test]
    fn states_and_faults_map() {
        assert_eq!(state_code(&State::Idle), ControllerStateCode::Idle);
        assert_eq!(fault_code(&State::Idle), ControllerFault::None);
        let f = State::Fault(FaultReason::SensorTimeout { silent_us: 5 });
        assert_eq!(state_code(&f), ControllerStateCode::Fault);
        assert_eq!(fault_code(&f), ControllerFault::SensorTimeout);
        assert_eq!(
            fault_code(&State::Fault(FaultReason::StopTimeout)),
            ControllerFault::RampTimeout
        );
    }
}
