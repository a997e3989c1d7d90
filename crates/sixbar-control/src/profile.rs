//! Interpolation between two markers: ADAMS `STEP` (cubic, eq. 24 of the paper) and `STEP5`
//! (quintic, continuous acceleration).
//!
//! Both are evaluated with IEEE-754 `+ - * /` only (no `mul_add`, no libm), which are correctly
//! rounded on every target, so the same inputs give the same bits on x86_64 and thumbv7em.

use core::fmt;
use core::str::FromStr;

/// Why a profile could not be evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum StepError {
    /// An argument is NaN or infinite.
    NonFinite,
    /// `x0 >= x1`: the interval is empty or reversed.
    EmptyInterval,
    /// The result overflowed (e.g. `h1 - h0` is beyond `f64::MAX`).
    Overflow,
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "STEP argument is not a finite number",
            Self::EmptyInterval => "STEP needs x0 < x1",
            Self::Overflow => "STEP result overflows",
        })
    }
}

impl core::error::Error for StepError {}

/// Checks the arguments and returns where `x` lies: `Err` for bad input, `Ok(None)` outside
/// `(x0, x1)`, `Ok(Some(u))` with `u = (x - x0) / (x1 - x0)` in `(0, 1)` inside.
fn unit(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> Result<Option<f64>, StepError> {
    if !(x.is_finite() && x0.is_finite() && h0.is_finite() && x1.is_finite() && h1.is_finite()) {
        return Err(StepError::NonFinite);
    }
    if x0 >= x1 {
        return Err(StepError::EmptyInterval);
    }
    if x <= x0 || x >= x1 {
        return Ok(None);
    }
    Ok(Some((x - x0) / (x1 - x0)))
}

fn finite(v: f64) -> Result<f64, StepError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(StepError::Overflow)
    }
}

/// ADAMS `STEP(x, x0, h0, x1, h1)`, eq. (24): `h0` for `x <= x0`, `h1` for `x >= x1`, and in
/// between `h0 + (h1 - h0) u^2 (3 - 2u)` with `u = (x - x0) / (x1 - x0)`.
///
/// Continuous slope, zero at both ends; the peak slope is `1.5 (h1 - h0) / (x1 - x0)` at the
/// midpoint. Rejects non-finite arguments and `x0 >= x1`.
///
/// ```
/// # use sixbar_control::step;
/// assert_eq!(step(3.5, 3.0, 0.0, 4.0, 1.0), Ok(0.5));
/// ```
pub fn step(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> Result<f64, StepError> {
    match unit(x, x0, h0, x1, h1)? {
        None if x <= x0 => Ok(h0),
        None => Ok(h1),
        Some(u) => finite(h0 + (h1 - h0) * (u * u) * (3.0 - 2.0 * u)),
    }
}

/// ADAMS `STEP5(x, x0, h0, x1, h1)`: the quintic `h0 + (h1 - h0) u^3 (10 - 15u + 6u^2)`, whose
/// slope *and* curvature are zero at both ends (continuous acceleration). Peak slope
/// `1.875 (h1 - h0) / (x1 - x0)`. Same argument checks as [`step`].
pub fn step5(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> Result<f64, StepError> {
    match unit(x, x0, h0, x1, h1)? {
        None if x <= x0 => Ok(h0),
        None => Ok(h1),
        Some(u) => finite(h0 + (h1 - h0) * (u * u * u) * (10.0 - 15.0 * u + 6.0 * (u * u))),
    }
}

/// The interpolation used for a bar's change of length within one window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Profile {
    /// Cubic [`step`] (eq. 24), the paper's choice.
    #[default]
    Step,
    /// Quintic [`step5`].
    Step5,
}

impl Profile {
    /// Evaluates the profile, see [`step`] and [`step5`].
    pub fn eval(self, x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> Result<f64, StepError> {
        match self {
            Self::Step => step(x, x0, h0, x1, h1),
            Self::Step5 => step5(x, x0, h0, x1, h1),
        }
    }

    /// Peak slope of the profile in units of `(h1 - h0) / (x1 - x0)`: 1.5 for STEP, 1.875 for
    /// STEP5. The peak bar speed of a stroke `s` over a window `T` is `factor * s / T`.
    pub const fn peak_slope_factor(self) -> f32 {
        match self {
            Self::Step => 1.5,
            Self::Step5 => 1.875,
        }
    }

    /// The name used on the command line (`step`, `step5`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Step => "step",
            Self::Step5 => "step5",
        }
    }
}

impl fmt::Display for Profile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The name of an unknown profile was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UnknownProfile;

impl fmt::Display for UnknownProfile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("unknown profile (expected `step` or `step5`)")
    }
}

impl core::error::Error for UnknownProfile {}

impl FromStr for Profile {
    type Err = UnknownProfile;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("step") {
            Ok(Self::Step)
        } else if s.eq_ignore_ascii_case("step5") {
            Ok(Self::Step5)
        } else {
            Err(UnknownProfile)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn adams_manual_test_vector() {
        // STEP(x, 3, 0, 4, 1) at x = 2, 3, 3.5, 4, 5 (ADAMS/Solver function reference).
        let got = [2.0, 3.0, 3.5, 4.0, 5.0].map(|x| step(x, 3.0, 0.0, 4.0, 1.0));
        assert_eq!(got, [Ok(0.0), Ok(0.0), Ok(0.5), Ok(1.0), Ok(1.0)]);
    }

    #[test]
    fn step_is_the_cubic_of_eq_24() {
        // Between the markers: h0 + (h1 - h0) u^2 (3 - 2u), here u = 0.25 and 0.75.
        assert_eq!(
            step(1.0, 0.0, 10.0, 4.0, 20.0),
            Ok(10.0 + 10.0 * 0.0625 * 2.5)
        );
        assert_eq!(
            step(3.0, 0.0, 10.0, 4.0, 20.0),
            Ok(10.0 + 10.0 * 0.5625 * 1.5)
        );
        // Decreasing heights work the same way.
        assert_eq!(
            step(0.5, 0.0, 0.26, 1.0, 0.18),
            Ok(0.26 + (0.18 - 0.26) * 0.25 * 2.0)
        );
    }

    #[test]
    fn step5_is_the_adams_quintic() {
        assert_eq!(step5(3.5, 3.0, 0.0, 4.0, 1.0), Ok(0.5));
        assert_eq!(step5(2.0, 3.0, 0.0, 4.0, 1.0), Ok(0.0));
        assert_eq!(step5(5.0, 3.0, 0.0, 4.0, 1.0), Ok(1.0));
        // u = 0.25: u^3 (10 - 15u + 6u^2) = 0.015625 * 6.625
        assert_eq!(step5(1.0, 0.0, 0.0, 4.0, 1.0), Ok(0.015625 * 6.625));
    }

    #[test]
    fn bad_arguments_are_errors_not_panics() {
        assert_eq!(step(1.0, 4.0, 0.0, 3.0, 1.0), Err(StepError::EmptyInterval));
        assert_eq!(step(1.0, 3.0, 0.0, 3.0, 1.0), Err(StepError::EmptyInterval));
        assert_eq!(
            step5(1.0, 3.0, 0.0, 3.0, 1.0),
            Err(StepError::EmptyInterval)
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(step(bad, 0.0, 0.0, 1.0, 1.0), Err(StepError::NonFinite));
            assert_eq!(step(0.5, bad, 0.0, 1.0, 1.0), Err(StepError::NonFinite));
            assert_eq!(step(0.5, 0.0, bad, 1.0, 1.0), Err(StepError::NonFinite));
            assert_eq!(step(0.5, 0.0, 0.0, bad, 1.0), Err(StepError::NonFinite));
            assert_eq!(step5(0.5, 0.0, 0.0, 1.0, bad), Err(StepError::NonFinite));
        }
        assert_eq!(
            step(0.5, 0.0, -f64::MAX, 1.0, f64::MAX),
            Err(StepError::Overflow)
        );
    }

    #[test]
    fn profile_names_round_trip() {
        for p in [Profile::Step, Profile::Step5] {
            assert_eq!(p.name().parse::<Profile>(), Ok(p));
        }
        assert_eq!("STEP5".parse::<Profile>(), Ok(Profile::Step5));
        assert_eq!("cubic".parse::<Profile>(), Err(UnknownProfile));
    }

    /// Numerical derivative check of the documented peak slopes.
    #[test]
    fn peak_slopes() {
        for p in [Profile::Step, Profile::Step5] {
            let h = 1e-6;
            let d = (p.eval(0.5 + h, 0.0, 0.0, 1.0, 1.0).unwrap()
                - p.eval(0.5 - h, 0.0, 0.0, 1.0, 1.0).unwrap())
                / (2.0 * h);
            assert!(
                (d - f64::from(p.peak_slope_factor())).abs() < 1e-6,
                "{p}: {d}"
            );
        }
    }

    proptest! {
        #[test]
        fn monotone_and_bounded(
            x0 in -1e3f64..1e3, len in 1e-3f64..1e3, h0 in -1.0f64..1.0, h1 in -1.0f64..1.0,
            a in 0.0f64..1.0, b in 0.0f64..1.0,
        ) {
            let x1 = x0 + len;
            let (lo, hi) = if h0 <= h1 { (h0, h1) } else { (h1, h0) };
            let (xa, xb) = (x0 - len + 3.0 * len * a.min(b), x0 - len + 3.0 * len * a.max(b));
            for p in [Profile::Step, Profile::Step5] {
                let ya = p.eval(xa, x0, h0, x1, h1).unwrap();
                let yb = p.eval(xb, x0, h0, x1, h1).unwrap();
                prop_assert!(lo <= ya && ya <= hi && lo <= yb && yb <= hi);
                // monotone in the direction of h1 - h0 (allowing one rounding step)
                let eps = 4.0 * f64::EPSILON * (1.0 + hi.abs());
                if h1 >= h0 { prop_assert!(yb >= ya - eps) } else { prop_assert!(yb <= ya + eps) }
            }
        }

        #[test]
        fn symmetric_about_the_midpoint(u in 0.0f64..1.0) {
            for p in [Profile::Step, Profile::Step5] {
                let y = p.eval(u, 0.0, 0.0, 1.0, 1.0).unwrap();
                let z = p.eval(1.0 - u, 0.0, 0.0, 1.0, 1.0).unwrap();
                prop_assert!((y + z - 1.0).abs() < 1e-12);
            }
        }
    }
}
