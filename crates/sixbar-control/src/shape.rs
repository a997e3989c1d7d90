//! The shape of the structure for given bar lengths: gravity-free form finding.
//!
//! The nodes `x` (12 x 3, body frame) minimise the elastic energy of the 24 strings of the
//! corrected network (`sixbar_model::CORRECTED_STRINGS`), all of the same stiffness and rest
//! length `L0` (Table 3: rest length = initial length - preload / stiffness),
//!
//! `E(x) = 1/2 sum_s (|x_i - x_j| - L0)^2 + W/2 sum_b (|x_a - x_b| - l_b)^2`,
//!
//! where the bars (`sixbar_model::BARS`) are held at their commanded lengths `l_b` by a penalty
//! `W` (1e6 times the string stiffness: bar-length errors of nanometres). With bidirectional
//! strings (the paper's ADAMS springs) and the paper's parameters the retracted structure is
//! statically determinate (30 members, 30 internal degrees of freedom) and `E = 0` is reached:
//! every string at its rest length. Past a fold of that family (e.g. all bars above
//! `L0 sqrt(8/3)` = 0.217 m) the strings must stretch and the minimiser is the prestressed
//! tensegrity equilibrium.
//!
//! Solved by Newton's method with Levenberg-Marquardt damping (the Hessian includes the
//! geometric stiffness `r/l (I - e e^T)` of stretched strings; a step is accepted only if it
//! lowers `E`), dense 36 x 36 Cholesky. Only `+ - * / sqrt`: bit-identical on every target.

use crate::geom::{V3, dot, norm, scale, sub};
use sixbar_model::{BAR_COUNT, BARS, CORRECTED_STRINGS, NODE_COUNT, STRING_COUNT, StringLaw};

/// Node positions (metres), `n1..n12`.
pub type Shape = [V3; NODE_COUNT];

const N: usize = 3 * NODE_COUNT;
const MEMBERS: usize = STRING_COUNT + BAR_COUNT;
/// Bar penalty relative to the string stiffness.
const BAR_WEIGHT: f64 = 1.0e6;

/// Why no shape was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeError {
    /// An input (length, node coordinate) is not finite or not positive.
    BadInput,
    /// Newton's method did not converge within its iteration limit.
    NoConvergence,
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeReport {
    /// Newton iterations used.
    pub iterations: u32,
    /// Largest `|length - commanded|` of a bar (m).
    pub bar_error_m: f64,
    /// Largest string stretch `length - L0` (m, negative when all strings are shorter).
    pub max_stretch_m: f64,
}

/// Nodes of member `m` (the strings, then the bars). The `%` state what the tables guarantee,
/// so that indexing a shape with the result needs no bounds check (no panicking path in the
/// firmware image).
fn member(m: usize) -> (usize, usize) {
    let (i, j) = if m < STRING_COUNT {
        CORRECTED_STRINGS[m]
    } else {
        BARS[(m - STRING_COUNT) % BAR_COUNT]
    };
    (i % NODE_COUNT, j % NODE_COUNT)
}

/// Weight of member `m` at stretch `r`: strings 1 (0 when a slack cable), bars the penalty.
fn weight(m: usize, r: f64, law: StringLaw) -> f64 {
    if m >= STRING_COUNT {
        BAR_WEIGHT
    } else if law == StringLaw::TensionOnly && r < 0.0 {
        0.0
    } else {
        1.0
    }
}

fn energy(x: &Shape, rest: &[f64; MEMBERS], law: StringLaw) -> f64 {
    let mut e = 0.0;
    for (m, &l0) in rest.iter().enumerate() {
        let (i, j) = member(m);
        let r = norm(sub(x[i], x[j])) - l0;
        e += 0.5 * weight(m, r, law) * r * r;
    }
    e
}

/// In-place Cholesky solve of `a y = b` (`a` symmetric positive definite, only its lower
/// triangle is used and overwritten). Returns `false` if `a` is not positive definite.
#[allow(clippy::needless_range_loop)] // textbook index form of the factorisation
fn cholesky_solve(a: &mut [[f64; N]; N], b: &mut [f64; N]) -> bool {
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if !(d.is_finite() && d > 0.0) {
            return false;
        }
        let d = libm::sqrt(d);
        a[j][j] = d;
        for i in (j + 1)..N {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    for i in 0..N {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    for i in (0..N).rev() {
        let mut s = b[i];
        for k in (i + 1)..N {
            s -= a[k][i] * b[k];
        }
        b[i] = s / a[i][i];
    }
    true
}

/// Moves `x` to the equilibrium shape for bar lengths `bar_length_m` and string rest length
/// `string_rest_m`, starting from `x` (continuation: pass the previous shape). On error `x` is
/// left at the best iterate found.
pub fn solve(
    x: &mut Shape,
    bar_length_m: &[f64; BAR_COUNT],
    string_rest_m: f64,
) -> Result<ShapeReport, ShapeError> {
    solve_with(x, bar_length_m, string_rest_m, StringLaw::Bidirectional)
}

/// As [`solve`], with the strings following `law`: tension-only cables shorter than their rest
/// length carry nothing (their energy term is `1/2 max(0, L - L0)^2`).
pub fn solve_with(
    x: &mut Shape,
    bar_length_m: &[f64; BAR_COUNT],
    string_rest_m: f64,
    law: StringLaw,
) -> Result<ShapeReport, ShapeError> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !ok(string_rest_m) || !bar_length_m.iter().all(|&l| ok(l)) {
        return Err(ShapeError::BadInput);
    }
    if !x.iter().flatten().all(|c| c.is_finite()) {
        return Err(ShapeError::BadInput);
    }
    let mut rest = [string_rest_m; MEMBERS];
    rest[STRING_COUNT..].copy_from_slice(bar_length_m);
    let mut e = energy(x, &rest, law);
    let mut lambda = 1e-9;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < 200 {
        iterations += 1;
        // gradient and Hessian
        let mut g = [0.0; N];
        let mut h = [[0.0; N]; N];
        for (m, &l0) in rest.iter().enumerate() {
            let (i, j) = member(m);
            let d = sub(x[i], x[j]);
            let l = norm(d);
            if l.is_nan() || l <= 1e-12 {
                return Err(ShapeError::NoConvergence);
            }
            let u = scale(d, 1.0 / l);
            let r = l - l0;
            let w = weight(m, r, law);
            // geometric stiffness only of stretched strings (positive, stabilising); for the
            // bars (held by the penalty) and compressed strings it is dropped (Gauss-Newton), which
            // keeps the matrix positive semi-definite; both terms vanish at a zero-energy shape
            let geo = if m < STRING_COUNT && r > 0.0 {
                r / l
            } else {
                0.0
            };
            for a in 0..3 {
                g[3 * i + a] += w * r * u[a];
                g[3 * j + a] -= w * r * u[a];
                for b in 0..3 {
                    let id = if a == b { 1.0 } else { 0.0 };
                    let k = w * (u[a] * u[b] + geo * (id - u[a] * u[b]));
                    h[3 * i + a][3 * i + b] += k;
                    h[3 * j + a][3 * j + b] += k;
                    h[3 * i + a][3 * j + b] -= k;
                    h[3 * j + a][3 * i + b] -= k;
                }
            }
        }
        let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if gmax < 1e-10 {
            converged = true;
            break;
        }
        // damped Newton step, retried with more damping until the energy decreases
        let mut accepted = false;
        for _ in 0..40 {
            let mut a = h;
            let mut b = g.map(|v| -v);
            for (k, row) in a.iter_mut().enumerate() {
                row[k] += lambda * (1.0 + h[k][k].abs());
            }
            if cholesky_solve(&mut a, &mut b) {
                let mut trial = *x;
                for (n, p) in trial.iter_mut().enumerate() {
                    for c in 0..3 {
                        p[c] += b[3 * n + c];
                    }
                }
                let et = energy(&trial, &rest, law);
                if et.is_finite() && et <= e {
                    let step = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    *x = trial;
                    e = et;
                    lambda = (lambda * 0.1).max(1e-12);
                    accepted = true;
                    if step < 1e-13 {
                        converged = true;
                    }
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !accepted || converged {
            // no descent step exists at machine precision: a minimum
            converged = true;
            break;
        }
    }
    let mut bar_error_m = 0.0f64;
    let mut max_stretch_m = f64::NEG_INFINITY;
    for (m, &l0) in rest.iter().enumerate() {
        let (i, j) = member(m);
        let r = norm(sub(x[i], x[j])) - l0;
        if m < STRING_COUNT {
            max_stretch_m = max_stretch_m.max(r);
        } else {
            bar_error_m = bar_error_m.max(r.abs());
        }
    }
    if !converged || bar_error_m.is_nan() || bar_error_m >= 1e-6 {
        return Err(ShapeError::NoConvergence);
    }
    Ok(ShapeReport {
        iterations,
        bar_error_m,
        max_stretch_m,
    })
}

/// Centre of mass of six equal uniform bars: the mean of the 12 nodes.
pub fn centre_of_mass(x: &Shape) -> V3 {
    let mut c = [0.0; 3];
    for p in x {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    scale(c, 1.0 / NODE_COUNT as f64)
}

/// Distance between the midpoints of the two bars of plane `p` (0: L1-L2, 1: L3-L4, 2: L5-L6).
pub fn pair_spacing_m(x: &Shape, p: usize) -> f64 {
    let m = |b: usize| scale(crate::geom::add(x[2 * b], x[2 * b + 1]), 0.5);
    let d = sub(m(2 * p + 1), m(2 * p));
    libm::sqrt(dot(d, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixbar_model::Robot;

    fn table2() -> Shape {
        let r = Robot::paper();
        core::array::from_fn(|i| {
            let c = r.nodes().column(i);
            [c[0], c[1], c[2]]
        })
    }

    #[test]
    fn retracted_paper_robot_relaxes_to_a_zero_energy_shape() {
        let p = *Robot::paper().params();
        let mut x = table2();
        let rep = solve(&mut x, &[0.18; 6], p.string_rest_length_m()).unwrap();
        // every string at its rest length, bars at 180 mm
        assert!(rep.bar_error_m < 1e-9, "{rep:?}");
        for &(i, j) in &CORRECTED_STRINGS {
            let l = norm(sub(x[i], x[j]));
            assert!((l - p.string_rest_length_m()).abs() < 1e-7, "{l}");
        }
        // the symmetric family d^2 - l d + l^2 = 2 L0^2 (module docs): d = 195.0 mm
        let l0 = p.string_rest_length_m();
        let d = (0.18 + libm::sqrt(8.0 * l0 * l0 - 3.0 * 0.18 * 0.18)) / 2.0;
        for plane in 0..3 {
            assert!((pair_spacing_m(&x, plane) - d).abs() < 1e-7);
        }
        let c = centre_of_mass(&x);
        assert!(norm(c) < 1e-9);
    }

    #[test]
    fn all_bars_past_the_fold_stretch_the_strings_into_the_tensegrity_equilibrium() {
        let p = *Robot::paper().params();
        let l0 = p.string_rest_length_m();
        let mut x = table2();
        solve(&mut x, &[0.18; 6], l0).unwrap();
        // continuation up to 240 mm
        let mut l = 0.18;
        while l < 0.24 {
            l += 0.005;
            solve(&mut x, &[l; 6], l0).unwrap();
        }
        let rep = solve(&mut x, &[0.24; 6], l0).unwrap();
        // symmetric self-equilibrium: d = l / 2, string length l sqrt(3/8)
        assert!(rep.max_stretch_m > 0.0);
        for plane in 0..3 {
            assert!((pair_spacing_m(&x, plane) - 0.12).abs() < 1e-6);
        }
        let s = norm(sub(x[CORRECTED_STRINGS[0].0], x[CORRECTED_STRINGS[0].1]));
        assert!((s - 0.24 * libm::sqrt(3.0 / 8.0)).abs() < 1e-6, "{s}");
    }

    #[test]
    fn bad_inputs_are_refused() {
        let mut x = table2();
        assert_eq!(
            solve(&mut x, &[0.18; 6], f64::NAN),
            Err(ShapeError::BadInput)
        );
        assert_eq!(solve(&mut x, &[0.0; 6], 0.13), Err(ShapeError::BadInput));
        x[3][1] = f64::INFINITY;
        assert_eq!(solve(&mut x, &[0.18; 6], 0.13), Err(ShapeError::BadInput));
    }
}
