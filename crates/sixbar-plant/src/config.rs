//! Plant configuration: integrator, actuators, strings, contacts. `Default` is the model of
//! `docs/plant.md` for the paper's robot (Tables 2-3); every value the paper does not give is
//! documented at its field.

use serde::{Deserialize, Serialize};

use crate::PlantError;
pub use sixbar_model::{PreloadPose, StringLaw};

/// The linear actuator inside each bar (a position servo; not specified by the paper).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorParams {
    /// Largest stroke rate (m/s). 50 mm/s: twice the 24 mm/s peak of Table 4's STEP windows
    /// (80 mm in 5 s), a typical small lead-screw actuator.
    pub max_speed_m_s: f64,
    /// Largest axial force the servo can exert (N). Above it the bar is back-driven.
    pub max_force_n: f64,
    /// Continuous saturation longer than this latches an over-force fault (s).
    pub over_force_fault_s: f64,
    /// A bar faster than this reports `MOVING` (m/s).
    pub moving_threshold_m_s: f64,
    /// Within this distance of a stroke end the bar reports `AT_MIN_STOP` / `AT_MAX_STOP` (m).
    pub stop_tolerance_m: f64,
    /// Commanded targets up to this far outside the stroke are clamped to it instead of
    /// refused (m); absorbs the `f32` rounding of `0.18` and `0.26`.
    pub command_tolerance_m: f64,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            max_speed_m_s: 0.05,
            max_force_n: 400.0,
            over_force_fault_s: 0.2,
            moving_threshold_m_s: 1e-4,
            stop_tolerance_m: 5e-5,
            command_tolerance_m: 1e-6,
        }
    }
}

/// Normal-force law of a contact in the style of ADAMS' `IMPACT` function:
/// `F = k d^e + STEP(d, 0, 0, d_max, c_max) * (penetration rate)`, never negative.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactParams {
    /// Stiffness `k` (N / m^e).
    pub stiffness: f64,
    /// Force exponent `e` (>= 1).
    pub exponent: f64,
    /// Full damping `c_max` (N s/m), reached at penetration `d_max`.
    pub max_damping_n_s_per_m: f64,
    /// Penetration `d_max` over which damping is ramped in by STEP (m).
    pub damping_depth_m: f64,
}

impl ContactParams {
    /// The ground under an end cap: 0.07 mm penetration under a typical 3 N node load, 0.5 mm
    /// under 60 N; critically damped-ish at 0.1 mm.
    pub const GROUND: Self = Self {
        stiffness: 5.0e6,
        exponent: 1.5,
        max_damping_n_s_per_m: 100.0,
        damping_depth_m: 1e-4,
    };
    /// Bar against bar (capsules): stiffer, 0.1 mm at 100 N.
    pub const BAR: Self = Self {
        stiffness: 1.0e8,
        exponent: 1.5,
        max_damping_n_s_per_m: 100.0,
        damping_depth_m: 1e-4,
    };

    /// Elastic normal force at penetration `d` (m), N.
    pub fn elastic_force_n(&self, d: f64) -> f64 {
        if d <= 0.0 {
            0.0
        } else {
            self.stiffness * d.powf(self.exponent)
        }
    }
}

impl Default for ContactParams {
    fn default() -> Self {
        Self::GROUND
    }
}

/// Friction transition of the ground contact (the coefficients are the robot's Table 3 values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionParams {
    /// Below this slip speed a contact can stick (static coefficient), m/s.
    pub stiction_velocity_m_s: f64,
    /// Above this slip speed the dynamic coefficient applies fully; in between the
    /// coefficient is `STEP(v, v_s, mu_s, v_d, mu_d)` as in ADAMS, m/s.
    pub transition_velocity_m_s: f64,
    /// Largest stiction deformation (m): a sticking contact is held by a tangential spring
    /// that reaches `mu_s N` at this displacement (ADAMS' "max stiction deformation"), so a
    /// resting robot cannot creep and the model converges as the step shrinks.
    pub stiction_deformation_m: f64,
    /// Friction coefficient between two bars (not in the paper; 0.3, tube on tube).
    pub bar_bar_mu: f64,
    /// Turn a sliding ground contact's Coulomb force with its slip within the step (implicit
    /// direction: across the slip it is a damper `mu N / |v|` in the direct solve). On by
    /// default: it gets the sideways creep of a sliding bar right at 1 ms and makes 60 s
    /// results about ten times less sensitive to 0.1 % parameter changes; off, the friction
    /// keeps the slip direction of the start of the step (the default before session 5;
    /// `docs/plant.md`, "Convergence and sensitivity").
    pub implicit_direction: bool,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            stiction_velocity_m_s: 1e-3,
            transition_velocity_m_s: 1e-2,
            stiction_deformation_m: 5e-5,
            bar_bar_mu: 0.3,
            implicit_direction: true,
        }
    }
}

/// Everything about the plant that is not a robot parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    /// Physics step (s). Must divide the control period into a whole number of substeps.
    /// Default 0.125 ms, eight substeps per 1 ms control period: the step at which Table 4's
    /// 60 s displacement is converged in distribution (`docs/plant.md`, "Convergence and
    /// sensitivity"); 1 ms is 6.5-7.5 times faster and about a tenth short.
    pub dt_s: f64,
    /// Control period (us): commands are held for one period, readings sampled at its end.
    pub control_period_us: u64,
    /// String law (default: bidirectional, as the paper's ADAMS springs).
    pub string_law: StringLaw,
    /// Pose in which the robot's string preload is measured, setting the strings' rest length
    /// (`None`: by law, [`PlantConfig::preload_pose`]).
    pub preload_pose: Option<PreloadPose>,
    /// Hull face put on the ground first, 0-based node indices in any order (`None`: the
    /// default face n5-n11-n12, bar L6 lying on the ground; see `docs/plant.md`).
    pub rest_face: Option<[usize; 3]>,
    /// Servo actuators.
    pub actuator: ActuatorParams,
    /// Ground plane contact law (`None`: no ground, e.g. for free fall).
    pub ground: Option<ContactParams>,
    /// Bar-bar capsule contact law (`None`: bars pass through each other).
    pub bar_contact: Option<ContactParams>,
    /// Friction transition velocities and bar-bar friction.
    pub friction: FrictionParams,
    /// Slope of the ground (rad): gravity gets a downhill component along world +x.
    pub ground_slope_rad: f64,
    /// Most active-set passes of the implicit velocity solve per substep (each refactorizes;
    /// contacts that separate, cables that slacken, contacts that break away or stop).
    pub solver_iterations: u32,
    /// `settle()`: a phase ends when no node moves faster than this (m/s).
    pub settle_speed_m_s: f64,
    /// `settle()`: longest time of each phase (s).
    pub settle_max_s: f64,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            dt_s: 1.25e-4,
            control_period_us: 1000,
            string_law: StringLaw::Bidirectional,
            preload_pose: None,
            rest_face: None,
            actuator: ActuatorParams::default(),
            ground: Some(ContactParams::GROUND),
            bar_contact: Some(ContactParams::BAR),
            friction: FrictionParams::default(),
            ground_slope_rad: 0.0,
            solver_iterations: 8,
            settle_speed_m_s: 1e-5,
            settle_max_s: 10.0,
        }
    }
}

impl PlantConfig {
    /// The preload pose in effect: the configured one, else by string law. Bidirectional
    /// springs (the paper's model) take Table 3's preload in the Table 2 pose; tension-only
    /// cables take it in the self-stressed form, the only pose in which a cable net carries
    /// prestress (with the Table 2 preload the cables go slack and the robot collapses;
    /// `docs/plant.md`).
    pub fn preload_pose(&self) -> PreloadPose {
        self.preload_pose.unwrap_or(match self.string_law {
            StringLaw::Bidirectional => PreloadPose::Table2,
            StringLaw::TensionOnly => PreloadPose::SelfStressed,
        })
    }

    /// Rest length of every string (m) for `robot` under this configuration.
    pub fn string_rest_length_m(&self, robot: &sixbar_model::RobotParams) -> f64 {
        robot.string_rest_length_for_m(self.preload_pose())
    }
}

fn finite(name: &'static str, v: f64) -> Result<f64, PlantError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PlantError::Config {
            field: name,
            value: v,
            reason: "not a finite number",
        })
    }
}

fn positive(name: &'static str, v: f64) -> Result<(), PlantError> {
    if finite(name, v)? > 0.0 {
        Ok(())
    } else {
        Err(PlantError::Config {
            field: name,
            value: v,
            reason: "must be > 0",
        })
    }
}

fn non_negative(name: &'static str, v: f64) -> Result<(), PlantError> {
    if finite(name, v)? >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::Config {
            field: name,
            value: v,
            reason: "must be >= 0",
        })
    }
}

impl ContactParams {
    fn validate(&self, prefix: &'static [&'static str; 4]) -> Result<(), PlantError> {
        positive(prefix[0], self.stiffness)?;
        if !(finite(prefix[1], self.exponent)? >= 1.0 && self.exponent <= 3.0) {
            return Err(PlantError::Config {
                field: prefix[1],
                value: self.exponent,
                reason: "must be in [1, 3]",
            });
        }
        non_negative(prefix[2], self.max_damping_n_s_per_m)?;
        positive(prefix[3], self.damping_depth_m)
    }
}

impl PlantConfig {
    /// The smallest physics step accepted (s): 1 us, 125 times below the default.
    pub const MIN_DT_S: f64 = 1e-6;

    /// Number of physics substeps per control period.
    pub fn substeps(&self) -> u32 {
        self.rounded_substeps() as u32
    }

    /// The control period over the step, rounded to a whole number (not cast, so that
    /// [`PlantConfig::validate`] can bound it).
    fn rounded_substeps(&self) -> f64 {
        (self.control_period_us as f64 * 1e-6 / self.dt_s).round()
    }

    /// The physics step for a control period when none is given: the default 0.125 ms, or,
    /// for a period it does not divide into whole substeps, the largest step below it that does
    /// (0.1 ms at 200 us).
    pub fn default_dt_s(control_period_us: u64) -> f64 {
        let cfg = Self {
            control_period_us,
            ..Self::default()
        };
        if cfg.step_divides_period() {
            return cfg.dt_s;
        }
        let period_us = control_period_us as f64;
        period_us / (period_us / 1e6 / cfg.dt_s).ceil().max(1.0) / 1e6
    }

    /// Whether `dt_s` divides the control period into a whole number (at least one) of substeps.
    fn step_divides_period(&self) -> bool {
        let period_s = self.control_period_us as f64 * 1e-6;
        let n = self.rounded_substeps();
        n >= 1.0 && (n * self.dt_s - period_s).abs() <= 1e-9 * period_s
    }

    /// Checks every field; `Plant::new` refuses an invalid configuration with the reason.
    pub fn validate(&self) -> Result<(), PlantError> {
        positive("dt_s", self.dt_s)?;
        if self.control_period_us == 0 {
            return Err(PlantError::Config {
                field: "control_period_us",
                value: 0.0,
                reason: "must be > 0",
            });
        }
        if !self.step_divides_period() {
            return Err(PlantError::Config {
                field: "dt_s",
                value: self.dt_s,
                reason: "must divide the control period into a whole number of substeps",
            });
        }
        // a 60 s run at 1 us is already some 6e7 substeps (minutes); below it a run only
        // looks hung
        if self.dt_s < Self::MIN_DT_S {
            return Err(PlantError::Config {
                field: "dt_s",
                value: self.dt_s,
                reason: "must be >= 1 us (smaller steps take hours for a few seconds of gait)",
            });
        }
        if self.rounded_substeps() > 1e6 {
            return Err(PlantError::Config {
                field: "dt_s",
                value: self.dt_s,
                reason: "more than 1e6 substeps per period",
            });
        }
        // explicit string stiffness: a step above a few ms is unstable whatever the solver
        if self.dt_s > 2e-3 {
            return Err(PlantError::Config {
                field: "dt_s",
                value: self.dt_s,
                reason: "must be <= 2 ms for stability",
            });
        }
        let a = &self.actuator;
        positive("actuator.max_speed_m_s", a.max_speed_m_s)?;
        positive("actuator.max_force_n", a.max_force_n)?;
        positive("actuator.over_force_fault_s", a.over_force_fault_s)?;
        non_negative("actuator.moving_threshold_m_s", a.moving_threshold_m_s)?;
        non_negative("actuator.stop_tolerance_m", a.stop_tolerance_m)?;
        non_negative("actuator.command_tolerance_m", a.command_tolerance_m)?;
        if let Some(g) = &self.ground {
            g.validate(&[
                "ground.stiffness",
                "ground.exponent",
                "ground.max_damping_n_s_per_m",
                "ground.damping_depth_m",
            ])?;
        }
        if let Some(b) = &self.bar_contact {
            b.validate(&[
                "bar_contact.stiffness",
                "bar_contact.exponent",
                "bar_contact.max_damping_n_s_per_m",
                "bar_contact.damping_depth_m",
            ])?;
        }
        let f = &self.friction;
        positive("friction.stiction_velocity_m_s", f.stiction_velocity_m_s)?;
        positive(
            "friction.transition_velocity_m_s",
            f.transition_velocity_m_s,
        )?;
        if f.transition_velocity_m_s <= f.stiction_velocity_m_s {
            return Err(PlantError::Config {
                field: "friction.transition_velocity_m_s",
                value: f.transition_velocity_m_s,
                reason: "must exceed friction.stiction_velocity_m_s",
            });
        }
        positive("friction.stiction_deformation_m", f.stiction_deformation_m)?;
        non_negative("friction.bar_bar_mu", f.bar_bar_mu)?;
        if finite("ground_slope_rad", self.ground_slope_rad)?.abs() >= core::f64::consts::FRAC_PI_2
        {
            return Err(PlantError::Config {
                field: "ground_slope_rad",
                value: self.ground_slope_rad,
                reason: "must be within (-pi/2, pi/2)",
            });
        }
        if self.solver_iterations == 0 || self.solver_iterations > 1000 {
            return Err(PlantError::Config {
                field: "solver_iterations",
                value: self.solver_iterations as f64,
                reason: "must be in 1..=1000",
            });
        }
        positive("settle_speed_m_s", self.settle_speed_m_s)?;
        positive("settle_max_s", self.settle_max_s)?;
        if let Some(face) = self.rest_face
            && let Some(&bad) = face.iter().find(|&&n| n >= sixbar_model::NODE_COUNT)
        {
            return Err(PlantError::Config {
                field: "rest_face",
                value: bad as f64,
                reason: "node index out of range 0..12",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_step_divides_every_control_period() {
        let d = PlantConfig::default().dt_s;
        assert_eq!(PlantConfig::default_dt_s(1000), d);
        assert_eq!(PlantConfig::default_dt_s(2000), d);
        assert_eq!(PlantConfig::default_dt_s(200), 1e-4);
        assert_eq!(PlantConfig::default_dt_s(100), 1e-4);
        for control_period_us in [1, 50, 125, 200, 333, 1000, 1001, 5000, 20_000] {
            let dt_s = PlantConfig::default_dt_s(control_period_us);
            let cfg = PlantConfig {
                dt_s,
                control_period_us,
                ..Default::default()
            };
            cfg.validate().expect("a valid default step");
            assert!(dt_s <= d, "{control_period_us} us: {dt_s}");
        }
    }
}
