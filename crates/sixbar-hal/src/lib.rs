//! A linear-actuator HAL in the style of embedded-hal 1.0.
//!
//! * One small trait per capability: [`LinearActuator`] (command a length, read it back),
//!   [`ForceSensor`], [`StatusSensor`]. Every method is fallible with an associated error that
//!   maps to an [`ErrorKind`].
//! * [`ActuatorBank`]: the six bars driven as one unit per control tick, one [`BankCommand`] in
//!   and one [`BankReadings`] out, so a transport can carry each as a single message.
//!   [`ArrayBank`] builds a bank from six single actuators.
//! * [`mock`]: ideal and faulty actuators that work without std or an allocator.
//!
//! All lengths are metres, forces newtons, times microseconds (integers, so that host and
//! firmware agree bit for bit).
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod mock;

use core::fmt;

/// Number of actuated bars of the robot.
pub const BAR_COUNT: usize = 6;
/// Number of nodes (end caps) whose ground contact is reported.
pub const NODE_COUNT: usize = 12;

/// What went wrong, independent of the implementation (cf. `embedded_hal::digital::ErrorKind`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum ErrorKind {
    /// The actuator force (or motor current) exceeded its limit.
    OverForce,
    /// The actuator hit an end stop of its stroke.
    EndStop,
    /// The link to the actuator or to the plant failed (bad frame, disconnected peer).
    Communication,
    /// No answer within the allowed time.
    Timeout,
    /// The actuator has not been homed yet.
    NotHomed,
    /// The command itself was refused (non-finite, outside the stroke).
    InvalidCommand,
    /// Anything else.
    Other,
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::OverForce => "actuator over-force",
            Self::EndStop => "actuator at an end stop",
            Self::Communication => "communication failure",
            Self::Timeout => "timeout",
            Self::NotHomed => "actuator not homed",
            Self::InvalidCommand => "invalid command",
            Self::Other => "actuator error",
        })
    }
}

/// An actuator error: anything that can say which [`ErrorKind`] it is.
pub trait Error: fmt::Debug {
    /// The generic kind of this error.
    fn kind(&self) -> ErrorKind;
}

impl Error for ErrorKind {
    fn kind(&self) -> ErrorKind {
        *self
    }
}

impl Error for core::convert::Infallible {
    fn kind(&self) -> ErrorKind {
        match *self {}
    }
}

/// The error type of a HAL implementation.
pub trait ErrorType {
    /// Error returned by every fallible method.
    type Error: Error;
}

impl<T: ErrorType + ?Sized> ErrorType for &mut T {
    type Error = T::Error;
}

/// A position-controlled linear actuator (one bar's prismatic pair).
pub trait LinearActuator: ErrorType {
    /// Commands the bar to move towards `length_m` (metres, end-cap centre to end-cap centre).
    fn set_target_length_m(&mut self, length_m: f32) -> Result<(), Self::Error>;
    /// The measured bar length (metres).
    fn measured_length_m(&mut self) -> Result<f32, Self::Error>;
}

/// Optional capability: axial force measurement.
pub trait ForceSensor: ErrorType {
    /// Axial actuator force (newtons, positive = pushing the ends apart).
    fn measured_force_n(&mut self) -> Result<f32, Self::Error>;
}

/// Optional capability: actuator status bits.
pub trait StatusSensor: ErrorType {
    /// The actuator's current status.
    fn status(&mut self) -> Result<Status, Self::Error>;
}

impl<T: LinearActuator + ?Sized> LinearActuator for &mut T {
    fn set_target_length_m(&mut self, length_m: f32) -> Result<(), Self::Error> {
        T::set_target_length_m(self, length_m)
    }
    fn measured_length_m(&mut self) -> Result<f32, Self::Error> {
        T::measured_length_m(self)
    }
}

impl<T: ForceSensor + ?Sized> ForceSensor for &mut T {
    fn measured_force_n(&mut self) -> Result<f32, Self::Error> {
        T::measured_force_n(self)
    }
}

impl<T: StatusSensor + ?Sized> StatusSensor for &mut T {
    fn status(&mut self) -> Result<Status, Self::Error> {
        T::status(self)
    }
}

/// Actuator status bits, as one byte so that it travels in a frame unchanged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Status(pub u8);

impl Status {
    /// The actuator knows its absolute position.
    pub const HOMED: u8 = 1 << 0;
    /// The actuator is moving.
    pub const MOVING: u8 = 1 << 1;
    /// At the retracted end stop.
    pub const AT_MIN_STOP: u8 = 1 << 2;
    /// At the extended end stop.
    pub const AT_MAX_STOP: u8 = 1 << 3;
    /// The force limit is active (the servo is saturated).
    pub const OVER_FORCE: u8 = 1 << 4;
    /// The brake holds the bar (e.g. commands stopped arriving).
    pub const BRAKED: u8 = 1 << 5;
    /// The actuator reports a fault; [`Status::fault`] tells which.
    pub const FAULT: u8 = 1 << 6;

    /// Whether all bits of `mask` are set.
    pub const fn has(self, mask: u8) -> bool {
        self.0 & mask == mask
    }

    /// Sets or clears the bits of `mask`.
    pub const fn with(self, mask: u8, on: bool) -> Self {
        if on {
            Self(self.0 | mask)
        } else {
            Self(self.0 & !mask)
        }
    }

    /// The fault this status reports, if any. The cause is read from the other bits, in this
    /// order: `OVER_FORCE` (over-force), `AT_MIN_STOP`/`AT_MAX_STOP` (end stop), not `HOMED`
    /// (not homed), else `Other`. So a driver whose fault has another cause while its bar
    /// rests on a stop (the retracted stop is home) is reported as an end stop; such a driver
    /// clears the stop bit with `FAULT`, or fails the read with the kind instead.
    pub const fn fault(self) -> Option<ErrorKind> {
        if !self.has(Self::FAULT) {
            None
        } else if self.has(Self::OVER_FORCE) {
            Some(ErrorKind::OverForce)
        } else if self.has(Self::AT_MIN_STOP) || self.has(Self::AT_MAX_STOP) {
            Some(ErrorKind::EndStop)
        } else if !self.has(Self::HOMED) {
            Some(ErrorKind::NotHomed)
        } else {
            Some(ErrorKind::Other)
        }
    }
}

/// One tick's command for the whole bank.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BankCommand {
    /// Target length of each bar `L1..L6` (metres).
    pub target_length_m: [f32; BAR_COUNT],
}

/// One actuator's readings.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ActuatorReading {
    /// Measured length (metres).
    pub length_m: f32,
    /// Measured axial force (newtons); 0 where the actuator has no force sensor.
    pub force_n: f32,
    /// Status bits.
    pub status: Status,
}

/// Body orientation and rate as an IMU on the robot would report them.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ImuReading {
    /// Orientation of the body frame in the world, unit quaternion `[w, x, y, z]`.
    pub orientation_wxyz: [f32; 4],
    /// Angular rate in the body frame (rad/s).
    pub angular_rate_rad_s: [f32; 3],
    /// Specific force in the body frame (m/s^2), gravity included as an accelerometer sees it.
    pub specific_force_m_s2: [f32; 3],
}

impl ImuReading {
    /// What a bank without an IMU reports: all zeros. The zero quaternion is not a unit one,
    /// so a gait that needs the orientation (the rolling gait) sees none and faults when it
    /// needs one (code 804) instead of taking the robot for level; Table 4 does not read it.
    pub const NONE: Self = Self {
        orientation_wxyz: [0.0; 4],
        angular_rate_rad_s: [0.0; 3],
        specific_force_m_s2: [0.0; 3],
    };
}

impl Default for ImuReading {
    /// Level and at rest (the identity orientation), as the ideal mock reports it.
    fn default() -> Self {
        Self {
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
            angular_rate_rad_s: [0.0; 3],
            specific_force_m_s2: [0.0; 3],
        }
    }
}

/// Everything the controller sees in one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BankReadings {
    /// When the readings were sampled, on the controller's clock (microseconds).
    pub time_us: u64,
    /// Per-bar readings `L1..L6`.
    pub actuators: [ActuatorReading; BAR_COUNT],
    /// Ground contact of each end cap: bit `i` set when node `n_{i+1}` touches the ground.
    pub ground_contact: u16,
    /// Body IMU.
    pub imu: ImuReading,
}

impl BankReadings {
    /// Measured lengths of the six bars (metres).
    pub fn lengths_m(&self) -> [f32; BAR_COUNT] {
        self.actuators.map(|a| a.length_m)
    }

    /// Whether node `i` (0-based) touches the ground.
    pub fn touches_ground(&self, node: usize) -> bool {
        node < NODE_COUNT && self.ground_contact & (1 << node) != 0
    }
}

/// Six bars driven as one: one command and one set of readings per control tick.
///
/// A controller written against this trait runs unchanged on a mock, on the in-process plant,
/// over shared memory, or on real hardware.
pub trait ActuatorBank: ErrorType {
    /// The latest readings of every bar and body sensor.
    fn read(&mut self) -> Result<BankReadings, Self::Error>;
    /// Commands all six bars at once.
    fn command(&mut self, command: &BankCommand) -> Result<(), Self::Error>;
}

impl<T: ActuatorBank + ?Sized> ActuatorBank for &mut T {
    fn read(&mut self) -> Result<BankReadings, Self::Error> {
        T::read(self)
    }
    fn command(&mut self, command: &BankCommand) -> Result<(), Self::Error> {
        T::command(self, command)
    }
}

/// A bank made of six single actuators that each have length, force and status (a driver
/// whose actuators lack a force or status sensor returns 0 N and `HOMED`). Body sensors are
/// not part of single actuators: they read as no ground contact and no IMU
/// ([`ImuReading::NONE`]).
pub struct ArrayBank<A> {
    /// The actuators `L1..L6`.
    pub actuators: [A; BAR_COUNT],
    /// Timestamp to put into the next readings (the caller's clock, microseconds).
    pub now_us: u64,
}

impl<A> ArrayBank<A> {
    /// Wraps six actuators.
    pub fn new(actuators: [A; BAR_COUNT]) -> Self {
        Self {
            actuators,
            now_us: 0,
        }
    }
}

impl<A: ErrorType> ErrorType for ArrayBank<A> {
    type Error = A::Error;
}

impl<A> ActuatorBank for ArrayBank<A>
where
    A: LinearActuator + ForceSensor + StatusSensor,
{
    fn read(&mut self) -> Result<BankReadings, Self::Error> {
        let mut r = BankReadings {
            time_us: self.now_us,
            imu: ImuReading::NONE,
            ..BankReadings::default()
        };
        read_each(&mut self.actuators, &mut r.actuators)?;
        Ok(r)
    }

    fn command(&mut self, command: &BankCommand) -> Result<(), Self::Error> {
        for (a, &l) in self
            .actuators
            .iter_mut()
            .zip(command.target_length_m.iter())
        {
            a.set_target_length_m(l)?;
        }
        Ok(())
    }
}

/// Length, force and status of each of six single actuators, into `out` (the first error
/// ends the read).
pub(crate) fn read_each<A: LinearActuator + ForceSensor + StatusSensor>(
    actuators: &mut [A; BAR_COUNT],
    out: &mut [ActuatorReading; BAR_COUNT],
) -> Result<(), A::Error> {
    for (a, out) in actuators.iter_mut().zip(out.iter_mut()) {
        *out = ActuatorReading {
            length_m: a.measured_length_m()?,
            force_n: a.measured_force_n()?,
            status: a.status()?,
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_bits_map_to_error_kinds() {
        let s = Status::default().with(Status::HOMED, true);
        assert_eq!(s.fault(), None);
        assert_eq!(
            s.with(Status::FAULT | Status::OVER_FORCE, true).fault(),
            Some(ErrorKind::OverForce)
        );
        assert_eq!(
            s.with(Status::FAULT | Status::AT_MAX_STOP, true).fault(),
            Some(ErrorKind::EndStop)
        );
        assert_eq!(Status(Status::FAULT).fault(), Some(ErrorKind::NotHomed));
        assert_eq!(s.with(Status::FAULT, true).fault(), Some(ErrorKind::Other));
        assert!(!s.with(Status::HOMED, false).has(Status::HOMED));
    }

    #[test]
    fn contact_bits() {
        let r = BankReadings {
            ground_contact: 0b1000_0000_0001,
            ..Default::default()
        };
        assert!(r.touches_ground(0));
        assert!(r.touches_ground(11));
        assert!(!r.touches_ground(1));
        assert!(!r.touches_ground(40));
    }
}
