//! Checks a receiver applies before it acts on a command frame.

use crate::{ActuatorCommandFrame, CommandMode, FrameKind, assert_layout};
use core::fmt;
use sixbar_hal::BankCommand;

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Why a frame was refused. A refused frame is counted and never applied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rejection {
    /// `header.version` is not [`PROTOCOL_VERSION`](crate::PROTOCOL_VERSION).
    UnknownVersion {
        /// The version found.
        found: u16,
    },
    /// `header.kind` is not the kind expected on this channel.
    WrongKind {
        /// The kind byte found.
        found: u8,
    },
    /// An unknown [`CommandMode`] byte.
    UnknownMode {
        /// The mode byte found.
        found: u8,
    },
    /// A target length is NaN or infinite.
    NonFinite {
        /// Bar index `0..6`.
        bar: u8,
    },
    /// A target length lies outside the actuator stroke.
    OutOfStroke {
        /// Bar index `0..6`.
        bar: u8,
        /// The refused length (metres).
        length_m: f32,
    },
    /// The sequence number is not newer than the last accepted one (replayed or reordered).
    StaleSequence {
        /// The sequence number found.
        sequence: u64,
        /// The last sequence number accepted.
        last: u64,
    },
    /// The sequence number is newer than any sender reaches: above
    /// [`SequenceGuard::MAX_SEQUENCE`], or more than [`SequenceGuard::MAX_JUMP`] ahead of the
    /// last accepted one. Accepting it would make every later frame of the real sender stale.
    ImplausibleSequence {
        /// The sequence number found.
        sequence: u64,
        /// The last sequence number accepted (0: none).
        last: u64,
    },
    /// The frame's control period is not the receiver's (the two sides would disagree on
    /// time: one period of the sender would be a different stretch of the plant's time).
    PeriodMismatch {
        /// The sender's period (microseconds).
        found: u32,
        /// The receiver's period (microseconds).
        expected: u32,
    },
    /// An operator frame's command byte names no [`OperatorCode`](crate::OperatorCode).
    UnknownOperatorCommand {
        /// The command byte found.
        found: u8,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::UnknownVersion { found } => {
                write!(
                    f,
                    "unknown protocol version {found} (expected {})",
                    crate::PROTOCOL_VERSION
                )
            }
            Self::WrongKind { found } => write!(f, "wrong frame kind {found}"),
            Self::UnknownMode { found } => write!(f, "unknown command mode {found}"),
            Self::NonFinite { bar } => write!(f, "non-finite target length for bar L{}", bar + 1),
            Self::OutOfStroke { bar, length_m } => {
                write!(
                    f,
                    "target length {length_m} m for bar L{} is outside the stroke",
                    bar + 1
                )
            }
            Self::StaleSequence { sequence, last } => {
                write!(f, "stale sequence number {sequence} (last accepted {last})")
            }
            Self::ImplausibleSequence { sequence, last } => write!(
                f,
                "implausible sequence number {sequence} (last accepted {last}; at most {} \
                 ahead and {} in all)",
                SequenceGuard::MAX_JUMP,
                SequenceGuard::MAX_SEQUENCE
            ),
            Self::PeriodMismatch { found, expected } => write!(
                f,
                "control period {found} us, but this receiver runs at {expected} us (give both \
                 sides the same --period-us)"
            ),
            Self::UnknownOperatorCommand { found } => {
                write!(f, "unknown operator command {found}")
            }
        }
    }
}

impl core::error::Error for Rejection {}

impl Rejection {
    /// What it was, without its values.
    pub const fn reason(&self) -> RejectionReason {
        match self {
            Self::UnknownVersion { .. } => RejectionReason::UnknownVersion,
            Self::WrongKind { .. } => RejectionReason::WrongKind,
            Self::UnknownMode { .. } => RejectionReason::UnknownMode,
            Self::NonFinite { .. } => RejectionReason::NonFinite,
            Self::OutOfStroke { .. } => RejectionReason::OutOfStroke,
            Self::StaleSequence { .. } => RejectionReason::StaleSequence,
            Self::ImplausibleSequence { .. } => RejectionReason::ImplausibleSequence,
            Self::PeriodMismatch { .. } => RejectionReason::PeriodMismatch,
            Self::UnknownOperatorCommand { .. } => RejectionReason::UnknownOperatorCommand,
        }
    }

    /// The bar it names (0-based), if any.
    pub const fn bar(&self) -> Option<u8> {
        match self {
            Self::NonFinite { bar } | Self::OutOfStroke { bar, .. } => Some(*bar),
            _ => None,
        }
    }
}

/// What a [`Rejection`] was, as one byte: the reason a plant reports for the last command it
/// rejected in its sensor frames ([`PlantFlags::rejection`](crate::PlantFlags::rejection)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum RejectionReason {
    /// [`Rejection::UnknownVersion`].
    UnknownVersion = 1,
    /// [`Rejection::WrongKind`].
    WrongKind = 2,
    /// [`Rejection::UnknownMode`].
    UnknownMode = 3,
    /// [`Rejection::NonFinite`].
    NonFinite = 4,
    /// [`Rejection::OutOfStroke`].
    OutOfStroke = 5,
    /// [`Rejection::StaleSequence`].
    StaleSequence = 6,
    /// [`Rejection::ImplausibleSequence`].
    ImplausibleSequence = 7,
    /// [`Rejection::PeriodMismatch`].
    PeriodMismatch = 8,
    /// [`Rejection::UnknownOperatorCommand`].
    UnknownOperatorCommand = 9,
}

impl RejectionReason {
    /// The reason of a byte; `None` for 0 (no rejection) and unknown values.
    pub const fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::UnknownVersion,
            2 => Self::WrongKind,
            3 => Self::UnknownMode,
            4 => Self::NonFinite,
            5 => Self::OutOfStroke,
            6 => Self::StaleSequence,
            7 => Self::ImplausibleSequence,
            8 => Self::PeriodMismatch,
            9 => Self::UnknownOperatorCommand,
            _ => return None,
        })
    }

    /// In words, for messages ("its target length was outside the stroke").
    pub const fn describe(self) -> &'static str {
        match self {
            Self::UnknownVersion => "an unknown protocol version",
            Self::WrongKind => "a wrong frame kind",
            Self::UnknownMode => "an unknown command mode",
            Self::NonFinite => "a non-finite target length",
            Self::OutOfStroke => "a target length outside the plant's stroke",
            Self::StaleSequence => "a stale sequence number",
            Self::ImplausibleSequence => "an implausible sequence number",
            Self::PeriodMismatch => "another control period than the plant's",
            Self::UnknownOperatorCommand => "an unknown operator command",
        }
    }
}

/// The actuator stroke a command must stay within (metres, inclusive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandLimits {
    /// Retracted end stop.
    pub min_length_m: f32,
    /// Extended end stop.
    pub max_length_m: f32,
}

impl CommandLimits {
    /// The paper's stroke, 0.18-0.26 m (Table 3).
    pub const PAPER: Self = Self {
        min_length_m: 0.18,
        max_length_m: 0.26,
    };
}

impl ActuatorCommandFrame {
    /// Checks everything but the sequence number: protocol version, kind, mode, and that every
    /// target length is finite and within `limits` (also in [`CommandMode::Hold`], whose targets
    /// are not applied: a frame with garbage in it is refused whole).
    pub fn check(&self, limits: &CommandLimits) -> Result<(CommandMode, BankCommand), Rejection> {
        self.header.check(FrameKind::ActuatorCommand)?;
        let mode = self
            .mode()
            .ok_or(Rejection::UnknownMode { found: self.mode })?;
        for (bar, &l) in self.target_length_m.iter().enumerate() {
            if !l.is_finite() {
                return Err(Rejection::NonFinite { bar: bar as u8 });
            }
            if l < limits.min_length_m || l > limits.max_length_m {
                return Err(Rejection::OutOfStroke {
                    bar: bar as u8,
                    length_m: l,
                });
            }
        }
        Ok((mode, self.bank_command()))
    }
}

/// Accepts only strictly increasing sequence numbers, and refuses implausible ones: a sender
/// counts one per frame, so a number above [`Self::MAX_SEQUENCE`] or more than
/// [`Self::MAX_JUMP`] past the last accepted one comes from a damaged or foreign frame, and
/// accepting it would lock the real sender out for good (all its later frames stale).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SequenceGuard {
    last: u64,
}

impl SequenceGuard {
    /// The largest sequence number accepted (2^63 - 1: 292 000 years of frames at 1 MHz). Also
    /// leaves room for a sender's `+ 1` on any accepted number.
    pub const MAX_SEQUENCE: u64 = i64::MAX as u64;

    /// How far past the last accepted number a frame may jump: 2^20, about 17 minutes of
    /// frames lost at 1 kHz. A firmware that takes over continues from the plant's
    /// `answers_sequence`, so it jumps by about one; the first frame a guard sees (a restarted
    /// receiver) may carry any number up to [`Self::MAX_SEQUENCE`].
    pub const MAX_JUMP: u64 = 1 << 20;

    /// A guard that has accepted nothing yet (any sequence number >= 1 passes).
    pub const fn new() -> Self {
        Self { last: 0 }
    }

    /// The last accepted sequence number (0: none).
    pub const fn last(&self) -> u64 {
        self.last
    }

    /// Whether `sequence` would be accepted.
    pub const fn check(&self, sequence: u64) -> Result<(), Rejection> {
        let last = self.last;
        if sequence <= last {
            Err(Rejection::StaleSequence { sequence, last })
        } else if sequence > Self::MAX_SEQUENCE || (last != 0 && sequence - last > Self::MAX_JUMP) {
            Err(Rejection::ImplausibleSequence { sequence, last })
        } else {
            Ok(())
        }
    }

    /// Records `sequence` as accepted (call after every other check passed).
    pub fn commit(&mut self, sequence: u64) {
        self.last = self.last.max(sequence);
    }
}

/// Rejected command frames by reason. 24 bytes, part of the telemetry frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::RejectionCounters")
)]
#[repr(C)]
pub struct RejectionCounters {
    /// [`Rejection::UnknownVersion`].
    pub unknown_version: u32,
    /// [`Rejection::WrongKind`], [`Rejection::UnknownMode`],
    /// [`Rejection::UnknownOperatorCommand`] and [`Rejection::PeriodMismatch`].
    pub malformed: u32,
    /// [`Rejection::NonFinite`].
    pub non_finite: u32,
    /// [`Rejection::OutOfStroke`].
    pub out_of_stroke: u32,
    /// [`Rejection::StaleSequence`] and [`Rejection::ImplausibleSequence`].
    pub stale_sequence: u32,
    /// Zero.
    pub reserved: u32,
}

assert_layout!(RejectionCounters, size = 24, align = 4, {
    unknown_version @ 0, malformed @ 4, non_finite @ 8, out_of_stroke @ 12, stale_sequence @ 16, reserved @ 20,
});

impl RejectionCounters {
    /// No rejections.
    pub const ZERO: Self = Self {
        unknown_version: 0,
        malformed: 0,
        non_finite: 0,
        out_of_stroke: 0,
        stale_sequence: 0,
        reserved: 0,
    };

    /// Counts one rejection (saturating).
    pub fn record(&mut self, r: &Rejection) {
        let c = match r {
            Rejection::UnknownVersion { .. } => &mut self.unknown_version,
            Rejection::WrongKind { .. }
            | Rejection::UnknownMode { .. }
            | Rejection::UnknownOperatorCommand { .. }
            | Rejection::PeriodMismatch { .. } => &mut self.malformed,
            Rejection::NonFinite { .. } => &mut self.non_finite,
            Rejection::OutOfStroke { .. } => &mut self.out_of_stroke,
            Rejection::StaleSequence { .. } | Rejection::ImplausibleSequence { .. } => {
                &mut self.stale_sequence
            }
        };
        *c = c.saturating_add(1);
    }

    /// All rejections.
    pub const fn total(&self) -> u32 {
        self.unknown_version
            .saturating_add(self.malformed)
            .saturating_add(self.non_finite)
            .saturating_add(self.out_of_stroke)
            .saturating_add(self.stale_sequence)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Header, PROTOCOL_VERSION};
    extern crate std;

    fn frame(lengths: [f32; 6]) -> ActuatorCommandFrame {
        ActuatorCommandFrame::track(
            1,
            1,
            0,
            0,
            1000,
            &BankCommand {
                target_length_m: lengths,
            },
        )
    }

    #[test]
    fn good_frames_pass_bit_exact() {
        let f = frame([0.18, 0.19, 0.2, 0.21, 0.22, 0.26]);
        let (mode, cmd) = f.check(&CommandLimits::PAPER).unwrap();
        assert_eq!(mode, CommandMode::Track);
        assert_eq!(cmd.target_length_m, f.target_length_m);
    }

    #[test]
    fn bad_frames_are_refused_with_the_reason() {
        let lim = CommandLimits::PAPER;
        let mut f = frame([0.2; 6]);
        f.target_length_m[3] = f32::NAN;
        assert_eq!(f.check(&lim), Err(Rejection::NonFinite { bar: 3 }));
        f.target_length_m[3] = f32::NEG_INFINITY;
        assert_eq!(f.check(&lim), Err(Rejection::NonFinite { bar: 3 }));
        f.target_length_m[3] = 0.2;
        f.target_length_m[5] = 0.261;
        assert_eq!(
            f.check(&lim),
            Err(Rejection::OutOfStroke {
                bar: 5,
                length_m: 0.261
            })
        );
        f.target_length_m[5] = 0.179;
        assert!(matches!(
            f.check(&lim),
            Err(Rejection::OutOfStroke { bar: 5, .. })
        ));
        f.target_length_m[5] = 0.2;
        let hold_nan = ActuatorCommandFrame {
            target_length_m: [f32::NAN; 6],
            ..f
        }
        .with_mode(CommandMode::Hold);
        assert_eq!(hold_nan.check(&lim), Err(Rejection::NonFinite { bar: 0 }));
        let v2 = ActuatorCommandFrame {
            header: Header {
                version: PROTOCOL_VERSION + 1,
                ..f.header
            },
            ..f
        };
        assert_eq!(
            v2.check(&lim),
            Err(Rejection::UnknownVersion {
                found: PROTOCOL_VERSION + 1
            })
        );
        let m = ActuatorCommandFrame { mode: 9, ..f };
        assert_eq!(m.check(&lim), Err(Rejection::UnknownMode { found: 9 }));
        let k = ActuatorCommandFrame {
            header: Header {
                kind: FrameKind::Sensor as u8,
                ..f.header
            },
            ..f
        };
        assert_eq!(k.check(&lim), Err(Rejection::WrongKind { found: 2 }));
    }

    #[test]
    fn sequence_guard_accepts_only_newer() {
        let mut g = SequenceGuard::new();
        assert_eq!(
            g.check(0),
            Err(Rejection::StaleSequence {
                sequence: 0,
                last: 0
            })
        );
        g.check(1).unwrap();
        g.commit(1);
        g.check(5).unwrap();
        g.commit(5);
        assert_eq!(
            g.check(5),
            Err(Rejection::StaleSequence {
                sequence: 5,
                last: 5
            })
        );
        assert_eq!(
            g.check(3),
            Err(Rejection::StaleSequence {
                sequence: 3,
                last: 5
            })
        );
        g.commit(2);
        assert_eq!(g.last(), 5, "commit never goes backwards");
    }

    #[test]
    fn sequence_guard_refuses_implausible_numbers() {
        let implausible = |sequence, last| Err(Rejection::ImplausibleSequence { sequence, last });
        // a fresh guard (a restarted receiver) takes any number a sender reaches ...
        let mut g = SequenceGuard::new();
        assert_eq!(g.check(u64::MAX), implausible(u64::MAX, 0));
        assert_eq!(
            g.check(SequenceGuard::MAX_SEQUENCE + 1),
            implausible(SequenceGuard::MAX_SEQUENCE + 1, 0)
        );
        g.check(SequenceGuard::MAX_SEQUENCE).unwrap();
        g.check(7_000_000).unwrap();
        g.commit(7_000_000);
        // ... then no more than MAX_JUMP ahead, so one foreign frame cannot lock it
        let top = 7_000_000 + SequenceGuard::MAX_JUMP;
        g.check(top).unwrap();
        assert_eq!(g.check(top + 1), implausible(top + 1, 7_000_000));
        assert_eq!(g.check(u64::MAX), implausible(u64::MAX, 7_000_000));
        g.check(7_000_001).unwrap();
        let mut c = RejectionCounters::ZERO;
        c.record(&Rejection::ImplausibleSequence {
            sequence: u64::MAX,
            last: 1,
        });
        assert_eq!(c.stale_sequence, 1);
        let msg = std::format!("{}", g.check(u64::MAX).unwrap_err());
        assert!(msg.contains("implausible sequence number"), "{msg}");
    }

    #[test]
    fn counters_count_by_reason() {
        let mut c = RejectionCounters::ZERO;
        for r in [
            Rejection::UnknownVersion { found: 9 },
            Rejection::WrongKind { found: 3 },
            Rejection::UnknownMode { found: 0 },
            Rejection::NonFinite { bar: 0 },
            Rejection::OutOfStroke {
                bar: 1,
                length_m: 1.0,
            },
            Rejection::StaleSequence {
                sequence: 1,
                last: 1,
            },
            Rejection::StaleSequence {
                sequence: 1,
                last: 2,
            },
        ] {
            c.record(&r);
        }
        assert_eq!(
            (
                c.unknown_version,
                c.malformed,
                c.non_finite,
                c.out_of_stroke,
                c.stale_sequence
            ),
            (1, 2, 1, 1, 2)
        );
        assert_eq!(c.total(), 7);
        let mut sat = RejectionCounters {
            non_finite: u32::MAX,
            ..RejectionCounters::ZERO
        };
        sat.record(&Rejection::NonFinite { bar: 0 });
        assert_eq!(sat.non_finite, u32::MAX);
        assert_eq!(sat.total(), u32::MAX);
    }
}
