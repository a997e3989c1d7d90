//! The operator command frame: operator (`sixbar ctl`, a GUI) -> firmware.

use crate::{Frame, FrameKind, Header, assert_layout};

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
}
