//! The plant side's admission of command frames: checked, counted, never applied when bad.

use sixbar_hal::BankCommand;
use sixbar_msgs::{
    ActuatorCommandFrame, CommandLimits, CommandMode, Rejection, RejectionCounters, SequenceGuard,
};

/// Checks every incoming [`ActuatorCommandFrame`] in this order: protocol version and kind,
/// sequence number (strictly newer than the last accepted and plausible, see
/// [`SequenceGuard`]), the control period (with [`CommandGate::with_period`]), mode, finite
/// lengths within the stroke. A rejected frame changes nothing but the counters.
#[derive(Clone, Debug, PartialEq)]
pub struct CommandGate {
    limits: CommandLimits,
    period_us: Option<u32>,
    sequence: SequenceGuard,
    counters: RejectionCounters,
    accepted: u64,
    last_rejection: Option<Rejection>,
}

/// A command that passed the gate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Admitted {
    /// The frame's sequence number.
    pub sequence: u64,
    /// Track or hold.
    pub mode: CommandMode,
    /// The target lengths.
    pub command: BankCommand,
}

impl CommandGate {
    /// A gate for the actuator stroke `limits`.
    pub const fn new(limits: CommandLimits) -> Self {
        Self {
            limits,
            period_us: None,
            sequence: SequenceGuard::new(),
            counters: RejectionCounters::ZERO,
            accepted: 0,
            last_rejection: None,
        }
    }

    /// Also refuses frames whose control period is not `period_us` ([`Rejection::PeriodMismatch`]).
    pub const fn with_period(mut self, period_us: u32) -> Self {
        self.period_us = Some(period_us);
        self
    }

    /// Admits or rejects `frame`.
    pub fn admit(&mut self, frame: &ActuatorCommandFrame) -> Result<Admitted, Rejection> {
        let period = |expected| {
            if frame.period_us == expected {
                Ok(())
            } else {
                Err(Rejection::PeriodMismatch {
                    found: frame.period_us,
                    expected,
                })
            }
        };
        let result = frame
            .header
            .check(sixbar_msgs::FrameKind::ActuatorCommand)
            .and_then(|()| self.sequence.check(frame.header.sequence))
            .and_then(|()| self.period_us.map_or(Ok(()), period))
            .and_then(|()| frame.check(&self.limits));
        match result {
            Ok((mode, command)) => {
                self.sequence.commit(frame.header.sequence);
                self.accepted += 1;
                self.last_rejection = None;
                Ok(Admitted {
                    sequence: frame.header.sequence,
                    mode,
                    command,
                })
            }
            Err(r) => {
                self.counters.record(&r);
                self.last_rejection = Some(r);
                Err(r)
            }
        }
    }

    /// Rejections so far, by reason.
    pub fn counters(&self) -> RejectionCounters {
        self.counters
    }

    /// Frames accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// The last accepted sequence number (0: none).
    pub fn last_sequence(&self) -> u64 {
        self.sequence.last()
    }

    /// Whether the most recent frame was rejected, and why.
    pub fn last_rejection(&self) -> Option<Rejection> {
        self.last_rejection
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixbar_msgs::{Header, PROTOCOL_VERSION};

    fn frame(seq: u64, l: f32) -> ActuatorCommandFrame {
        ActuatorCommandFrame::track(
            1,
            seq,
            seq,
            0,
            1000,
            &BankCommand {
                target_length_m: [l; 6],
            },
        )
    }

    #[test]
    fn admits_in_order_and_counts_every_reason() {
        let mut g = CommandGate::new(CommandLimits::PAPER);
        assert_eq!(g.admit(&frame(1, 0.2)).unwrap().sequence, 1);
        assert_eq!(
            g.admit(&frame(1, 0.2)),
            Err(Rejection::StaleSequence {
                sequence: 1,
                last: 1
            })
        );
        assert_eq!(
            g.admit(&frame(2, f32::NAN)),
            Err(Rejection::NonFinite { bar: 0 })
        );
        assert!(matches!(
            g.admit(&frame(2, 0.5)),
            Err(Rejection::OutOfStroke { bar: 0, .. })
        ));
        let mut v = frame(2, 0.2);
        v.header = Header {
            version: PROTOCOL_VERSION + 7,
            ..v.header
        };
        assert!(matches!(g.admit(&v), Err(Rejection::UnknownVersion { .. })));
        assert!(g.last_rejection().is_some());
        // a rejected frame does not consume its sequence number
        let ok = g.admit(&frame(2, 0.25)).unwrap();
        assert_eq!(
            (ok.sequence, ok.mode, ok.command.target_length_m[0]),
            (2, CommandMode::Track, 0.25)
        );
        assert_eq!(g.last_rejection(), None);
        let c = g.counters();
        assert_eq!(
            (
                c.stale_sequence,
                c.non_finite,
                c.out_of_stroke,
                c.unknown_version,
                c.total()
            ),
            (1, 1, 1, 1, 4)
        );
        assert_eq!((g.accepted(), g.last_sequence()), (2, 2));
    }

    #[test]
    fn a_foreign_frame_with_a_huge_sequence_number_does_not_lock_the_sender_out() {
        let mut g = CommandGate::new(CommandLimits::PAPER);
        g.admit(&frame(1, 0.2)).unwrap();
        for rogue in [u64::MAX, 1 + SequenceGuard::MAX_JUMP + 1] {
            assert!(matches!(
                g.admit(&frame(rogue, 0.2)),
                Err(Rejection::ImplausibleSequence { last: 1, .. })
            ));
        }
        for s in 2..100 {
            assert_eq!(g.admit(&frame(s, 0.2)).unwrap().sequence, s);
        }
        assert_eq!(g.counters().stale_sequence, 2);
    }

    #[test]
    fn a_gate_with_a_period_refuses_frames_of_another() {
        let mut g = CommandGate::new(CommandLimits::PAPER).with_period(500);
        assert_eq!(
            g.admit(&frame(1, 0.2)),
            Err(Rejection::PeriodMismatch {
                found: 1000,
                expected: 500
            })
        );
        assert_eq!(g.counters().malformed, 1);
        let mut ok = frame(1, 0.2);
        ok.period_us = 500;
        assert_eq!(g.admit(&ok).unwrap().sequence, 1);
        // without a period, any is admitted
        let mut g = CommandGate::new(CommandLimits::PAPER);
        assert!(g.admit(&frame(1, 0.2)).is_ok());
    }

    #[test]
    fn stale_check_precedes_value_checks() {
        let mut g = CommandGate::new(CommandLimits::PAPER);
        g.admit(&frame(5, 0.2)).unwrap();
        assert!(matches!(
            g.admit(&frame(3, f32::NAN)),
            Err(Rejection::StaleSequence { .. })
        ));
    }
}
