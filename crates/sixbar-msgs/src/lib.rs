//! The wire frames of the sixbar stack: what crosses a process boundary (iceoryx2 shared memory),
//! a byte link (postcard) or a log file.
//!
//! Every frame is `#[repr(C)]`, fixed size, 8-byte aligned and free of implicit padding (all
//! spare bytes are explicit `reserved` fields, zero on send), so that it can be
//! * placed in shared memory as it is (iceoryx2 `ZeroCopySend`, feature `iceoryx2`, with an
//!   explicit language-independent type name such as `sixbar::SensorFrame`),
//! * mirrored field by field by a `ctypes.Structure` in Python or a C struct,
//! * encoded with postcard through its serde derives for byte links and logs.
//!
//! Sizes, alignments and every field offset are asserted at compile time; `docs/protocol.md`
//! documents the same layout. Each frame starts with a [`Header`] that carries
//! [`PROTOCOL_VERSION`], the frame kind, the sender's session id and a sequence number.
//!
//! | frame | direction | type name |
//! | --- | --- | --- |
//! | [`ActuatorCommandFrame`] | firmware -> plant | `sixbar::ActuatorCommandFrame` |
//! | [`SensorFrame`] | plant -> firmware | `sixbar::SensorFrame` |
//! | [`TelemetryFrame`] | plant -> observers | `sixbar::TelemetryFrame` |
//! | [`OperatorFrame`] | operator -> firmware | `sixbar::OperatorFrame` |
//! | [`PlantInfoFrame`] | plant -> controllers, once (history) | `sixbar::PlantInfoFrame` |
//! | [`OperatorAckFrame`] | firmware -> operator, one per operator frame | `sixbar::OperatorAckFrame` |
//!
//! Incoming actuator commands are checked with [`ActuatorCommandFrame::check`] and
//! [`SequenceGuard`]; a [`Rejection`] is counted in [`RejectionCounters`] and never applied.
#![no_std]
// The only unsafe code is the `unsafe impl ZeroCopySend` that iceoryx2's derive generates; its
// contract (same layout in every process and language) is what the layout asserts check.
#![cfg_attr(not(feature = "iceoryx2"), forbid(unsafe_code))]
#![warn(missing_docs)]

mod check;
mod command;
#[cfg(feature = "control")]
pub mod control;
mod info;
mod operator;
mod sensor;
mod telemetry;

pub use check::{CommandLimits, Rejection, RejectionCounters, RejectionReason, SequenceGuard};
pub use command::{
    ActuatorCommandFrame, CommandFlags, CommandMode, ControllerFault, ControllerStateCode,
};
pub use info::{PlantInfoFrame, PlantMismatch};
pub use operator::{OperatorAckFrame, OperatorCode, OperatorFrame, OperatorOutcome};
pub use sensor::{PlantFlags, SensorFrame};
pub use telemetry::TelemetryFrame;

pub use sixbar_hal::{BAR_COUNT, NODE_COUNT};

/// Number of strings of the robot (Table 1, corrected).
pub const STRING_COUNT: usize = 24;

/// Version of the frame layouts in this crate. A receiver rejects any other value: a changed
/// layout gets a new version (and, for shared memory, changed sizes also make iceoryx2 refuse to
/// connect mismatched peers).
///
/// History: 1, the first layouts; 2, `SensorFrame::publish_monotonic_ns` (136 -> 144 bytes).
/// [`PlantInfoFrame`] (kind 5) and [`OperatorAckFrame`] (kind 6) came later within version 2:
/// neither changes another layout, and a peer that does not know one simply never opens its
/// service.
pub const PROTOCOL_VERSION: u16 = 2;

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// What a frame is, so that a byte-link receiver or a log reader can tell frames apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FrameKind {
    /// [`ActuatorCommandFrame`].
    ActuatorCommand = 1,
    /// [`SensorFrame`].
    Sensor = 2,
    /// [`TelemetryFrame`].
    Telemetry = 3,
    /// [`OperatorFrame`].
    Operator = 4,
    /// [`PlantInfoFrame`].
    PlantInfo = 5,
    /// [`OperatorAckFrame`].
    OperatorAck = 6,
}

impl FrameKind {
    /// The kind of a raw header byte, if known.
    pub const fn from_u8(v: u8) -> Option<Self> {
        match v {
            1 => Some(Self::ActuatorCommand),
            2 => Some(Self::Sensor),
            3 => Some(Self::Telemetry),
            4 => Some(Self::Operator),
            5 => Some(Self::PlantInfo),
            6 => Some(Self::OperatorAck),
            _ => None,
        }
    }
}

/// The first 16 bytes of every frame.
///
/// | offset | size | field |
/// | --- | --- | --- |
/// | 0 | 2 | `version` |
/// | 2 | 1 | `kind` ([`FrameKind`]) |
/// | 3 | 1 | `reserved` |
/// | 4 | 4 | `session` |
/// | 8 | 8 | `sequence` |
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::Header")
)]
#[repr(C)]
pub struct Header {
    /// [`PROTOCOL_VERSION`] of the sender.
    pub version: u16,
    /// [`FrameKind`] as a byte.
    pub kind: u8,
    /// Zero.
    pub reserved: u8,
    /// Identifies one run of the sending process; a new value means the sender restarted.
    pub session: u32,
    /// Per sender and frame kind, strictly increasing from 1.
    pub sequence: u64,
}

impl Header {
    /// A header of this crate's protocol version.
    pub const fn new(kind: FrameKind, session: u32, sequence: u64) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            kind: kind as u8,
            reserved: 0,
            session,
            sequence,
        }
    }

    /// Checks the protocol version and the frame kind.
    pub const fn check(&self, kind: FrameKind) -> Result<(), Rejection> {
        if self.version != PROTOCOL_VERSION {
            return Err(Rejection::UnknownVersion {
                found: self.version,
            });
        }
        if self.kind != kind as u8 {
            return Err(Rejection::WrongKind { found: self.kind });
        }
        Ok(())
    }
}

/// Implemented by every frame type.
pub trait Frame: Copy + core::fmt::Debug {
    /// The kind written into [`Header::kind`].
    const KIND: FrameKind;
    /// The language-independent type name (also the iceoryx2 type name).
    const TYPE_NAME: &'static str;
    /// The frame's header.
    fn header(&self) -> &Header;
}

macro_rules! assert_layout {
    ($ty:ty, size = $size:expr, align = $align:expr, { $($field:ident @ $off:expr),* $(,)? }) => {
        const _: () = {
            assert!(core::mem::size_of::<$ty>() == $size, concat!("size of ", stringify!($ty)));
            assert!(core::mem::align_of::<$ty>() == $align, concat!("alignment of ", stringify!($ty)));
            $( assert!(core::mem::offset_of!($ty, $field) == $off,
                concat!("offset of ", stringify!($ty), "::", stringify!($field))); )*
        };
    };
}
pub(crate) use assert_layout;

assert_layout!(Header, size = 16, align = 8, { version @ 0, kind @ 2, reserved @ 3, session @ 4, sequence @ 8 });

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_check_refuses_other_versions_and_kinds() {
        let h = Header::new(FrameKind::Sensor, 7, 3);
        assert_eq!(h.check(FrameKind::Sensor), Ok(()));
        assert_eq!(
            h.check(FrameKind::Telemetry),
            Err(Rejection::WrongKind { found: 2 })
        );
        let old = Header {
            version: PROTOCOL_VERSION + 1,
            ..h
        };
        assert_eq!(
            old.check(FrameKind::Sensor),
            Err(Rejection::UnknownVersion {
                found: PROTOCOL_VERSION + 1
            })
        );
    }

    #[test]
    fn frame_kinds_round_trip() {
        for k in [
            FrameKind::ActuatorCommand,
            FrameKind::Sensor,
            FrameKind::Telemetry,
            FrameKind::Operator,
            FrameKind::PlantInfo,
            FrameKind::OperatorAck,
        ] {
            assert_eq!(FrameKind::from_u8(k as u8), Some(k));
        }
        assert_eq!(FrameKind::from_u8(0), None);
        assert_eq!(FrameKind::from_u8(7), None);
    }

    fn telemetry() -> TelemetryFrame {
        let mut t = TelemetryFrame::new(42, 17);
        t.time_us = 17_000;
        t.answers_sequence = 16;
        for i in 0..NODE_COUNT {
            t.node_position_m[i] = [0.1 * i as f64, -0.05 * i as f64, 0.01 + 1e-9 * i as f64];
            t.contact_normal_n[i] = if i % 3 == 0 { 4.25 } else { 0.0 };
            t.contact_friction_n[i] = [0.01 * i as f64, -0.02, 0.0];
        }
        t.string_tension_n = core::array::from_fn(|k| 10.0 + k as f64 / 3.0);
        t.center_of_mass_m = [0.3, -0.1, 0.21];
        t.rejections.stale_sequence = 2;
        t
    }

    /// Encodes with postcard into a stack buffer and decodes again.
    fn postcard_round_trip<T>(frame: &T) -> (T, usize)
    where
        T: serde::Serialize + serde::de::DeserializeOwned,
    {
        let mut buf = [0u8; 2048];
        let used = postcard::to_slice(frame, &mut buf).expect("encode").len();
        let back: T = postcard::from_bytes(&buf[..used]).expect("decode");
        (back, used)
    }

    #[test]
    fn every_frame_survives_postcard() {
        use sixbar_hal::BankCommand;
        let cmd = ActuatorCommandFrame::track(
            3,
            1_000_000,
            999_999,
            999_999_000,
            1000,
            &BankCommand {
                target_length_m: [0.18, 0.19, 0.2, 0.21, 0.22, 0.26],
            },
        );
        let (back, n) = postcard_round_trip(&cmd);
        assert_eq!(back, cmd);
        assert!(
            n < core::mem::size_of::<ActuatorCommandFrame>(),
            "varints make it smaller: {n}"
        );

        let mut r = sixbar_hal::BankReadings {
            time_us: 5,
            ground_contact: 0x0801,
            ..Default::default()
        };
        r.actuators[0].length_m = 0.2;
        let s = SensorFrame::new(3, 8, 7, &r);
        assert_eq!(postcard_round_trip(&s).0, s);

        let t = telemetry();
        let (back, n) = postcard_round_trip(&t);
        assert_eq!(back, t);
        assert!(n <= core::mem::size_of::<TelemetryFrame>() + 16);

        let o = OperatorFrame::new(1, 2, OperatorCode::EmergencyStop);
        assert_eq!(postcard_round_trip(&o).0, o);

        let i = PlantInfoFrame::new(3, 1000, 125_000, (0.18, 0.26), 1e-4, 0.05, 400.0, true);
        assert_eq!(postcard_round_trip(&i).0, i);

        let a = OperatorAckFrame::new(
            9,
            1,
            &OperatorFrame::new(u32::MAX, u64::MAX, OperatorCode::Start),
            OperatorOutcome::Applied,
            ControllerStateCode::Homing,
            ControllerFault::None,
            123_456,
        );
        assert_eq!(postcard_round_trip(&a).0, a);
    }

    #[test]
    fn postcard_refuses_truncated_input() {
        let t = telemetry();
        let mut buf = [0u8; 2048];
        let used = postcard::to_slice(&t, &mut buf).unwrap().len();
        assert!(postcard::from_bytes::<TelemetryFrame>(&buf[..used - 1]).is_err());
    }

    #[cfg(feature = "iceoryx2")]
    #[test]
    fn iceoryx2_type_names_are_explicit() {
        fn name<T: ZeroCopySend>() -> &'static str {
            // SAFETY: only reads the type name; the layouts are asserted above.
            unsafe { <T as ZeroCopySend>::type_name() }
        }
        assert_eq!(
            name::<ActuatorCommandFrame>(),
            ActuatorCommandFrame::TYPE_NAME
        );
        assert_eq!(name::<SensorFrame>(), SensorFrame::TYPE_NAME);
        assert_eq!(name::<TelemetryFrame>(), TelemetryFrame::TYPE_NAME);
        assert_eq!(name::<OperatorFrame>(), OperatorFrame::TYPE_NAME);
        assert_eq!(name::<PlantInfoFrame>(), PlantInfoFrame::TYPE_NAME);
        assert_eq!(name::<OperatorAckFrame>(), OperatorAckFrame::TYPE_NAME);
        assert_eq!(name::<Header>(), "sixbar::Header");
    }
}
