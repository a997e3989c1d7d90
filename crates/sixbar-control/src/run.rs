//! The reference run: a gait on the no_std [`MockBank`] at a fixed period, from `Start` until
//! the controller is `Ready` again. `sixbar gait` and the Cortex-M firmware both run exactly
//! this loop, so their digests are comparable.

use crate::controller::{Controller, drive};
use crate::digest::CommandDigest;
use crate::gait::Gait;
use crate::state::{FaultReason, OperatorCommand, Refusal, State};
use core::fmt;
use sixbar_hal::mock::MockBank;
use sixbar_hal::{ActuatorBank, BankCommand};

/// The outcome of a completed reference run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunReport {
    /// Ticks executed, homing and stopping included.
    pub ticks: u64,
    /// Digest of the commands of the gait ticks (those with `gait_time_us`), and their count.
    pub digest: CommandDigest,
    /// Controller time of the last tick (microseconds).
    pub end_us: u64,
    /// Final state (`Ready`).
    pub state: State,
    /// Ticks in which any bar was rate limited.
    pub rate_limited_ticks: u64,
    /// Ticks in which any target was clamped to the stroke.
    pub stroke_limited_ticks: u64,
}

/// Why a reference run did not complete.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RunError {
    /// The period is zero.
    ZeroPeriod,
    /// `Start` was refused.
    Refused(Refusal),
    /// The controller faulted.
    Fault {
        /// Controller time (microseconds).
        at_us: u64,
        /// Why.
        reason: FaultReason,
    },
    /// Not `Ready` again after this many ticks.
    TickLimit(u64),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ZeroPeriod => f.write_str("the control period must be > 0"),
            Self::Refused(r) => fmt::Display::fmt(r, f),
            Self::Fault { at_us, reason } => write!(f, "fault at {at_us} us: {reason}"),
            Self::TickLimit(n) => write!(f, "the gait did not finish within {n} ticks"),
        }
    }
}

impl core::error::Error for RunError {}

/// Runs `ctrl` on `bank` with ticks at `t = 0, period, 2 period, ...` (the bank's clock is set
/// to `t` before each read): `Start` at `t = 0`, then [`drive`] every period until the
/// controller is `Ready` after the gait, at most `max_ticks` ticks. `on_gait_tick(gait_time_us,
/// command)` is called for every tick that reports a gait time, in order; the digest covers
/// exactly those commands.
pub fn run_on_mock<G: Gait>(
    ctrl: &mut Controller<G>,
    bank: &mut MockBank,
    period_us: u64,
    max_ticks: u64,
    on_gait_tick: impl FnMut(u64, &BankCommand),
) -> Result<RunReport, RunError> {
    run_on_bank(
        ctrl,
        bank,
        period_us,
        max_ticks,
        |b, t_us| b.now_us = t_us,
        on_gait_tick,
    )
}

/// [`run_on_mock`] on any [`ActuatorBank`] (a board's driver, a simulator): `before_tick(bank,
/// t_us)` runs before each tick at controller time `t_us`, to set a simulated clock or, on
/// hardware, to wait for the period's timer. Same loop, same digest for the same readings.
pub fn run_on_bank<B: ActuatorBank, G: Gait>(
    ctrl: &mut Controller<G>,
    bank: &mut B,
    period_us: u64,
    max_ticks: u64,
    mut before_tick: impl FnMut(&mut B, u64),
    mut on_gait_tick: impl FnMut(u64, &BankCommand),
) -> Result<RunReport, RunError> {
    if period_us == 0 {
        return Err(RunError::ZeroPeriod);
    }
    ctrl.handle(0, OperatorCommand::Start)
        .map_err(RunError::Refused)?;
    let mut digest = CommandDigest::new();
    let (mut rate_limited_ticks, mut stroke_limited_ticks) = (0, 0);
    let mut t: u64 = 0;
    let mut ticks: u64 = 0;
    while ticks < max_ticks {
        before_tick(bank, t);
        let out = drive(ctrl, bank, t);
        ticks += 1;
        rate_limited_ticks += u64::from(out.rate_limited != 0);
        stroke_limited_ticks += u64::from(out.stroke_limited != 0);
        if let Some(g) = out.gait_time_us {
            digest.push(&out.command);
            on_gait_tick(g, &out.command);
        }
        match out.state {
            State::Fault(reason) => return Err(RunError::Fault { at_us: t, reason }),
            State::Ready if digest.count() > 0 => {
                return Ok(RunReport {
                    ticks,
                    digest,
                    end_us: t,
                    state: out.state,
                    rate_limited_ticks,
                    stroke_limited_ticks,
                });
            }
            _ => {}
        }
        t = t.saturating_add(period_us);
    }
    Err(RunError::TickLimit(max_ticks))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControllerConfig, TimetableGait};
    use sixbar_hal::{BankReadings, ErrorType};

    /// A bank of one's own: the mock behind a driver with its own clock.
    struct Board {
        chip: MockBank,
        clock_us: u64,
    }

    impl ErrorType for Board {
        type Error = <MockBank as ErrorType>::Error;
    }

    impl ActuatorBank for Board {
        fn read(&mut self) -> Result<BankReadings, Self::Error> {
            self.chip.now_us = self.clock_us;
            self.chip.read()
        }
        fn command(&mut self, command: &BankCommand) -> Result<(), Self::Error> {
            self.chip.command(command)
        }
    }

    #[test]
    fn the_reference_run_on_another_bank_gives_the_mocks_digest() {
        let new = || Controller::new(ControllerConfig::default(), TimetableGait::paper()).unwrap();
        let mock = run_on_mock(
            &mut new(),
            &mut MockBank::default(),
            1_000,
            100_000,
            |_, _| {},
        );
        let mut board = Board {
            chip: MockBank::default(),
            clock_us: 0,
        };
        let mut gait_ticks = 0;
        let own = run_on_bank(
            &mut new(),
            &mut board,
            1_000,
            100_000,
            |b, t_us| b.clock_us = t_us,
            |_, _| gait_ticks += 1,
        );
        let (mock, own) = (mock.unwrap(), own.unwrap());
        assert_eq!(own, mock);
        assert_eq!(gait_ticks, own.digest.count());
        assert_eq!(
            run_on_bank(&mut new(), &mut board, 0, 1, |_, _| {}, |_, _| {}),
            Err(RunError::ZeroPeriod)
        );
    }
}
