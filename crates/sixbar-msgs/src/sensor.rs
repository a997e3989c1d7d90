//! The sensor frame: plant -> firmware, what the robot's sensors measured.

use crate::{BAR_COUNT, Frame, FrameKind, Header, Rejection, RejectionReason, assert_layout};
use sixbar_hal::{ActuatorReading, BankReadings, ImuReading, Status};

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Plant state bits carried in [`SensorFrame::flags`] and [`TelemetryFrame`](crate::TelemetryFrame).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct PlantFlags(pub u32);

impl PlantFlags {
    /// The brakes hold every bar at its present length (commands stopped, or a Hold command).
    pub const BRAKED: u32 = 1 << 0;
    /// No valid command arrived within the plant's command timeout.
    pub const COMMAND_TIMEOUT: u32 = 1 << 1;
    /// The plant advances one control period per command (lockstep clock).
    pub const LOCKSTEP: u32 = 1 << 2;
    /// The most recent command frame was rejected (see the rejection counters).
    pub const LAST_COMMAND_REJECTED: u32 = 1 << 3;
    /// Bits 8-15: the [`RejectionReason`] of that frame (0 when the last frame was accepted).
    pub const REJECTION_REASON: u32 = 0xff << 8;
    /// Bits 16-19: the bar it named plus one (0: none).
    pub const REJECTION_BAR: u32 = 0xf << 16;

    /// Whether all bits of `mask` are set.
    pub const fn has(self, mask: u32) -> bool {
        self.0 & mask == mask
    }

    /// Sets or clears the bits of `mask`.
    pub const fn with(self, mask: u32, on: bool) -> Self {
        if on {
            Self(self.0 | mask)
        } else {
            Self(self.0 & !mask)
        }
    }

    /// `LAST_COMMAND_REJECTED` and the reason bits for the outcome of the newest command frame:
    /// set for a rejection, cleared for `None` (accepted).
    pub const fn with_rejection(self, rejection: Option<&Rejection>) -> Self {
        let cleared = self.with(
            Self::LAST_COMMAND_REJECTED | Self::REJECTION_REASON | Self::REJECTION_BAR,
            false,
        );
        match rejection {
            None => cleared,
            Some(r) => {
                let bar = match r.bar() {
                    Some(b) if b < 15 => b as u32 + 1,
                    _ => 0,
                };
                Self(
                    cleared.0
                        | Self::LAST_COMMAND_REJECTED
                        | ((r.reason() as u32) << 8)
                        | (bar << 16),
                )
            }
        }
    }

    /// Why the newest command frame was rejected, and the bar (0-based) where the reason names
    /// one; `None` when it was accepted or a plant of an older build did not say.
    pub const fn rejection(self) -> Option<(RejectionReason, Option<u8>)> {
        if !self.has(Self::LAST_COMMAND_REJECTED) {
            return None;
        }
        let Some(reason) = RejectionReason::from_u8(((self.0 & Self::REJECTION_REASON) >> 8) as u8)
        else {
            return None;
        };
        let bar = ((self.0 & Self::REJECTION_BAR) >> 16) as u8;
        Some((reason, if bar == 0 { None } else { Some(bar - 1) }))
    }
}

/// One sample of every sensor of the robot (plant -> firmware). 144 bytes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::SensorFrame")
)]
#[repr(C)]
pub struct SensorFrame {
    /// Kind [`FrameKind::Sensor`]; `session` changes when the plant restarts.
    pub header: Header,
    /// `header.sequence` of the last command the plant applied before sampling (0: none yet).
    pub answers_sequence: u64,
    /// Plant (simulated) time of the sample (microseconds).
    pub time_us: u64,
    /// Measured length of each bar `L1..L6` (metres).
    pub length_m: [f32; BAR_COUNT],
    /// Measured axial force of each bar (newtons, positive pushes the ends apart).
    pub force_n: [f32; BAR_COUNT],
    /// Body orientation in the world, unit quaternion `[w, x, y, z]`.
    pub orientation_wxyz: [f32; 4],
    /// Body angular rate in the body frame (rad/s).
    pub angular_rate_rad_s: [f32; 3],
    /// Specific force in the body frame (m/s^2), as an accelerometer sees it.
    pub specific_force_m_s2: [f32; 3],
    /// [`Status`] bits of each bar.
    pub status: [u8; BAR_COUNT],
    /// Ground contact: bit `i` set when node `n_{i+1}` touches the ground.
    pub ground_contact: u16,
    /// [`PlantFlags`] bits.
    pub flags: u32,
    /// Command frames the plant rejected since it started (all reasons).
    pub rejected_commands: u32,
    /// `CLOCK_MONOTONIC` of the plant's machine when it published the frame (nanoseconds;
    /// 0: unknown). Wall-clock metadata for latency measurement only: it is not part of the
    /// [`readings`](Self::readings) and never feeds the physics or the controller.
    pub publish_monotonic_ns: u64,
}

assert_layout!(SensorFrame, size = 144, align = 8, {
    header @ 0, answers_sequence @ 16, time_us @ 24, length_m @ 32, force_n @ 56,
    orientation_wxyz @ 80, angular_rate_rad_s @ 96, specific_force_m_s2 @ 108, status @ 120,
    ground_contact @ 126, flags @ 128, rejected_commands @ 132, publish_monotonic_ns @ 136,
});

impl SensorFrame {
    /// A frame carrying `readings`, answering command `answers_sequence`; flags, rejection count
    /// and publish stamp are 0 (the publisher sets them).
    pub fn new(
        session: u32,
        sequence: u64,
        answers_sequence: u64,
        readings: &BankReadings,
    ) -> Self {
        Self {
            header: Header::new(FrameKind::Sensor, session, sequence),
            answers_sequence,
            time_us: readings.time_us,
            length_m: readings.actuators.map(|a| a.length_m),
            force_n: readings.actuators.map(|a| a.force_n),
            orientation_wxyz: readings.imu.orientation_wxyz,
            angular_rate_rad_s: readings.imu.angular_rate_rad_s,
            specific_force_m_s2: readings.imu.specific_force_m_s2,
            status: readings.actuators.map(|a| a.status.0),
            ground_contact: readings.ground_contact,
            flags: 0,
            rejected_commands: 0,
            publish_monotonic_ns: 0,
        }
    }

    /// The plant flags.
    pub const fn flags(&self) -> PlantFlags {
        PlantFlags(self.flags)
    }

    /// The HAL readings carried by the frame (bit-exact).
    pub fn readings(&self) -> BankReadings {
        let mut actuators = [ActuatorReading::default(); BAR_COUNT];
        for (i, a) in actuators.iter_mut().enumerate() {
            *a = ActuatorReading {
                length_m: self.length_m[i],
                force_n: self.force_n[i],
                status: Status(self.status[i]),
            };
        }
        BankReadings {
            time_us: self.time_us,
            actuators,
            ground_contact: self.ground_contact,
            imu: ImuReading {
                orientation_wxyz: self.orientation_wxyz,
                angular_rate_rad_s: self.angular_rate_rad_s,
                specific_force_m_s2: self.specific_force_m_s2,
            },
        }
    }
}

impl From<&SensorFrame> for BankReadings {
    fn from(f: &SensorFrame) -> Self {
        f.readings()
    }
}

impl Frame for SensorFrame {
    const KIND: FrameKind = FrameKind::Sensor;
    const TYPE_NAME: &'static str = "sixbar::SensorFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flags_carry_the_reason_of_the_last_rejection() {
        let base = PlantFlags(PlantFlags::BRAKED | PlantFlags::LOCKSTEP);
        assert_eq!(base.rejection(), None);
        let far = Rejection::OutOfStroke {
            bar: 5,
            length_m: 0.3,
        };
        let f = base.with_rejection(Some(&far));
        assert!(f.has(PlantFlags::LAST_COMMAND_REJECTED | PlantFlags::BRAKED));
        assert_eq!(f.rejection(), Some((RejectionReason::OutOfStroke, Some(5))));
        let period = Rejection::PeriodMismatch {
            found: 2000,
            expected: 1000,
        };
        let g = f.with_rejection(Some(&period));
        assert_eq!(g.rejection(), Some((RejectionReason::PeriodMismatch, None)));
        // accepted again: every rejection bit cleared, the others kept
        assert_eq!(g.with_rejection(None), base);
        // an older plant set only the flag: no reason to tell
        assert_eq!(
            base.with(PlantFlags::LAST_COMMAND_REJECTED, true)
                .rejection(),
            None
        );
        for v in 0..=255u8 {
            if let Some(r) = RejectionReason::from_u8(v) {
                assert_eq!(r as u8, v);
                assert!(!r.describe().is_empty());
            }
        }
    }

    fn sample() -> BankReadings {
        let mut r = BankReadings {
            time_us: 123_456,
            ground_contact: 0b1000_0010_0001,
            ..Default::default()
        };
        for (i, a) in r.actuators.iter_mut().enumerate() {
            a.length_m = 0.18 + 0.01 * i as f32;
            a.force_n = -3.5 + i as f32;
            a.status = Status(Status::HOMED | if i == 2 { Status::BRAKED } else { 0 });
        }
        r.imu.orientation_wxyz = [0.9, 0.1, -0.2, 0.3];
        r.imu.angular_rate_rad_s = [0.01, -0.02, 0.5];
        r.imu.specific_force_m_s2 = [0.0, 0.1, 9.81];
        r
    }

    #[test]
    fn readings_round_trip_is_exact() {
        let r = sample();
        let f = SensorFrame::new(77, 5, 4, &r);
        assert_eq!(f.readings(), r);
        assert_eq!(BankReadings::from(&f), r);
        assert_eq!(f.header.check(FrameKind::Sensor), Ok(()));
        assert_eq!(f.answers_sequence, 4);
        assert!(f.readings().touches_ground(11) && !f.readings().touches_ground(1));
        assert_eq!(
            f.publish_monotonic_ns, 0,
            "unknown until the publisher stamps it"
        );
    }

    #[test]
    fn publish_stamp_is_not_part_of_the_readings() {
        let r = sample();
        let f = SensorFrame::new(77, 5, 4, &r);
        let stamped = SensorFrame {
            publish_monotonic_ns: 1_234_567_890_123,
            ..f
        };
        assert_eq!(stamped.readings(), f.readings());
        assert_ne!(stamped, f);
    }

    #[test]
    fn plant_flags() {
        let f = PlantFlags::default().with(PlantFlags::BRAKED | PlantFlags::COMMAND_TIMEOUT, true);
        assert!(f.has(PlantFlags::BRAKED) && f.has(PlantFlags::COMMAND_TIMEOUT));
        assert!(!f.has(PlantFlags::LOCKSTEP));
        assert_eq!(
            f.with(PlantFlags::BRAKED, false),
            PlantFlags(PlantFlags::COMMAND_TIMEOUT)
        );
    }
}
