//! Ensembles for sensitivity and convergence studies.
//!
//! A 60 s locomotion result of this robot is not a smooth function of its parameters: which foot
//! slips when a bar pushes along the ground, and whether the robot rocks back from an edge, are
//! near-ties that a 0.1 % change of a friction coefficient decides (`docs/plant.md`,
//! "Convergence and sensitivity"). What converges as the step shrinks is the distribution of
//! the result over such physically indistinguishable robots, so convergence is judged on the
//! mean of an ensemble, with its standard error.

use sixbar_model::RobotParams;

/// The paper's robot `p` and eight that differ from it by 0.1-0.2 % in one parameter each:
/// static friction (x 0.998, 0.999, 1.001, 1.002), dynamic friction and bar mass (x 0.999,
/// 1.001). All nine are valid if `p` is: where the two friction coefficients are within 0.2 %
/// of each other (`mu_s = mu_d`, one Coulomb coefficient), the other one moves with the
/// perturbed one as far as `mu_d <= mu_s` needs.
pub fn perturbed_params(p: &RobotParams) -> [(&'static str, RobotParams); 9] {
    let p = *p;
    let friction = |static_friction: f64, dynamic_friction: f64| RobotParams {
        static_friction,
        dynamic_friction,
        ..p
    };
    // the perturbed coefficient as scaled, the other one only as far as `mu_d <= mu_s` needs
    let mu_s = |f: f64| {
        let s = p.static_friction * f;
        friction(s, p.dynamic_friction.min(s))
    };
    let mu_d = |f: f64| {
        let d = p.dynamic_friction * f;
        friction(p.static_friction.max(d), d)
    };
    let mass = |f: f64| RobotParams {
        bar_mass_kg: p.bar_mass_kg * f,
        ..p
    };
    [
        ("as given", p),
        ("mu_s x 0.998", mu_s(0.998)),
        ("mu_s x 0.999", mu_s(0.999)),
        ("mu_s x 1.001", mu_s(1.001)),
        ("mu_s x 1.002", mu_s(1.002)),
        ("mu_d x 0.999", mu_d(0.999)),
        ("mu_d x 1.001", mu_d(1.001)),
        ("mass x 0.999", mass(0.999)),
        ("mass x 1.001", mass(1.001)),
    ]
}

/// Mean, spread and range of a sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Spread {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (`n - 1`); zero for fewer than two values.
    pub sd: f64,
    /// Standard error of the mean, `sd / sqrt(n)`.
    pub standard_error: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    /// The spread of `values`; `None` if there are none or one is not finite.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        let sd = if n > 1 {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let (min, max) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        Some(Self {
            n,
            mean,
            sd,
            standard_error: sd / (n as f64).sqrt(),
            min,
            max,
        })
    }

    /// How many combined standard errors apart the means of `self` and `other` are.
    pub fn separation(&self, other: &Spread) -> f64 {
        let se = self.standard_error.hypot(other.standard_error);
        if se > 0.0 {
            (self.mean - other.mean).abs() / se
        } else if self.mean == other.mean {
            0.0
        } else {
            f64::INFINITY
        }
    }
}

impl core::fmt::Display for Spread {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "mean {:.4}, sd {:.4}", self.mean, self.sd)?;
        if self.mean != 0.0 {
            write!(f, " ({:.1} %)", 100.0 * self.sd / self.mean.abs())?;
        }
        write!(
            f,
            ", standard error {:.4}, range {:.4}..{:.4} (n = {})",
            self.standard_error, self.min, self.max, self.n
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturbed_robots_are_valid_and_differ_in_one_parameter() {
        let p = RobotParams::default();
        let set = perturbed_params(&p);
        assert_eq!(set[0].1, p);
        for (name, q) in &set[1..] {
            q.validate().unwrap();
            let changed = [
                q.static_friction != p.static_friction,
                q.dynamic_friction != p.dynamic_friction,
                q.bar_mass_kg != p.bar_mass_kg,
            ];
            assert_eq!(changed.iter().filter(|c| **c).count(), 1, "{name}");
            let rel = [
                q.static_friction / p.static_friction,
                q.dynamic_friction / p.dynamic_friction,
                q.bar_mass_kg / p.bar_mass_kg,
            ]
            .iter()
            .map(|r| (r - 1.0).abs())
            .fold(0.0, f64::max);
            assert!((0.0009..=0.0021).contains(&rel), "{name}: {rel}");
        }
    }

    #[test]
    fn one_coulomb_coefficient_gives_nine_valid_distinct_robots() {
        let p = RobotParams {
            static_friction: 0.7,
            dynamic_friction: 0.7,
            ..Default::default()
        };
        let set = perturbed_params(&p);
        for (i, (name, q)) in set.iter().enumerate() {
            q.validate().unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                set[..i].iter().all(|(_, r)| r != q),
                "{name} repeats a member"
            );
        }
        // lowering mu_s takes mu_d along; raising it leaves mu_d alone
        let low = set[1].1;
        assert_eq!(low.static_friction, low.dynamic_friction);
        assert_eq!(set[3].1.dynamic_friction, 0.7);
    }

    #[test]
    fn spread_of_a_sample() {
        let s = Spread::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.mean, 2.5);
        assert!((s.sd - 1.290_994_448_735_805_6).abs() < 1e-15);
        assert!((s.standard_error - s.sd / 2.0).abs() < 1e-15);
        assert_eq!((s.min, s.max, s.n), (1.0, 4.0, 4));
        let t = Spread::of(&[2.5 + 3.0 * s.standard_error; 4]).unwrap();
        assert!((s.separation(&t) - 3.0).abs() < 1e-12);
        assert_eq!(Spread::of(&[]), None);
        assert_eq!(Spread::of(&[1.0, f64::NAN]), None);
        assert_eq!(Spread::of(&[7.0]).unwrap().sd, 0.0);
    }
}
