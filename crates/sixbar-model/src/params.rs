//! Robot parameters (Table 3 of the paper), all in SI units.

use core::fmt;

/// Physical parameters of the robot. `Default` is the paper's Table 3 (converted to SI) plus the
/// values the paper leaves open (stroke, radii), which are documented per field.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct RobotParams {
    /// Bar length when fully retracted, `l_s` (Table 3: 180 mm).
    pub bar_length_m: f64,
    /// Bar length when fully extended (section 3: 260 mm).
    pub bar_max_length_m: f64,
    /// Distance between the two parallel bars of one plane, `d` (Table 3: 200 mm).
    pub bar_spacing_m: f64,
    /// Mass of one bar (Table 3: 150 g).
    pub bar_mass_kg: f64,
    /// String spring stiffness (Table 3: 5 N/mm).
    pub string_stiffness_n_per_m: f64,
    /// String damping coefficient (Table 3: 8e-2 N s/mm).
    pub string_damping_n_s_per_m: f64,
    /// String preload in the Table 2 pose (Table 3: 10 N).
    pub string_preload_n: f64,
    /// Static friction coefficient with the ground (Table 3: 0.9).
    pub static_friction: f64,
    /// Dynamic friction coefficient with the ground (Table 3: 0.7).
    pub dynamic_friction: f64,
    /// Gravitational acceleration (9.81 m/s^2).
    pub gravity_m_per_s2: f64,
    /// Radius of the spherical end caps and of the bar body (not in the paper; 10 mm).
    pub bar_radius_m: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        Self {
            bar_length_m: 0.180,
            bar_max_length_m: 0.260,
            bar_spacing_m: 0.200,
            bar_mass_kg: 0.150,
            string_stiffness_n_per_m: 5_000.0,
            string_damping_n_s_per_m: 80.0,
            string_preload_n: 10.0,
            static_friction: 0.9,
            dynamic_friction: 0.7,
            gravity_m_per_s2: 9.81,
            bar_radius_m: 0.010,
        }
    }
}

/// Constitutive law of the 24 strings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum StringLaw {
    /// ADAMS' translational spring-damper: `F = k (L - L0) + c dL/dt` in both directions (a
    /// string shorter than its rest length pushes). The paper's model.
    #[default]
    Bidirectional,
    /// A cable: `F = max(0, k (L - L0) + c dL/dt)` while `L > L0`, zero (slack) otherwise.
    TensionOnly,
}

impl core::str::FromStr for StringLaw {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "bidirectional" => Ok(Self::Bidirectional),
            "tension-only" => Ok(Self::TensionOnly),
            _ => Err("unknown string law (expected `bidirectional` or `tension-only`)"),
        }
    }
}

impl core::fmt::Display for StringLaw {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::Bidirectional => "bidirectional",
            Self::TensionOnly => "tension-only",
        })
    }
}

/// The pose in which Table 3's string preload is measured, which sets the strings' rest length.
///
/// The paper gives the preload (10 N) with the Table 2 pose, but that pose is not an equilibrium
/// (`docs/paper-errata.md`): it relaxes to a form with every string at its rest length, so
/// the preload is lost. Springs that also push (the paper's ADAMS model) stand without it; a
/// cable net does not, it collapses. A physical tensegrity is built in its self-stressed form
/// (`d = l/2`) with the cables shortened by preload / stiffness, which is what
/// [`SelfStressed`](Self::SelfStressed) models.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum PreloadPose {
    /// Rest length = Table 2 string length - preload / stiffness (the paper; 132.9 mm).
    #[default]
    Table2,
    /// Rest length = self-stressed string length `l sqrt(3/8)` - preload / stiffness (108.2 mm):
    /// the retracted robot stands with every string at the preload.
    SelfStressed,
}

impl core::str::FromStr for PreloadPose {
    type Err = &'static str;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "table2" => Ok(Self::Table2),
            "self-stressed" => Ok(Self::SelfStressed),
            _ => Err("expected `table2` or `self-stressed`"),
        }
    }
}

impl fmt::Display for PreloadPose {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Table2 => "table2",
            Self::SelfStressed => "self-stressed",
        })
    }
}

/// Why a parameter set was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ParamError {
    /// A value is NaN or infinite.
    NotFinite(&'static str),
    /// A value that must be strictly positive is not.
    NotPositive(&'static str, f64),
    /// A value that must be zero or more is negative.
    Negative(&'static str, f64),
    /// The extended length is shorter than the retracted one.
    StrokeOutsideBar {
        /// Retracted length (m).
        min_m: f64,
        /// Extended length (m).
        max_m: f64,
    },
    /// Dynamic friction exceeds static friction.
    FrictionOrder {
        /// Static coefficient.
        static_mu: f64,
        /// Dynamic coefficient.
        dynamic_mu: f64,
    },
    /// The preload would make the rest length zero or negative.
    PreloadTooLarge {
        /// Preload (N).
        preload_n: f64,
        /// Largest preload that keeps a positive rest length (N).
        max_n: f64,
    },
    /// The bars are so thick that two of them would overlap in the Table 2 pose.
    RadiusTooLarge {
        /// Bar (end-cap) radius (m).
        radius_m: f64,
        /// Distance between the closest two bar axes in the Table 2 pose (m), which the bar
        /// diameter must stay below ([`RobotParams::closest_bar_axes_m`]).
        closest_axes_m: f64,
    },
    /// A value lies outside the range the model is built for ([`RobotParams::RANGES`]): so
    /// large or small that derived quantities overflow or lose all precision.
    OutOfRange {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
}

/// A number as an error message shows it: plainly between 1e-4 and 1e9, else in exponent form
/// (`1e308`, not 309 digits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MessageNumber(pub f64);

impl fmt::Display for MessageNumber {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-4..1e9).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use MessageNumber as N;
        match *self {
            Self::NotFinite(name) => write!(f, "parameter `{name}` is not a finite number"),
            Self::NotPositive(name, v) => {
                write!(f, "parameter `{name}` must be > 0, got {}", N(v))
            }
            Self::Negative(name, v) => write!(f, "parameter `{name}` must be >= 0, got {}", N(v)),
            Self::StrokeOutsideBar { min_m, max_m } => write!(
                f,
                "bar_max_length_m ({} m) must be at least bar_length_m ({} m)",
                N(max_m),
                N(min_m)
            ),
            Self::FrictionOrder {
                static_mu,
                dynamic_mu,
            } => write!(
                f,
                "dynamic_friction ({}) must not exceed static_friction ({})",
                N(dynamic_mu),
                N(static_mu)
            ),
            Self::PreloadTooLarge { preload_n, max_n } => write!(
                f,
                "string_preload_n ({preload_n} N) leaves no positive rest length (max {max_n} N)"
            ),
            Self::RadiusTooLarge {
                radius_m,
                closest_axes_m,
            } => {
                write!(
                    f,
                    "bar_radius_m ({} m) is too large: in the Table 2 pose the closest two bar \
                     axes are {:.1} mm apart, and the bar diameter must stay below that",
                    MessageNumber(radius_m),
                    closest_axes_m * 1e3
                )
            }
            Self::OutOfRange {
                name,
                value,
                min,
                max,
            } => write!(
                f,
                "parameter `{name}` = {} is outside the range the model is built for \
                 ({} ..= {})",
                N(value),
                N(min),
                N(max)
            ),
        }
    }
}

impl core::error::Error for ParamError {}

impl RobotParams {
    /// Checks every field; a robot is only built from validated parameters.
    /// The range each parameter must lie in, far beyond any physical six-bar robot (a
    /// millimetre to 100 m, a milligram to 1000 t, ...), so that nothing a user can pass
    /// overflows in the model or the plant (`1e300 kg` would). Checked by [`Self::validate`]
    /// after the sign checks.
    pub const RANGES: [(&'static str, f64, f64); 11] = [
        ("bar_length_m", 1e-3, 100.0),
        ("bar_max_length_m", 1e-3, 100.0),
        ("bar_spacing_m", 1e-3, 100.0),
        ("bar_mass_kg", 1e-6, 1e6),
        ("string_stiffness_n_per_m", 1e-3, 1e9),
        ("string_damping_n_s_per_m", 0.0, 1e9),
        ("string_preload_n", 0.0, 1e9),
        ("static_friction", 0.0, 10.0),
        ("dynamic_friction", 0.0, 10.0),
        ("gravity_m_per_s2", 0.0, 1e3),
        ("bar_radius_m", 1e-5, 10.0),
    ];

    /// Checks every parameter: finite, positive or non-negative where the physics needs it,
    /// within [`Self::RANGES`], and consistent (stroke, friction order, preload, cap radius).
    pub fn validate(&self) -> Result<(), ParamError> {
        let fields: [(&'static str, f64); 11] = [
            ("bar_length_m", self.bar_length_m),
            ("bar_max_length_m", self.bar_max_length_m),
            ("bar_spacing_m", self.bar_spacing_m),
            ("bar_mass_kg", self.bar_mass_kg),
            ("string_stiffness_n_per_m", self.string_stiffness_n_per_m),
            ("string_damping_n_s_per_m", self.string_damping_n_s_per_m),
            ("string_preload_n", self.string_preload_n),
            ("static_friction", self.static_friction),
            ("dynamic_friction", self.dynamic_friction),
            ("gravity_m_per_s2", self.gravity_m_per_s2),
            ("bar_radius_m", self.bar_radius_m),
        ];
        for (name, v) in fields {
            if !v.is_finite() {
                return Err(ParamError::NotFinite(name));
            }
        }
        for (name, v) in [
            ("bar_length_m", self.bar_length_m),
            ("bar_spacing_m", self.bar_spacing_m),
            ("bar_mass_kg", self.bar_mass_kg),
            ("string_stiffness_n_per_m", self.string_stiffness_n_per_m),
            ("bar_radius_m", self.bar_radius_m),
        ] {
            if v <= 0.0 {
                return Err(ParamError::NotPositive(name, v));
            }
        }
        for (name, v) in [
            ("string_damping_n_s_per_m", self.string_damping_n_s_per_m),
            ("string_preload_n", self.string_preload_n),
            ("static_friction", self.static_friction),
            ("dynamic_friction", self.dynamic_friction),
            ("gravity_m_per_s2", self.gravity_m_per_s2),
        ] {
            if v < 0.0 {
                return Err(ParamError::Negative(name, v));
            }
        }
        // RANGES lists the fields in this order (unit test `ranges_follow_the_fields`)
        for ((name, value), (_, min, max)) in fields.into_iter().zip(Self::RANGES) {
            if !(min..=max).contains(&value) {
                return Err(ParamError::OutOfRange {
                    name,
                    value,
                    min,
                    max,
                });
            }
        }
        if self.bar_max_length_m < self.bar_length_m {
            return Err(ParamError::StrokeOutsideBar {
                min_m: self.bar_length_m,
                max_m: self.bar_max_length_m,
            });
        }
        if self.dynamic_friction > self.static_friction {
            return Err(ParamError::FrictionOrder {
                static_mu: self.static_friction,
                dynamic_mu: self.dynamic_friction,
            });
        }
        // the smaller of the two preload poses bounds the preload (both rest lengths positive)
        let max_preload = self.string_stiffness_n_per_m * self.self_stressed_string_length_m();
        if self.string_preload_n >= max_preload {
            return Err(ParamError::PreloadTooLarge {
                preload_n: self.string_preload_n,
                max_n: max_preload,
            });
        }
        let closest_axes_m = self.closest_bar_axes_m();
        if 2.0 * self.bar_radius_m >= closest_axes_m {
            return Err(ParamError::RadiusTooLarge {
                radius_m: self.bar_radius_m,
                closest_axes_m,
            });
        }
        Ok(())
    }

    /// Distance between the closest two bar axes in the Table 2 pose (m): a bar and a bar of
    /// another plane, `sqrt((d/2)^2 + (max(0, d - l)/2)^2)` (100.5 mm for Table 3; the two bars
    /// of one plane are `d` apart).
    pub fn closest_bar_axes_m(&self) -> f64 {
        let h = 0.5 * self.bar_spacing_m;
        let gap = (h - 0.5 * self.bar_length_m).max(0.0);
        libm::sqrt(h * h + gap * gap)
    }

    /// Length of every string in the symmetric Table 2 pose:
    /// `sqrt((d/2)^2 + ((d - l)/2)^2 + (l/2)^2)` (134.91 mm for Table 3).
    pub fn initial_string_length_m(&self) -> f64 {
        let h = 0.5 * self.bar_spacing_m;
        let a = 0.5 * self.bar_length_m;
        libm::sqrt(h * h + (h - a) * (h - a) + a * a)
    }

    /// Rest length of each string: initial length minus preload / stiffness.
    pub fn string_rest_length_m(&self) -> f64 {
        self.initial_string_length_m() - self.string_preload_n / self.string_stiffness_n_per_m
    }

    /// Length of every string in the symmetric self-stressed form of the retracted robot, the
    /// pose where a cable net can carry prestress: `d = l/2` (the root of
    /// [`symmetric_equilibrium_residual_m`](Self::symmetric_equilibrium_residual_m)), where the
    /// string length `sqrt((d/2)^2 + ((d - l)/2)^2 + (l/2)^2)` becomes `l sqrt(3/8)`
    /// (110.23 mm for Table 3).
    pub fn self_stressed_string_length_m(&self) -> f64 {
        self.bar_length_m * libm::sqrt(3.0 / 8.0)
    }

    /// Rest length of each string with the preload applied in `pose`: that pose's string length
    /// minus preload / stiffness ([`PreloadPose`]).
    pub fn string_rest_length_for_m(&self, pose: PreloadPose) -> f64 {
        let length = match pose {
            PreloadPose::Table2 => self.initial_string_length_m(),
            PreloadPose::SelfStressed => self.self_stressed_string_length_m(),
        };
        length - self.string_preload_n / self.string_stiffness_n_per_m
    }

    /// Actuator stroke (m): extended minus retracted length (80 mm for the paper).
    pub fn stroke_m(&self) -> f64 {
        self.bar_max_length_m - self.bar_length_m
    }

    /// Radius of a node from the centre in the Table 2 pose, the paper's "rolling radius"
    /// `R = sqrt((d/2)^2 + (l_s/2)^2)` (eq. 25).
    pub fn node_radius_m(&self) -> f64 {
        let h = 0.5 * self.bar_spacing_m;
        let a = 0.5 * self.bar_length_m;
        libm::sqrt(h * h + a * a)
    }

    /// Residual of the symmetric self-equilibrium condition. With equal string force densities
    /// the x-resultant of the four strings at a node is `q (2d - l)`, which a bar (acting along
    /// its own axis) cannot balance unless `l = 2 d`. Returns `2d - l` in metres.
    pub fn symmetric_equilibrium_residual_m(&self) -> f64 {
        2.0 * self.bar_spacing_m - self.bar_length_m
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    #[test]
    fn numbers_in_messages_are_short() {
        use std::format;
        assert_eq!(format!("{}", MessageNumber(1e308)), "1e308");
        assert_eq!(format!("{}", MessageNumber(-1e-300)), "-1e-300");
        assert_eq!(format!("{}", MessageNumber(0.15)), "0.15");
        assert_eq!(format!("{}", MessageNumber(5000.0)), "5000");
        assert_eq!(format!("{}", MessageNumber(0.0)), "0");
    }

    #[test]
    fn defaults_are_table3_in_si() {
        let p = RobotParams::default();
        assert_eq!(p.bar_length_m, 0.18);
        assert_eq!(p.bar_spacing_m, 0.2);
        assert_eq!(p.bar_mass_kg, 0.15);
        assert_eq!(p.string_stiffness_n_per_m, 5000.0);
        assert_eq!(p.string_damping_n_s_per_m, 80.0);
        assert_eq!(p.string_preload_n, 10.0);
        assert!(p.validate().is_ok());
        assert!((p.initial_string_length_m() - 0.134_907).abs() < 1e-6);
        assert!((p.string_rest_length_m() - 0.132_907).abs() < 1e-6);
        assert!((p.node_radius_m() - 0.134_536).abs() < 1e-6);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let ok = RobotParams::default();
        let mut p = ok;
        p.bar_mass_kg = -0.1;
        assert_eq!(
            p.validate(),
            Err(ParamError::NotPositive("bar_mass_kg", -0.1))
        );
        let mut p = ok;
        p.string_stiffness_n_per_m = f64::NAN;
        assert_eq!(
            p.validate(),
            Err(ParamError::NotFinite("string_stiffness_n_per_m"))
        );
        let mut p = ok;
        p.bar_max_length_m = 0.1;
        assert!(matches!(
            p.validate(),
            Err(ParamError::StrokeOutsideBar { .. })
        ));
        let mut p = ok;
        p.dynamic_friction = 1.0;
        assert!(matches!(
            p.validate(),
            Err(ParamError::FrictionOrder { .. })
        ));
        let mut p = ok;
        p.string_preload_n = 1e6;
        assert!(matches!(
            p.validate(),
            Err(ParamError::PreloadTooLarge { .. })
        ));
        let mut p = ok;
        p.gravity_m_per_s2 = f64::INFINITY;
        assert!(matches!(p.validate(), Err(ParamError::NotFinite(_))));
        let mut p = ok;
        p.bar_radius_m = 0.15;
        assert!(matches!(
            p.validate(),
            Err(ParamError::RadiusTooLarge { .. })
        ));
        // bars of different planes are closer than the bars of one plane: 100.5 mm for Table 3
        assert!((ok.closest_bar_axes_m() - 0.1005).abs() < 1e-4);
        let mut p = ok;
        p.bar_radius_m = 0.06;
        let e = p.validate().unwrap_err();
        assert!(
            matches!(e, ParamError::RadiusTooLarge { closest_axes_m, .. } if closest_axes_m == ok.closest_bar_axes_m()),
            "{e}"
        );
        p.bar_radius_m = 0.05;
        assert!(p.validate().is_ok(), "a 100 mm diameter just fits");
        // finite but absurd: refused by range, not left to overflow in the plant
        let mut p = ok;
        p.bar_mass_kg = 1e300;
        assert_eq!(
            p.validate(),
            Err(ParamError::OutOfRange {
                name: "bar_mass_kg",
                value: 1e300,
                min: 1e-6,
                max: 1e6
            })
        );
        let mut p = ok;
        (p.bar_length_m, p.bar_max_length_m, p.bar_spacing_m) = (1e300, 1e300, 1e300);
        assert!(matches!(
            p.validate(),
            Err(ParamError::OutOfRange {
                name: "bar_length_m",
                ..
            })
        ));
        let mut p = ok;
        p.bar_length_m = 1e-300;
        let msg = std::format!("{}", p.validate().unwrap_err());
        assert!(
            msg.contains("outside the range the model is built for"),
            "{msg}"
        );
    }

    #[test]
    fn ranges_follow_the_fields_and_hold_the_paper_robot() {
        let p = RobotParams::default();
        let names: [&str; 11] = [
            "bar_length_m",
            "bar_max_length_m",
            "bar_spacing_m",
            "bar_mass_kg",
            "string_stiffness_n_per_m",
            "string_damping_n_s_per_m",
            "string_preload_n",
            "static_friction",
            "dynamic_friction",
            "gravity_m_per_s2",
            "bar_radius_m",
        ];
        assert_eq!(RobotParams::RANGES.map(|(n, _, _)| n), names);
        // each bound is accepted, one step past it refused
        for (i, (name, min, max)) in RobotParams::RANGES.into_iter().enumerate() {
            for (v, ok) in [(max, true), (max * 1.000_001, false)] {
                let mut q = p;
                let field = match i {
                    0 => &mut q.bar_length_m,
                    1 => &mut q.bar_max_length_m,
                    2 => &mut q.bar_spacing_m,
                    3 => &mut q.bar_mass_kg,
                    4 => &mut q.string_stiffness_n_per_m,
                    5 => &mut q.string_damping_n_s_per_m,
                    6 => &mut q.string_preload_n,
                    7 => &mut q.static_friction,
                    8 => &mut q.dynamic_friction,
                    9 => &mut q.gravity_m_per_s2,
                    _ => &mut q.bar_radius_m,
                };
                *field = v;
                let range_error = matches!(q.validate(), Err(ParamError::OutOfRange { name: n, .. }) if n == name);
                assert_eq!(range_error, !ok, "{name} = {v} (min {min})");
            }
        }
    }

    #[test]
    fn self_stressed_form_is_the_root_of_the_equilibrium_residual() {
        let p = RobotParams::default();
        let mut q = p;
        q.bar_spacing_m = 0.5 * p.bar_length_m;
        assert_eq!(q.symmetric_equilibrium_residual_m(), 0.0);
        // at d = l/2 the Table 2 string-length formula gives the self-stressed length
        assert!((q.initial_string_length_m() - p.self_stressed_string_length_m()).abs() < 1e-15);
        assert!((p.self_stressed_string_length_m() - 0.110_227).abs() < 1e-6);
        let table2 = p.string_rest_length_for_m(PreloadPose::Table2);
        assert_eq!(table2, p.string_rest_length_m());
        let ss = p.string_rest_length_for_m(PreloadPose::SelfStressed);
        assert!((ss - 0.108_227).abs() < 1e-6);
        assert_eq!("self-stressed".parse(), Ok(PreloadPose::SelfStressed));
        assert_eq!(
            std::string::ToString::to_string(&PreloadPose::SelfStressed),
            "self-stressed"
        );
        assert!("bogus".parse::<PreloadPose>().is_err());
    }

    #[test]
    fn table2_pose_is_not_a_self_equilibrium() {
        // 2d - l = 0.22 m != 0: the Table 2 pose with Table 3 parameters is not an equilibrium.
        let p = RobotParams::default();
        assert!((p.symmetric_equilibrium_residual_m() - 0.22).abs() < 1e-12);
    }
}
