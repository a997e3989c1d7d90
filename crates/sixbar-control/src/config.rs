//! Controller limits and timing.

use core::fmt;

/// Limits and timing of the [`Controller`](crate::Controller). `Default` is the paper's robot
/// (stroke 0.18-0.26 m, section 3) run at 1 kHz.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct ControllerConfig {
    /// Retracted end of the stroke, also the homing length (metres). Default 0.18 m.
    pub min_length_m: f32,
    /// Extended end of the stroke (metres). Default 0.26 m.
    pub max_length_m: f32,
    /// Rate limit of every command (m/s). Default 0.05 m/s, about twice the peak speed of the
    /// paper's STEP (1.5 x 0.08 m / 5 s = 24 mm/s) and STEP5 (30 mm/s), so it never clips them.
    pub max_rate_m_per_s: f32,
    /// Peak speed of the smooth homing and stopping ramps (m/s), at most `max_rate_m_per_s`.
    /// Default 0.016 m/s, the paper's mean stroke rate (80 mm in 5 s).
    pub ramp_rate_m_per_s: f32,
    /// Largest allowed `|measured - commanded|` of any bar (metres). Default 0.01 m.
    pub tracking_error_limit_m: f32,
    /// Fault when no fresh readings arrived for longer than this (microseconds). Default 100 ms.
    pub sensor_timeout_us: u64,
    /// How close to `min_length_m` every bar must be to count as homed/retracted (metres).
    /// Default 1 mm.
    pub homing_tolerance_m: f32,
    /// How long after a homing or stopping ramp ends the bars may take to get within the
    /// tolerance before it is a fault (microseconds). Default 2 s.
    pub settle_timeout_us: u64,
    /// Nominal control period (microseconds), used as the time step of the first tick.
    /// Default 1000 us (1 kHz).
    pub control_period_us: u64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            min_length_m: 0.18,
            max_length_m: 0.26,
            max_rate_m_per_s: 0.05,
            ramp_rate_m_per_s: 0.016,
            tracking_error_limit_m: 0.01,
            sensor_timeout_us: 100_000,
            homing_tolerance_m: 0.001,
            settle_timeout_us: 2_000_000,
            control_period_us: 1_000,
        }
    }
}

/// Why a configuration (or a gait for it) was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConfigError {
    /// A field is NaN or infinite.
    NotFinite(&'static str),
    /// A field that must be > 0 is not.
    NotPositive(&'static str),
    /// `min_length_m` must be > 0 and below `max_length_m`.
    InvalidStroke {
        /// Retracted end (m).
        min_m: f32,
        /// Extended end (m).
        max_m: f32,
    },
    /// The homing/stopping ramp would be clipped by the rate limit.
    RampFasterThanLimit {
        /// `ramp_rate_m_per_s`.
        ramp_m_per_s: f32,
        /// `max_rate_m_per_s`.
        max_m_per_s: f32,
    },
    /// The homing tolerance is not smaller than the stroke.
    ToleranceTooLarge {
        /// `homing_tolerance_m`.
        tolerance_m: f32,
        /// The stroke (m).
        stroke_m: f32,
    },
    /// The sensor timeout is shorter than one control period.
    SensorTimeoutTooShort {
        /// `sensor_timeout_us`.
        timeout_us: u64,
        /// `control_period_us`.
        period_us: u64,
    },
    /// The gait commands lengths outside the stroke.
    GaitOutsideStroke {
        /// Shortest length of the gait (m).
        gait_min_m: f32,
        /// Longest length of the gait (m).
        gait_max_m: f32,
    },
    /// The gait is faster than the rate limit.
    GaitTooFast {
        /// The gait's peak speed (m/s).
        peak_m_per_s: f32,
        /// `max_rate_m_per_s`.
        max_m_per_s: f32,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotFinite(n) => write!(f, "`{n}` is not a finite number"),
            Self::NotPositive(n) => write!(f, "`{n}` must be > 0"),
            Self::InvalidStroke { min_m, max_m } => {
                write!(
                    f,
                    "stroke must satisfy 0 < min < max, got {min_m} m .. {max_m} m"
                )
            }
            Self::RampFasterThanLimit {
                ramp_m_per_s,
                max_m_per_s,
            } => write!(
                f,
                "ramp rate {ramp_m_per_s} m/s exceeds the rate limit {max_m_per_s} m/s"
            ),
            Self::ToleranceTooLarge {
                tolerance_m,
                stroke_m,
            } => {
                write!(
                    f,
                    "homing tolerance {tolerance_m} m is not below the stroke {stroke_m} m"
                )
            }
            Self::SensorTimeoutTooShort {
                timeout_us,
                period_us,
            } => write!(
                f,
                "sensor timeout {timeout_us} us is shorter than the control period {period_us} us"
            ),
            Self::GaitOutsideStroke {
                gait_min_m,
                gait_max_m,
            } => write!(
                f,
                "the gait commands {gait_min_m} m .. {gait_max_m} m, outside the stroke"
            ),
            Self::GaitTooFast {
                peak_m_per_s,
                max_m_per_s,
            } => write!(
                f,
                "the gait needs {:.3} mm/s, above the rate limit of {:.3} mm/s",
                peak_m_per_s * 1000.0,
                max_m_per_s * 1000.0
            ),
        }
    }
}

impl core::error::Error for ConfigError {}

impl ControllerConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let reals = [
            ("min_length_m", self.min_length_m),
            ("max_length_m", self.max_length_m),
            ("max_rate_m_per_s", self.max_rate_m_per_s),
            ("ramp_rate_m_per_s", self.ramp_rate_m_per_s),
            ("tracking_error_limit_m", self.tracking_error_limit_m),
            ("homing_tolerance_m", self.homing_tolerance_m),
        ];
        if let Some((n, _)) = reals.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ConfigError::NotFinite(n));
        }
        if !(self.min_length_m > 0.0 && self.min_length_m < self.max_length_m) {
            return Err(ConfigError::InvalidStroke {
                min_m: self.min_length_m,
                max_m: self.max_length_m,
            });
        }
        if let Some((n, _)) = reals.iter().skip(2).find(|(_, v)| *v <= 0.0) {
            return Err(ConfigError::NotPositive(n));
        }
        if self.control_period_us == 0 {
            return Err(ConfigError::NotPositive("control_period_us"));
        }
        if self.ramp_rate_m_per_s > self.max_rate_m_per_s {
            return Err(ConfigError::RampFasterThanLimit {
                ramp_m_per_s: self.ramp_rate_m_per_s,
                max_m_per_s: self.max_rate_m_per_s,
            });
        }
        let stroke_m = self.max_length_m - self.min_length_m;
        if self.homing_tolerance_m >= stroke_m {
            return Err(ConfigError::ToleranceTooLarge {
                tolerance_m: self.homing_tolerance_m,
                stroke_m,
            });
        }
        if self.sensor_timeout_us < self.control_period_us {
            return Err(ConfigError::SensorTimeoutTooShort {
                timeout_us: self.sensor_timeout_us,
                period_us: self.control_period_us,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_does_not_clip_step() {
        let c = ControllerConfig::default();
        assert_eq!(c.validate(), Ok(()));
        assert!(
            c.max_rate_m_per_s > 1.875 * 0.08 / 5.0,
            "STEP5 peak must pass too"
        );
    }

    #[test]
    fn each_bad_field_is_named() {
        let d = ControllerConfig::default();
        let err = |c: ControllerConfig| c.validate().unwrap_err();
        assert_eq!(
            err(ControllerConfig {
                max_rate_m_per_s: f32::NAN,
                ..d
            }),
            ConfigError::NotFinite("max_rate_m_per_s")
        );
        assert_eq!(
            err(ControllerConfig {
                min_length_m: f32::INFINITY,
                ..d
            }),
            ConfigError::NotFinite("min_length_m")
        );
        assert!(matches!(
            err(ControllerConfig {
                min_length_m: 0.3,
                ..d
            }),
            ConfigError::InvalidStroke { .. }
        ));
        assert!(matches!(
            err(ControllerConfig {
                min_length_m: 0.0,
                ..d
            }),
            ConfigError::InvalidStroke { .. }
        ));
        assert_eq!(
            err(ControllerConfig {
                tracking_error_limit_m: 0.0,
                ..d
            }),
            ConfigError::NotPositive("tracking_error_limit_m")
        );
        assert_eq!(
            err(ControllerConfig {
                homing_tolerance_m: -1.0,
                ..d
            }),
            ConfigError::NotPositive("homing_tolerance_m")
        );
        assert_eq!(
            err(ControllerConfig {
                ramp_rate_m_per_s: 0.0,
                ..d
            }),
            ConfigError::NotPositive("ramp_rate_m_per_s")
        );
        assert_eq!(
            err(ControllerConfig {
                control_period_us: 0,
                ..d
            }),
            ConfigError::NotPositive("control_period_us")
        );
        assert!(matches!(
            err(ControllerConfig {
                ramp_rate_m_per_s: 0.06,
                ..d
            }),
            ConfigError::RampFasterThanLimit { .. }
        ));
        assert!(matches!(
            err(ControllerConfig {
                homing_tolerance_m: 0.08,
                ..d
            }),
            ConfigError::ToleranceTooLarge { .. }
        ));
        assert_eq!(
            err(ControllerConfig {
                sensor_timeout_us: 999,
                ..d
            }),
            ConfigError::SensorTimeoutTooShort {
                timeout_us: 999,
                period_us: 1000
            }
        );
    }
}
