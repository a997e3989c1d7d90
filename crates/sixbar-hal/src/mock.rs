//! Mock actuators for tests and for the firmware without hardware. No std, no allocator.

use crate::{
    ActuatorBank, BAR_COUNT, BankCommand, BankReadings, ErrorKind, ErrorType, ForceSensor,
    LinearActuator, Status, StatusSensor,
};

/// An ideal actuator: the measured length is the last accepted target, instantly. Targets
/// outside `[min_length_m, max_length_m]` or non-finite are refused with
/// [`ErrorKind::InvalidCommand`]. A fault can be injected to test error paths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdealActuator {
    /// Retracted end stop (metres).
    pub min_length_m: f32,
    /// Extended end stop (metres).
    pub max_length_m: f32,
    length_m: f32,
    injected: Option<ErrorKind>,
}

impl IdealActuator {
    /// An actuator at its retracted end stop.
    pub const fn new(min_length_m: f32, max_length_m: f32) -> Self {
        Self {
            min_length_m,
            max_length_m,
            length_m: min_length_m,
            injected: None,
        }
    }

    /// Makes every following call fail with `kind` (`None` clears it).
    pub fn inject_fault(&mut self, kind: Option<ErrorKind>) {
        self.injected = kind;
    }

    fn check(&self) -> Result<(), ErrorKind> {
        self.injected.map_or(Ok(()), Err)
    }
}

impl ErrorType for IdealActuator {
    type Error = ErrorKind;
}

impl LinearActuator for IdealActuator {
    fn set_target_length_m(&mut self, length_m: f32) -> Result<(), ErrorKind> {
        self.check()?;
        if !length_m.is_finite() || length_m < self.min_length_m || length_m > self.max_length_m {
            return Err(ErrorKind::InvalidCommand);
        }
        self.length_m = length_m;
        Ok(())
    }
    fn measured_length_m(&mut self) -> Result<f32, ErrorKind> {
        self.check()?;
        Ok(self.length_m)
    }
}

impl ForceSensor for IdealActuator {
    fn measured_force_n(&mut self) -> Result<f32, ErrorKind> {
        self.check()?;
        Ok(0.0)
    }
}

impl StatusSensor for IdealActuator {
    fn status(&mut self) -> Result<Status, ErrorKind> {
        self.check()?;
        let s = Status(Status::HOMED)
            .with(Status::AT_MIN_STOP, self.length_m <= self.min_length_m)
            .with(Status::AT_MAX_STOP, self.length_m >= self.max_length_m);
        Ok(s)
    }
}

/// Six ideal actuators as a bank, with a settable clock, ground-contact bits and a log of the
/// last command. The default is the paper's stroke, 0.18-0.26 m.
#[derive(Clone, Debug, PartialEq)]
pub struct MockBank {
    /// The six actuators.
    pub actuators: [IdealActuator; BAR_COUNT],
    /// Timestamp of the next readings (microseconds).
    pub now_us: u64,
    /// Ground-contact bits to report.
    pub ground_contact: u16,
    /// The last command accepted, if any.
    pub last_command: Option<BankCommand>,
    /// Number of commands accepted.
    pub commands: u64,
}

impl Default for MockBank {
    fn default() -> Self {
        Self::new(0.18, 0.26)
    }
}

impl MockBank {
    /// Six ideal actuators with the given stroke (metres).
    pub const fn new(min_length_m: f32, max_length_m: f32) -> Self {
        Self {
            actuators: [IdealActuator::new(min_length_m, max_length_m); BAR_COUNT],
            now_us: 0,
            ground_contact: 0,
            last_command: None,
            commands: 0,
        }
    }
}

impl ErrorType for MockBank {
    type Error = ErrorKind;
}

impl ActuatorBank for MockBank {
    fn read(&mut self) -> Result<BankReadings, ErrorKind> {
        // the ideal robot has an ideal IMU: level and at rest (`ImuReading::default()`)
        let mut r = BankReadings {
            time_us: self.now_us,
            ground_contact: self.ground_contact,
            ..BankReadings::default()
        };
        crate::read_each(&mut self.actuators, &mut r.actuators)?;
        Ok(r)
    }

    fn command(&mut self, command: &BankCommand) -> Result<(), ErrorKind> {
        // all-or-nothing: validate on a copy, then commit
        let mut next = self.actuators;
        for (a, &l) in next.iter_mut().zip(command.target_length_m.iter()) {
            a.set_target_length_m(l)?;
        }
        self.actuators = next;
        self.last_command = Some(*command);
        self.commands += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_array_bank_can_borrow_its_actuators() {
        // a driver keeps its axes and lends them to the bank (`&mut T` has every capability)
        let mut axes = [IdealActuator::new(0.18, 0.26); BAR_COUNT];
        let r = {
            let [a, b, c, d, e, f] = &mut axes;
            let mut bank = crate::ArrayBank::new([a, b, c, d, e, f]);
            bank.command(&BankCommand {
                target_length_m: [0.2, 0.21, 0.22, 0.23, 0.24, 0.25],
            })
            .unwrap();
            bank.read().unwrap()
        };
        assert_eq!(r.actuators[5].length_m, 0.25);
        assert!(r.actuators[0].status.has(Status::HOMED));
        assert_eq!(
            r.imu,
            crate::ImuReading::NONE,
            "single actuators have no IMU"
        );
        assert_eq!(axes[2].measured_length_m(), Ok(0.22));
    }

    #[test]
    fn ideal_actuator_follows_and_refuses_bad_targets() {
        let mut a = IdealActuator::new(0.18, 0.26);
        assert_eq!(a.measured_length_m(), Ok(0.18));
        a.set_target_length_m(0.2).unwrap();
        assert_eq!(a.measured_length_m(), Ok(0.2));
        assert_eq!(
            a.set_target_length_m(f32::NAN),
            Err(ErrorKind::InvalidCommand)
        );
        assert_eq!(a.set_target_length_m(0.3), Err(ErrorKind::InvalidCommand));
        assert_eq!(a.set_target_length_m(0.1), Err(ErrorKind::InvalidCommand));
        assert_eq!(
            a.measured_length_m(),
            Ok(0.2),
            "a refused target changes nothing"
        );
        a.inject_fault(Some(ErrorKind::OverForce));
        assert_eq!(a.measured_length_m(), Err(ErrorKind::OverForce));
        a.inject_fault(None);
        assert!(a.status().unwrap().has(Status::HOMED));
    }

    #[test]
    fn mock_bank_is_all_or_nothing() {
        let mut b = MockBank::default();
        let ok = BankCommand {
            target_length_m: [0.2; BAR_COUNT],
        };
        b.command(&ok).unwrap();
        let mut bad = ok;
        bad.target_length_m[5] = f32::INFINITY;
        bad.target_length_m[0] = 0.25;
        assert_eq!(b.command(&bad), Err(ErrorKind::InvalidCommand));
        assert_eq!(b.read().unwrap().lengths_m(), [0.2; BAR_COUNT]);
        assert_eq!(b.commands, 1);
        b.actuators[2].inject_fault(Some(ErrorKind::EndStop));
        assert_eq!(b.read().unwrap_err(), ErrorKind::EndStop);
    }
}
