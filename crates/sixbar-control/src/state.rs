//! The controller's states, faults, operator commands and refusals.

use crate::gait::GaitFault;
use core::fmt;
use core::str::FromStr;
use sixbar_hal::ErrorKind;

/// What the operator asks for (see the transition table in `docs/control.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum OperatorCommand {
    /// Run the gait: from `Idle` home first, from `Ready` start at once.
    Start,
    /// Hold the present lengths and freeze the gait clock.
    Pause,
    /// Continue a paused gait where it stopped.
    Resume,
    /// Retract every bar smoothly and end in `Ready`.
    Stop,
    /// Hold at once and latch a fault until `Reset`.
    EmergencyStop,
    /// Clear a fault; back to `Idle` (homing is needed again).
    Reset,
}

impl OperatorCommand {
    /// All commands.
    pub const ALL: [Self; 6] = [
        Self::Start,
        Self::Pause,
        Self::Resume,
        Self::Stop,
        Self::EmergencyStop,
        Self::Reset,
    ];

    /// Lower-case name (`start`, `pause`, `resume`, `stop`, `estop`, `reset`).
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

impl fmt::Display for OperatorCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown command name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownCommand;

impl fmt::Display for UnknownCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("unknown command (expected start, pause, resume, stop, estop or reset)")
    }
}

impl core::error::Error for UnknownCommand {}

impl FromStr for OperatorCommand {
    type Err = UnknownCommand;
    /// Accepts the [`name`](OperatorCommand::name)s, case-insensitive, and `emergency-stop`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("emergency-stop") || s.eq_ignore_ascii_case("emergencystop") {
            return Ok(Self::EmergencyStop);
        }
        Self::ALL
            .into_iter()
            .find(|c| c.name().eq_ignore_ascii_case(s))
            .ok_or(UnknownCommand)
    }
}

/// Which reading was not a finite number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Channel {
    /// Measured length of a bar (0-based index).
    Length(u8),
    /// Measured force of a bar (0-based index).
    Force(u8),
    /// Orientation, rate or specific force of the IMU.
    Imu,
}

/// Why the controller is in `Fault`. Bars are 0-based (`0` = `L1`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum FaultReason {
    /// The operator pressed emergency stop.
    EmergencyStop,
    /// An actuator reported a fault: from its status bits (`bar` known) or as the bank's read
    /// error (`bar: None`).
    Actuator {
        /// The bar, if known.
        bar: Option<u8>,
        /// What went wrong.
        kind: ErrorKind,
    },
    /// The bank refused a command with a non-transient error, or failed every command with a
    /// transient one (timeout, communication) for longer than the sensor timeout.
    CommandRejected {
        /// What went wrong.
        kind: ErrorKind,
    },
    /// A measured length is further from the last command than the tracking limit.
    TrackingError {
        /// The bar.
        bar: u8,
        /// `|measured - commanded|` (metres).
        error_m: f32,
    },
    /// No fresh readings for longer than `sensor_timeout_us`.
    SensorTimeout {
        /// Time since the last fresh readings (microseconds).
        silent_us: u64,
    },
    /// A reading was NaN or infinite.
    NonFiniteReading(Channel),
    /// The bars did not reach the retracted length within tolerance after the homing ramp.
    HomingTimeout,
    /// The bars did not reach the retracted length within tolerance after the stop ramp.
    StopTimeout,
    /// A reading was stamped further ahead of the last fresh one than the controller's clock
    /// advanced, by more than the sensor timeout plus
    /// [`READING_CLOCK_LEAD_US`](crate::READING_CLOCK_LEAD_US): a damaged frame or
    /// a foreign clock. The reading is not taken; `Reset` takes the next reading's clock afresh.
    ReadingClockAhead {
        /// The reading's time stamp (microseconds).
        reading_us: u64,
        /// The latest plausible stamp (microseconds).
        limit_us: u64,
    },
    /// `tick` was called with an earlier time than before.
    ClockWentBackwards {
        /// Time of the previous tick (microseconds).
        last_us: u64,
        /// Time given now (microseconds).
        now_us: u64,
    },
    /// The gait gave up.
    Gait(GaitFault),
    /// A measured length further outside the stroke than
    /// [`READING_STROKE_MARGIN_M`](crate::READING_STROKE_MARGIN_M) (10 mm): the end stops
    /// keep a bar within it, so the encoder or the driver's units are wrong. Checked in every
    /// state, Idle included, where no command would show it as a tracking error.
    ImplausibleReading {
        /// The bar.
        bar: u8,
        /// The measured length (metres).
        length_m: f32,
    },
}

impl fmt::Display for FaultReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::EmergencyStop => f.write_str("emergency stop"),
            Self::Actuator { bar: Some(b), kind } => write!(f, "actuator L{}: {kind}", b + 1),
            Self::Actuator { bar: None, kind } => write!(f, "actuator bank: {kind}"),
            Self::CommandRejected { kind } => write!(f, "command rejected: {kind}"),
            Self::TrackingError { bar, error_m } => {
                write!(
                    f,
                    "tracking error on L{}: {:.1} mm",
                    bar + 1,
                    error_m * 1000.0
                )
            }
            Self::SensorTimeout { silent_us } => write!(f, "no fresh readings for {silent_us} us"),
            Self::NonFiniteReading(Channel::Length(b)) => {
                write!(f, "non-finite length of L{}", b + 1)
            }
            Self::NonFiniteReading(Channel::Force(b)) => {
                write!(f, "non-finite force of L{}", b + 1)
            }
            Self::NonFiniteReading(Channel::Imu) => f.write_str("non-finite IMU reading"),
            Self::HomingTimeout => f.write_str("homing did not reach the retracted length"),
            Self::StopTimeout => f.write_str("stopping did not reach the retracted length"),
            Self::ReadingClockAhead {
                reading_us,
                limit_us,
            } => write!(
                f,
                "reading stamped {reading_us} us, ahead of the controller's clock (at most \
                 {limit_us} us expected)"
            ),
            Self::ClockWentBackwards { last_us, now_us } => {
                write!(f, "clock went backwards from {last_us} us to {now_us} us")
            }
            Self::Gait(g) => fmt::Display::fmt(&g, f),
            Self::ImplausibleReading { bar, length_m } => write!(
                f,
                "implausible length of L{}: {length_m} m, outside the stroke",
                bar + 1
            ),
        }
    }
}

/// The controller's state.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum State {
    /// Not homed; follows the measured lengths, moves nothing.
    Idle,
    /// Driving every bar to the retracted length, then confirming it within tolerance.
    Homing,
    /// Homed and holding the retracted length.
    Ready,
    /// Running the gait, in window `window` (0-based, counting on across repeats),
    /// `time_in_window_us` into it.
    Running {
        /// Current window (or action of a closed-loop gait).
        window: u32,
        /// Time into that window (microseconds).
        time_in_window_us: u64,
    },
    /// Gait clock frozen, lengths held; the window where it was paused.
    Paused {
        /// Window paused in.
        window: u32,
        /// Time into that window (microseconds).
        time_in_window_us: u64,
    },
    /// Retracting every bar smoothly, then `Ready`.
    Stopping,
    /// Holding the last safe lengths until `Reset`.
    Fault(FaultReason),
}

/// The state without its data, e.g. for a status byte or a refusal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum StateKind {
    /// [`State::Idle`].
    Idle,
    /// [`State::Homing`].
    Homing,
    /// [`State::Ready`].
    Ready,
    /// [`State::Running`].
    Running,
    /// [`State::Paused`].
    Paused,
    /// [`State::Stopping`].
    Stopping,
    /// [`State::Fault`].
    Fault,
}

impl StateKind {
    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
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

impl fmt::Display for StateKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl State {
    /// The state without its data.
    pub const fn kind(&self) -> StateKind {
        match self {
            Self::Idle => StateKind::Idle,
            Self::Homing => StateKind::Homing,
            Self::Ready => StateKind::Ready,
            Self::Running { .. } => StateKind::Running,
            Self::Paused { .. } => StateKind::Paused,
            Self::Stopping => StateKind::Stopping,
            Self::Fault(_) => StateKind::Fault,
        }
    }

    /// The fault reason, if in `Fault`.
    pub const fn fault(&self) -> Option<FaultReason> {
        match self {
            Self::Fault(r) => Some(*r),
            _ => None,
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Running {
                window,
                time_in_window_us,
            }
            | Self::Paused {
                window,
                time_in_window_us,
            } => {
                write!(
                    f,
                    "{} (window {}, {} us)",
                    self.kind(),
                    window + 1,
                    time_in_window_us
                )
            }
            Self::Fault(r) => write!(f, "fault: {r}"),
            _ => f.write_str(self.kind().name()),
        }
    }
}

/// Why a command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum RefusalReason {
    /// In `Fault`, only `Reset` and `EmergencyStop` are accepted.
    Faulted,
    /// `Reset` outside `Fault`.
    NotFaulted,
    /// `Start` while homing or running.
    AlreadyStarted,
    /// `Start` while paused (use `Resume`).
    Paused,
    /// `Pause` while already paused.
    AlreadyPaused,
    /// `Start`, `Pause` or `Stop` while stopping (wait for `Ready`).
    Stopping,
    /// `Pause` outside `Running`.
    NotRunning,
    /// `Resume` outside `Paused`.
    NotPaused,
    /// `Stop` in `Idle` or `Ready`: nothing to stop.
    NotMoving,
}

impl RefusalReason {
    /// A short explanation.
    pub const fn message(self) -> &'static str {
        match self {
            Self::Faulted => "in fault: reset first (only reset and estop are accepted)",
            Self::NotFaulted => "there is no fault to reset",
            Self::AlreadyStarted => "already started",
            Self::Paused => "paused: use resume",
            Self::AlreadyPaused => "already paused",
            Self::Stopping => "stopping: wait until ready",
            Self::NotRunning => "not running",
            Self::NotPaused => "not paused",
            Self::NotMoving => "nothing to stop",
        }
    }
}

/// An operator command the controller did not accept, and why. Nothing changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Refusal {
    /// The command refused.
    pub command: OperatorCommand,
    /// The state it was refused in.
    pub state: StateKind,
    /// Why.
    pub reason: RefusalReason,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} refused in {}: {}",
            self.command,
            self.state,
            self.reason.message()
        )
    }
}

impl core::error::Error for Refusal {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_names_round_trip() {
        for c in OperatorCommand::ALL {
            assert_eq!(c.name().parse::<OperatorCommand>(), Ok(c));
        }
        assert_eq!(
            "Emergency-Stop".parse::<OperatorCommand>(),
            Ok(OperatorCommand::EmergencyStop)
        );
        assert_eq!("go".parse::<OperatorCommand>(), Err(UnknownCommand));
    }

    #[test]
    fn display_texts() {
        let r = Refusal {
            command: OperatorCommand::Pause,
            state: StateKind::Ready,
            reason: RefusalReason::NotRunning,
        };
        assert_eq!(std::format!("{r}"), "pause refused in ready: not running");
        let s = State::Running {
            window: 2,
            time_in_window_us: 100,
        };
        assert_eq!(std::format!("{s}"), "running (window 3, 100 us)");
        let f = State::Fault(FaultReason::TrackingError {
            bar: 3,
            error_m: 0.0125,
        });
        assert_eq!(std::format!("{f}"), "fault: tracking error on L4: 12.5 mm");
        assert_eq!(f.kind(), StateKind::Fault);
        assert_eq!(
            f.fault(),
            Some(FaultReason::TrackingError {
                bar: 3,
                error_m: 0.0125
            })
        );
        assert_eq!(State::Idle.fault(), None);
    }
}
