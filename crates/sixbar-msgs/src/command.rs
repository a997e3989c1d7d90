//! The actuator command frame: firmware -> plant, one per control period.

use crate::{BAR_COUNT, Frame, FrameKind, Header, assert_layout};
use sixbar_hal::BankCommand;

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// How the plant shall treat a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CommandMode {
    /// Servo each bar towards its target length.
    Track = 1,
    /// Engage the brakes and hold the present lengths; the targets are ignored. Sent by a
    /// firmware that shuts down, so that the plant need not wait for its command timeout.
    Hold = 2,
}

impl CommandMode {
    /// The mode of a raw byte, if known.
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::Track),
            2 => Some(Self::Hold),
            _ => None,
        }
    }
}

/// The controller's state as the firmware reports it to observers (informational; the plant
/// does not act on it). Mirrors the states of `sixbar-control`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ControllerStateCode {
    /// Not known (e.g. a frame from a sender that does not report it).
    Unknown = 0,
    /// Not homed, moves nothing; waiting for Start.
    Idle = 1,
    /// Moving the bars to the retracted length.
    Homing = 2,
    /// Homed, holding the retracted length.
    Ready = 3,
    /// Running the gait.
    Running = 4,
    /// Gait clock frozen, bars held.
    Paused = 5,
    /// Retracting the bars after Stop or at the end of the gait.
    Stopping = 6,
    /// Holding the bars until Reset; see [`ControllerFault`].
    Fault = 7,
}

impl ControllerStateCode {
    /// The state of a raw byte; unknown values map to [`ControllerStateCode::Unknown`].
    pub const fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Idle,
            2 => Self::Homing,
            3 => Self::Ready,
            4 => Self::Running,
            5 => Self::Paused,
            6 => Self::Stopping,
            7 => Self::Fault,
            _ => Self::Unknown,
        }
    }

    /// A lower-case name for logs and CLI output.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::Idle => "idle",
            Self::Homing => "homing",
            Self::Ready => "ready",
            Self::Running => "running",
            Self::Paused => "paused",
            Self::Stopping => "stopping",
            Self::Fault => "fault",
        }
    }
}

/// Why the controller is in [`ControllerStateCode::Fault`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ControllerFault {
    /// No fault.
    None = 0,
    /// No fresh readings for longer than the sensor timeout.
    SensorTimeout = 1,
    /// A measured length left the allowed tracking error.
    TrackingError = 2,
    /// An actuator reported a fault (over-force, end stop, not homed).
    Actuator = 3,
    /// The bank refused a command.
    CommandRejected = 4,
    /// The operator pressed emergency stop.
    EmergencyStop = 5,
    /// A reading was NaN or infinite.
    NonFiniteReading = 6,
    /// Homing or stopping did not reach the retracted length in time.
    RampTimeout = 7,
    /// The gait gave up.
    Gait = 8,
    /// A measured length far outside the stroke (an encoder or unit error).
    ImplausibleReading = 9,
    /// Any other fault.
    Other = 255,
}

impl ControllerFault {
    /// The fault of a raw byte; unknown non-zero values map to [`ControllerFault::Other`].
    pub const fn from_u8(v: u8) -> Self {
        match v {
            0 => Self::None,
            1 => Self::SensorTimeout,
            2 => Self::TrackingError,
            3 => Self::Actuator,
            4 => Self::CommandRejected,
            5 => Self::EmergencyStop,
            6 => Self::NonFiniteReading,
            7 => Self::RampTimeout,
            8 => Self::Gait,
            9 => Self::ImplausibleReading,
            _ => Self::Other,
        }
    }

    /// A lower-case name for logs and CLI output.
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::SensorTimeout => "sensor-timeout",
            Self::TrackingError => "tracking-error",
            Self::Actuator => "actuator",
            Self::CommandRejected => "command-rejected",
            Self::EmergencyStop => "emergency-stop",
            Self::NonFiniteReading => "non-finite-reading",
            Self::RampTimeout => "ramp-timeout",
            Self::Gait => "gait",
            Self::ImplausibleReading => "implausible-reading",
            Self::Other => "other",
        }
    }
}

/// Bits of [`ActuatorCommandFrame::flags`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct CommandFlags(pub u8);

impl CommandFlags {
    /// The command was computed in a gait tick (the gait clock runs): the plant process starts
    /// its recording window at the first such command, as `sixbar simulate` does.
    pub const GAIT: u8 = 1 << 0;
    /// An operator command ([`OperatorFrame`](crate::OperatorFrame)) was applied at the start of
    /// the tick that computed this command: `sixbar ctl` tells from it that its command took.
    pub const OPERATOR_APPLIED: u8 = 1 << 1;
    /// An operator command was refused at the start of that tick (it does not apply in the
    /// controller's state, `docs/control.md`).
    pub const OPERATOR_REFUSED: u8 = 1 << 2;
    /// Both operator bits.
    pub const OPERATOR: u8 = Self::OPERATOR_APPLIED | Self::OPERATOR_REFUSED;

    /// Whether all bits of `mask` are set.
    pub const fn has(self, mask: u8) -> bool {
        self.0 & mask == mask
    }
}

/// Six target lengths for one control period (firmware -> plant). 64 bytes.
///
/// In lockstep the plant applies the command, advances exactly one control period and answers
/// with a [`SensorFrame`](crate::SensorFrame) whose `answers_sequence` is this frame's
/// `header.sequence`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::ActuatorCommandFrame")
)]
#[repr(C)]
pub struct ActuatorCommandFrame {
    /// Kind [`FrameKind::ActuatorCommand`]; `sequence` strictly increasing.
    pub header: Header,
    /// Index of the control period that computed this command (0 = first).
    pub tick: u64,
    /// The controller clock when the command was computed (microseconds).
    pub time_us: u64,
    /// The control period of the sender (microseconds).
    pub period_us: u32,
    /// [`CommandMode`] as a byte.
    pub mode: u8,
    /// [`ControllerStateCode`] as a byte.
    pub controller_state: u8,
    /// [`ControllerFault`] as a byte.
    pub controller_fault: u8,
    /// [`CommandFlags`] bits.
    pub flags: u8,
    /// Target length of each bar `L1..L6` (metres).
    pub target_length_m: [f32; BAR_COUNT],
}

assert_layout!(ActuatorCommandFrame, size = 64, align = 8, {
    header @ 0, tick @ 16, time_us @ 24, period_us @ 32, mode @ 36, controller_state @ 37,
    controller_fault @ 38, flags @ 39, target_length_m @ 40,
});

impl ActuatorCommandFrame {
    /// A [`CommandMode::Track`] frame for `command`.
    pub const fn track(
        session: u32,
        sequence: u64,
        tick: u64,
        time_us: u64,
        period_us: u32,
        command: &BankCommand,
    ) -> Self {
        Self {
            header: Header::new(FrameKind::ActuatorCommand, session, sequence),
            tick,
            time_us,
            period_us,
            mode: CommandMode::Track as u8,
            controller_state: ControllerStateCode::Unknown as u8,
            controller_fault: ControllerFault::None as u8,
            flags: 0,
            target_length_m: command.target_length_m,
        }
    }

    /// The same frame reporting the controller's state to observers.
    pub const fn with_state(mut self, state: ControllerStateCode, fault: ControllerFault) -> Self {
        self.controller_state = state as u8;
        self.controller_fault = fault as u8;
        self
    }

    /// The same frame with the [`CommandFlags::GAIT`] bit set or cleared.
    pub const fn with_gait(mut self, gait: bool) -> Self {
        self.flags = if gait {
            self.flags | CommandFlags::GAIT
        } else {
            self.flags & !CommandFlags::GAIT
        };
        self
    }

    /// The same frame with the operator bits ([`CommandFlags::OPERATOR_APPLIED`],
    /// [`CommandFlags::OPERATOR_REFUSED`]) set to those of `outcome`; other bits are ignored.
    pub const fn with_operator_outcome(mut self, outcome: u8) -> Self {
        self.flags = (self.flags & !CommandFlags::OPERATOR) | (outcome & CommandFlags::OPERATOR);
        self
    }

    /// The flags.
    pub const fn flags(&self) -> CommandFlags {
        CommandFlags(self.flags)
    }

    /// The same frame in another mode.
    pub const fn with_mode(mut self, mode: CommandMode) -> Self {
        self.mode = mode as u8;
        self
    }

    /// The mode, if the byte is a known one.
    pub const fn mode(&self) -> Option<CommandMode> {
        CommandMode::from_u8(self.mode)
    }

    /// The reported controller state.
    pub const fn controller_state(&self) -> ControllerStateCode {
        ControllerStateCode::from_u8(self.controller_state)
    }

    /// The reported controller fault.
    pub const fn controller_fault(&self) -> ControllerFault {
        ControllerFault::from_u8(self.controller_fault)
    }

    /// The HAL command carried by the frame (unchecked; see [`ActuatorCommandFrame::check`]).
    pub const fn bank_command(&self) -> BankCommand {
        BankCommand {
            target_length_m: self.target_length_m,
        }
    }
}

impl From<&ActuatorCommandFrame> for BankCommand {
    fn from(f: &ActuatorCommandFrame) -> Self {
        f.bank_command()
    }
}

impl Frame for ActuatorCommandFrame {
    const KIND: FrameKind = FrameKind::ActuatorCommand;
    const TYPE_NAME: &'static str = "sixbar::ActuatorCommandFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bank_command_round_trip_is_bit_exact() {
        let cmd = BankCommand {
            target_length_m: [0.18, 0.2, 0.21, 0.22, 0.25, f32::from_bits(0x3e6b_851f)],
        };
        let f = ActuatorCommandFrame::track(9, 4, 3, 3000, 1000, &cmd);
        let back = BankCommand::from(&f);
        assert_eq!(
            back.target_length_m.map(f32::to_bits),
            cmd.target_length_m.map(f32::to_bits)
        );
        assert_eq!(f.mode(), Some(CommandMode::Track));
        assert_eq!(f.header.sequence, 4);
        assert_eq!(f.header.session, 9);
    }

    #[test]
    fn codes_round_trip() {
        for s in 0..=7u8 {
            assert_eq!(ControllerStateCode::from_u8(s) as u8, s);
        }
        assert_eq!(
            ControllerStateCode::from_u8(200),
            ControllerStateCode::Unknown
        );
        for f in [0u8, 1, 2, 3, 4, 5, 6, 7, 8, 255] {
            assert_eq!(ControllerFault::from_u8(f) as u8, f);
        }
        assert_eq!(ControllerFault::from_u8(17), ControllerFault::Other);
        assert_eq!(CommandMode::from_u8(2), Some(CommandMode::Hold));
        assert_eq!(CommandMode::from_u8(0), None);
        let f = ActuatorCommandFrame::track(
            1,
            1,
            0,
            0,
            1000,
            &BankCommand {
                target_length_m: [0.2; 6],
            },
        )
        .with_state(ControllerStateCode::Fault, ControllerFault::SensorTimeout)
        .with_mode(CommandMode::Hold);
        assert_eq!(f.controller_state(), ControllerStateCode::Fault);
        assert_eq!(f.controller_fault(), ControllerFault::SensorTimeout);
        assert_eq!(f.mode(), Some(CommandMode::Hold));
        assert!(!f.flags().has(CommandFlags::GAIT));
        let g = f.with_gait(true);
        assert!(g.flags().has(CommandFlags::GAIT));
        assert!(!g.with_gait(false).flags().has(CommandFlags::GAIT));
        // the operator bits leave the gait bit alone, and only they are taken from the outcome
        let a = g.with_operator_outcome(CommandFlags::OPERATOR_APPLIED | 0xf8);
        assert_eq!(
            a.flags(),
            CommandFlags(CommandFlags::GAIT | CommandFlags::OPERATOR_APPLIED)
        );
        let r = a.with_operator_outcome(CommandFlags::OPERATOR_REFUSED);
        assert!(
            r.flags()
                .has(CommandFlags::OPERATOR_REFUSED | CommandFlags::GAIT)
        );
        assert!(!r.flags().has(CommandFlags::OPERATOR_APPLIED));
        assert_eq!(r.with_operator_outcome(0).flags(), g.flags());
    }
}
