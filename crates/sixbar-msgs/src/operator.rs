//! The operator command frame, operator (`sixbar ctl`, a GUI) -> firmware, and its
//! acknowledgement, firmware -> operator.

use crate::{ControllerFault, ControllerStateCode, Frame, FrameKind, Header, assert_layout};

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// The operator commands of the controller's state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum OperatorCode {
    /// Home the bars and start the gait.
    Start = 1,
    /// Hold the bars where they are; the gait clock stops.
    Pause = 2,
    /// Continue a paused gait.
    Resume = 3,
    /// End the gait and hold the bars.
    Stop = 4,
    /// Emergency stop: hold immediately, only Reset leaves it.
    EmergencyStop = 5,
    /// Clear a fault or an emergency stop (the bars re-home on the next Start).
    Reset = 6,
}

impl OperatorCode {
    /// Every code, in wire order.
    pub const ALL: [Self; 6] = [
        Self::Start,
        Self::Pause,
        Self::Resume,
        Self::Stop,
        Self::EmergencyStop,
        Self::Reset,
    ];

    /// The code of a raw byte, if known.
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::Start),
            2 => Some(Self::Pause),
            3 => Some(Self::Resume),
            4 => Some(Self::Stop),
            5 => Some(Self::EmergencyStop),
            6 => Some(Self::Reset),
            _ => None,
        }
    }

    /// The name used on the command line (`sixbar ctl NAME`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Pause => "pause",
            Self::Resume => "resume",
            Self::Stop => "stop",
            Self::EmergencyStop => "estop",
            Self::Reset => "reset",
        }
    }
}

/// One operator command. 24 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::OperatorFrame")
)]
#[repr(C)]
pub struct OperatorFrame {
    /// Kind [`FrameKind::Operator`].
    pub header: Header,
    /// [`OperatorCode`] as a byte.
    pub command: u8,
    /// Zero.
    pub reserved: [u8; 7],
}

assert_layout!(OperatorFrame, size = 24, align = 8, { header @ 0, command @ 16, reserved @ 17 });

impl OperatorFrame {
    /// A frame carrying `command`.
    pub const fn new(session: u32, sequence: u64, command: OperatorCode) -> Self {
        Self {
            header: Header::new(FrameKind::Operator, session, sequence),
            command: command as u8,
            reserved: [0; 7],
        }
    }

    /// The command, if the byte is a known one.
    pub const fn command(&self) -> Option<OperatorCode> {
        OperatorCode::from_u8(self.command)
    }
}

impl Frame for OperatorFrame {
    const KIND: FrameKind = FrameKind::Operator;
    const TYPE_NAME: &'static str = "sixbar::OperatorFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}

/// What the firmware did with one operator frame ([`OperatorAckFrame::outcome`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum OperatorOutcome {
    /// The controller applied the command.
    Applied = 1,
    /// The command does not apply in the controller's state (`docs/control.md`): nothing
    /// changed.
    Refused = 2,
    /// The frame itself was refused (another protocol version, the wrong kind, an unknown
    /// command byte) and never reached the controller.
    InvalidFrame = 3,
}

impl OperatorOutcome {
    /// The outcome of a raw byte, if known.
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::Applied),
            2 => Some(Self::Refused),
            3 => Some(Self::InvalidFrame),
            _ => None,
        }
    }

    /// A lower-case name for logs and CLI output.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Applied => "applied",
            Self::Refused => "refused",
            Self::InvalidFrame => "invalid",
        }
    }
}

/// The firmware's answer to one operator frame (firmware -> operators), published right after
/// it handled the frame at the start of a tick. An operator tells its own answer by
/// `(operator_session, operator_sequence)`: the header of the frame it sent. 40 bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::OperatorAckFrame")
)]
#[repr(C)]
pub struct OperatorAckFrame {
    /// Kind [`FrameKind::OperatorAck`]; `session` is the firmware's (as in its command
    /// frames), `sequence` counts its acknowledgements from 1.
    pub header: Header,
    /// `header.session` of the acknowledged operator frame.
    pub operator_session: u32,
    /// The acknowledged frame's command byte, as received (an unknown one too).
    pub command: u8,
    /// [`OperatorOutcome`] as a byte.
    pub outcome: u8,
    /// [`ControllerStateCode`] as a byte: the controller's state right after the handling.
    pub controller_state: u8,
    /// [`ControllerFault`] as a byte, likewise.
    pub controller_fault: u8,
    /// `header.sequence` of the acknowledged operator frame.
    pub operator_sequence: u64,
    /// Index of the control period that handled it (the `tick` of that period's command frame).
    pub tick: u64,
}

assert_layout!(OperatorAckFrame, size = 40, align = 8, {
    header @ 0, operator_session @ 16, command @ 20, outcome @ 21, controller_state @ 22,
    controller_fault @ 23, operator_sequence @ 24, tick @ 32,
});

impl OperatorAckFrame {
    /// The acknowledgement number `sequence` of firmware `session` for `frame`, handled in
    /// `tick` with `outcome`, leaving the controller in `state` (`fault`).
    pub const fn new(
        session: u32,
        sequence: u64,
        frame: &OperatorFrame,
        outcome: OperatorOutcome,
        state: ControllerStateCode,
        fault: ControllerFault,
        tick: u64,
    ) -> Self {
        Self {
            header: Header::new(FrameKind::OperatorAck, session, sequence),
            operator_session: frame.header.session,
            command: frame.command,
            outcome: outcome as u8,
            controller_state: state as u8,
            controller_fault: fault as u8,
            operator_sequence: frame.header.sequence,
            tick,
        }
    }

    /// Whether this acknowledges the operator frame `session`/`sequence` sent.
    pub const fn acknowledges(&self, session: u32, sequence: u64) -> bool {
        self.operator_session == session && self.operator_sequence == sequence
    }

    /// The outcome, if the byte is a known one.
    pub const fn outcome(&self) -> Option<OperatorOutcome> {
        OperatorOutcome::from_u8(self.outcome)
    }

    /// The acknowledged command, if the byte is a known one.
    pub const fn command(&self) -> Option<OperatorCode> {
        OperatorCode::from_u8(self.command)
    }

    /// The controller's state after the handling.
    pub const fn controller_state(&self) -> ControllerStateCode {
        ControllerStateCode::from_u8(self.controller_state)
    }

    /// The controller's fault after the handling.
    pub const fn controller_fault(&self) -> ControllerFault {
        ControllerFault::from_u8(self.controller_fault)
    }
}

impl Frame for OperatorAckFrame {
    const KIND: FrameKind = FrameKind::OperatorAck;
    const TYPE_NAME: &'static str = "sixbar::OperatorAckFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for c in OperatorCode::ALL {
            assert_eq!(OperatorCode::from_u8(c as u8), Some(c));
            assert_eq!(OperatorFrame::new(1, 2, c).command(), Some(c));
        }
        assert_eq!(OperatorCode::from_u8(0), None);
        assert_eq!(OperatorCode::from_u8(7), None);
        let names: [&str; 6] = OperatorCode::ALL.map(OperatorCode::name);
        assert_eq!(
            names,
            ["start", "pause", "resume", "stop", "estop", "reset"]
        );
    }

    #[test]
    fn outcomes_round_trip() {
        for o in [
            OperatorOutcome::Applied,
            OperatorOutcome::Refused,
            OperatorOutcome::InvalidFrame,
        ] {
            assert_eq!(OperatorOutcome::from_u8(o as u8), Some(o));
        }
        assert_eq!(OperatorOutcome::from_u8(0), None);
        assert_eq!(OperatorOutcome::from_u8(4), None);
        assert_eq!(OperatorOutcome::Applied.name(), "applied");
        assert_eq!(OperatorOutcome::Refused.name(), "refused");
        assert_eq!(OperatorOutcome::InvalidFrame.name(), "invalid");
    }

    #[test]
    fn an_ack_names_the_frame_it_answers() {
        let sent = OperatorFrame::new(0xdead_beef, 3, OperatorCode::Pause);
        let a = OperatorAckFrame::new(
            7,
            12,
            &sent,
            OperatorOutcome::Refused,
            ControllerStateCode::Homing,
            ControllerFault::None,
            4711,
        );
        assert_eq!(a.header.check(FrameKind::OperatorAck), Ok(()));
        assert_eq!((a.header.session, a.header.sequence), (7, 12));
        assert!(a.acknowledges(0xdead_beef, 3));
        assert!(!a.acknowledges(0xdead_beef, 2));
        assert!(!a.acknowledges(1, 3));
        assert_eq!(a.command(), Some(OperatorCode::Pause));
        assert_eq!(a.outcome(), Some(OperatorOutcome::Refused));
        assert_eq!(a.controller_state(), ControllerStateCode::Homing);
        assert_eq!(a.controller_fault(), ControllerFault::None);
        assert_eq!(a.tick, 4711);
        // an unknown command byte is acknowledged as it came
        let mut bad = sent;
        bad.command = 42;
        let b = OperatorAckFrame::new(
            7,
            13,
            &bad,
            OperatorOutcome::InvalidFrame,
            ControllerStateCode::Fault,
            ControllerFault::EmergencyStop,
            4712,
        );
        assert_eq!((b.command, b.command()), (42, None));
        assert_eq!(b.outcome(), Some(OperatorOutcome::InvalidFrame));
        assert_eq!(b.controller_fault(), ControllerFault::EmergencyStop);
    }
}
