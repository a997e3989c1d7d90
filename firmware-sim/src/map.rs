//! Between the controller's types and the wire codes.

use sixbar_control::{FaultReason, OperatorCommand, State, StateKind};
use sixbar_msgs::{ControllerFault, ControllerStateCode, OperatorCode};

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
        Some(FaultReason::ClockWentBackwards { .. }) => ControllerFault::Other,
    }
}

/// The controller command of an operator code.
pub fn operator_command(code: OperatorCode) -> OperatorCommand {
    match code {
        OperatorCode::Start => OperatorCommand::Start,
        OperatorCode::Pause => OperatorCommand::Pause,
        OperatorCode::Resume => OperatorCommand::Resume,
        OperatorCode::Stop => OperatorCommand::Stop,
        OperatorCode::EmergencyStop => OperatorCommand::EmergencyStop,
        OperatorCode::Reset => OperatorCommand::Reset,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixbar_hal::ErrorKind;

    #[test]
    fn operator_codes_map_one_to_one_by_name() {
        for code in OperatorCode::ALL {
            assert_eq!(operator_command(code).name(), code.name());
        }
    }

    #[test]
    fn states_and_faults() {
        assert_eq!(state_code(&State::Idle), ControllerStateCode::Idle);
        let run = State::Running {
            window: 1,
            time_in_window_us: 5,
        };
        assert_eq!(state_code(&run), ControllerStateCode::Running);
        assert_eq!(fault_code(&run), ControllerFault::None);
        let f = State::Fault(FaultReason::SensorTimeout { silent_us: 11_000 });
        assert_eq!(
            (state_code(&f), fault_code(&f)),
            (ControllerStateCode::Fault, ControllerFault::SensorTimeout)
        );
        let a = State::Fault(FaultReason::Actuator {
            bar: Some(2),
            kind: ErrorKind::OverForce,
        });
        assert_eq!(fault_code(&a), ControllerFault::Actuator);
        assert_eq!(
            fault_code(&State::Fault(FaultReason::HomingTimeout)),
            ControllerFault::RampTimeout
        );
    }
}
