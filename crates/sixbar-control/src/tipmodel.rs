//! What extending a bar (or a pair of bars) does from each resting face: the face-to-action
//! table of the rolling gait, derived from the robot model.
//!
//! # The kinematic model
//! For an action `A` (a set of bars) the bars of `A` go from the retracted to the extended
//! length and back, the others stay retracted. Along that path, in [`PATH_STEPS`] equal steps of
//! the stroke, the shape of the structure is the gravity-free equilibrium of
//! [`crate::shape::solve`] (continuation from the relaxed retracted shape) and its convex hull
//! is `sixbar_model::hull::Hull::of`. The robot is a rigid body of that shape resting on one
//! hull triangle (the *support*), quasi-statically, without slip:
//!
//! 1. after each shape step the support keeps its three nodes if they are still a hull face,
//!    else it becomes the hull face whose outward normal is closest to the current down
//!    direction; the body is placed with that face on the ground and its previous support
//!    nodes where they were (least-squares fit of their ground positions);
//! 2. if the centre of mass (the mean of the 12 nodes: six equal uniform bars) projects outside
//!    the support triangle, the robot tips over the edge it crossed furthest onto the other hull
//!    face of that edge, rotating about the edge (its two nodes stay put); repeated until stable.
//!
//! Recorded per start face and action ([`Outcome`]): the first tip, the support at full
//! extension, the face after the retraction, the number of tips, the displacement of the centre
//! of mass on the ground (in the start pose's body frame, so that the gait can rotate it into
//! the world with the IMU), the stability margin at the end and whether a tie made an edge
//! choice uncertain. The gait chooses among these; it confirms each outcome with its sensors
//! and re-plans from the face it actually finds, since a dynamic robot can roll further than the
//! quasi-static one.
//!
//! Numerics: `f64` with `+ - * / sqrt` only (see [`crate::geom`]): the same table, bit for bit,
//! on the host and on the Cortex-M.

use crate::faces::{FACE_COUNT, FaceError, FaceId, FaceSet, to_matrix};
use crate::geom::{M3, V3, cross, dot, mul_mtv, mul_mv, scale, sub, unit};
use crate::shape::{Shape, ShapeError, centre_of_mass, solve_with};
use sixbar_model::hull::Hull;
use sixbar_model::{BAR_COUNT, PreloadPose, Robot, StringLaw, node_position};

/// Steps of the stroke in the quasi-static path (each way).
pub const PATH_STEPS: usize = 16;
/// Number of actions: the six bars alone, then the 15 pairs.
pub const ACTION_COUNT: usize = 21;

/// The actions as bar bit masks (bit `i`: bar `L_{i+1}`): `L1..L6`, then the pairs
/// `L1+L2, L1+L3, .., L5+L6`.
pub const ACTIONS: [u8; ACTION_COUNT] = {
    let mut a = [0u8; ACTION_COUNT];
    let mut k = 0;
    while k < BAR_COUNT {
        a[k] = 1 << k;
        k += 1;
    }
    let mut i = 0;
    while i < BAR_COUNT {
        let mut j = i + 1;
        while j < BAR_COUNT {
            a[k] = (1 << i) | (1 << j);
            k += 1;
            j += 1;
        }
        i += 1;
    }
    a
};

/// Why the table could not be derived.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelError {
    /// The robot parameters do not give a usable stroke or string rest length.
    BadParameters,
    /// Form finding failed.
    Shape(ShapeError),
    /// The hull of the rest shape is not the 20-face hull of a six-bar tensegrity.
    Faces(FaceError),
}

impl From<ShapeError> for ModelError {
    fn from(e: ShapeError) -> Self {
        Self::Shape(e)
    }
}
impl From<FaceError> for ModelError {
    fn from(e: FaceError) -> Self {
        Self::Faces(e)
    }
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadParameters => {
                f.write_str("robot parameters give no usable stroke or string rest length")
            }
            Self::Shape(ShapeError::BadInput) => {
                f.write_str("form finding: non-finite or non-positive input")
            }
            Self::Shape(ShapeError::NoConvergence) => f.write_str("form finding did not converge"),
            Self::Faces(FaceError::DegenerateHull) => {
                f.write_str("the rest shape has no 20-face convex hull")
            }
            Self::Faces(FaceError::BarNotOnHull { bar }) => {
                write!(f, "bar L{} is not an edge of two hull faces", bar + 1)
            }
        }
    }
}

/// What one action does from one start face, according to the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// Extension step (`1..=PATH_STEPS`) of the first tip; `None` if the extension tips nothing.
    pub first_tip_step: Option<u8>,
    /// Support triangle at full extension (node indices, sorted).
    pub extended_support: [u8; 3],
    /// The rest face (or the rest face of the rhombus) the extended support lies on, if any.
    pub extended_face: Option<FaceId>,
    /// Face after the retraction.
    pub end_face: FaceId,
    /// Edge tips during the whole action.
    pub tips: u8,
    /// Displacement of the centre of mass on the ground, in the body frame of the start pose (m).
    pub displacement_body: V3,
    /// Distance of the final centre-of-mass projection from the nearest edge of the end face (m).
    pub end_margin_m: f64,
    /// Some tip decision was a near tie between two edges.
    pub ambiguous: bool,
}

/// The derived face-to-action table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipTable {
    faces: FaceSet,
    rest: Shape,
    outcome: [[Option<Outcome>; ACTION_COUNT]; FACE_COUNT],
    retracted_m: f64,
    extended_m: f64,
}

/// Rigid placement of the body on the ground: `ground = m body + t` (z up, ground `z = 0`).
#[derive(Clone, Copy, Debug)]
struct Pose {
    m: M3,
    t: V3,
}

impl Pose {
    fn apply(&self, p: V3) -> V3 {
        let r = mul_mv(&self.m, p);
        [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]]
    }
}

/// Node `i` of `x`; `None` for an index that is not a node (node indices come from hull faces,
/// so this never happens, but the compiler cannot know: a checked read keeps panicking bounds
/// checks out of the firmware image).
fn node(x: &Shape, i: usize) -> Option<V3> {
    x.get(i).copied()
}

/// Places `x` with face `face` (outward ordered) on the ground; the nodes of `anchors` go as
/// close as possible (least squares, rotation about the vertical and translation) to their
/// given ground positions; without anchors the centre of mass is put above the origin.
fn place(x: &Shape, face: [usize; 3], anchors: &[(usize, [f64; 2])]) -> Option<Pose> {
    let [a, b, c] = face;
    let (pa, pb, pc) = (node(x, a)?, node(x, b)?, node(x, c)?);
    let n = unit(cross(sub(pb, pa), sub(pc, pa)))?;
    let e3 = scale(n, -1.0);
    let e1 = unit(sub(pb, pa))?;
    let e2 = cross(e3, e1);
    let tz = -dot(e3, pa);
    let xy = |p: V3| [dot(e1, p), dot(e2, p)];
    let (cs, sn, tx, ty) = if anchors.is_empty() {
        let g = xy(centre_of_mass(x));
        (1.0, 0.0, -g[0], -g[1])
    } else {
        let k = anchors.len() as f64;
        let (mut pc, mut qc) = ([0.0; 2], [0.0; 2]);
        for &(i, q) in anchors {
            let p = xy(node(x, i)?);
            pc = [pc[0] + p[0] / k, pc[1] + p[1] / k];
            qc = [qc[0] + q[0] / k, qc[1] + q[1] / k];
        }
        let (mut cc, mut ss) = (0.0, 0.0);
        for &(i, q) in anchors {
            let p = xy(node(x, i)?);
            let (dp, dq) = ([p[0] - pc[0], p[1] - pc[1]], [q[0] - qc[0], q[1] - qc[1]]);
            cc += dp[0] * dq[0] + dp[1] * dq[1];
            ss += dp[0] * dq[1] - dp[1] * dq[0];
        }
        let h = libm::sqrt(cc * cc + ss * ss);
        let (cs, sn) = if h > 1e-18 {
            (cc / h, ss / h)
        } else {
            (1.0, 0.0)
        };
        (
            cs,
            sn,
            qc[0] - (cs * pc[0] - sn * pc[1]),
            qc[1] - (sn * pc[0] + cs * pc[1]),
        )
    };
    let m: M3 = [
        [
            cs * e1[0] - sn * e2[0],
            cs * e1[1] - sn * e2[1],
            cs * e1[2] - sn * e2[2],
        ],
        [
            sn * e1[0] + cs * e2[0],
            sn * e1[1] + cs * e2[1],
            sn * e1[2] + cs * e2[2],
        ],
        e3,
    ];
    Some(Pose { m, t: [tx, ty, tz] })
}

/// Signed distances (m, positive inside) of the ground projection of `g` from the edges of the
/// support triangle opposite each of its nodes.
fn edge_distances(pose: &Pose, x: &Shape, face: [usize; 3], g: V3) -> Option<[f64; 3]> {
    let [i0, i1, i2] = face;
    let p = [
        pose.apply(node(x, i0)?),
        pose.apply(node(x, i1)?),
        pose.apply(node(x, i2)?),
    ];
    let q = pose.apply(g);
    let mut d = [0.0; 3];
    for k in 0..3 {
        let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
        let e = [c[0] - b[0], c[1] - b[1]];
        let len = libm::sqrt(e[0] * e[0] + e[1] * e[1]);
        if len.is_nan() || len <= 1e-12 {
            return None;
        }
        let side = |r: V3| (e[0] * (r[1] - b[1]) - e[1] * (r[0] - b[0])) / len;
        let s = side(a);
        d[k] = if s >= 0.0 { side(q) } else { -side(q) };
    }
    Some(d)
}

/// The hull of a deformed shape `x` (nodes may have been pulled inside it: `Hull::of_any`).
/// A symmetric shape can also have four exactly coplanar hull points (the rhombus of a bar
/// extended past the fold is planar), which the hull refuses; then the hull of a copy moved by
/// a fixed pattern of 0.1 um is used ("simulation of simplicity"): it splits the quadrilateral
/// into two triangles in a deterministic way.
fn hull_of(x: &Shape) -> Option<Hull> {
    const JITTER: [[i8; 3]; 12] = [
        [3, -1, 4],
        [-1, 5, -9],
        [2, 6, -5],
        [-3, 5, 8],
        [-9, 7, 9],
        [3, -2, 3],
        [8, -4, 6],
        [-2, 6, 4],
        [-3, 3, -8],
        [3, 2, 7],
        [-9, 5, 0],
        [2, -8, 8],
    ];
    Hull::of_any(&to_matrix(x)).or_else(|| {
        let mut y = *x;
        for (p, j) in y.iter_mut().zip(JITTER.iter()) {
            for c in 0..3 {
                p[c] += 1e-8 * f64::from(j[c]);
            }
        }
        Hull::of_any(&to_matrix(&y))
    })
}

fn hull_face(h: &Hull, nodes: [usize; 3]) -> Option<[usize; 3]> {
    h.find(nodes).map(|f| f.0)
}

fn sorted3(n: [usize; 3]) -> [usize; 3] {
    let mut s = n;
    s.sort_unstable();
    s
}

/// One quasi-static run of an action from a start face (module docs).
fn simulate(
    faces: &FaceSet,
    xs: &[Shape; PATH_STEPS + 1],
    hs: &[Hull; PATH_STEPS + 1],
    start: FaceId,
) -> Option<Outcome> {
    let [rest, ..] = xs;
    let mut sup = faces.nodes(start);
    let mut pose = place(rest, sup, &[])?;
    let m0 = pose.m;
    let com0 = pose.apply(centre_of_mass(rest));
    let mut first_tip_step = None;
    let mut tips = 0u8;
    let mut ambiguous = false;
    let mut extended_support = [0u8; 3];
    let mut prev = 0usize;
    let order = (0..=PATH_STEPS).chain((0..PATH_STEPS).rev());
    for (n, k) in order.enumerate() {
        let (Some(x), Some(hull)) = (xs.get(k), hs.get(k)) else {
            return None;
        };
        if n > 0 {
            let old = xs.get(prev)?;
            let before = sup;
            let mut anchors = [(0usize, [0.0; 2]); 3];
            for (slot, &i) in anchors.iter_mut().zip(&sup) {
                let g = pose.apply(node(old, i)?);
                *slot = (i, [g[0], g[1]]);
            }
            sup = match hull_face(hull, sup) {
                Some(f) => f,
                None => {
                    let down = scale(pose.m[2], -1.0);
                    let mut best: Option<([usize; 3], f64)> = None;
                    for f in hull.faces() {
                        let [a, b, c] = f.0;
                        let (pa, pb, pc) = (node(x, a)?, node(x, b)?, node(x, c)?);
                        let nn = unit(cross(sub(pb, pa), sub(pc, pa)))?;
                        let s = dot(nn, down);
                        if best.is_none_or(|(_, bs)| s > bs) {
                            best = Some((f.0, s));
                        }
                    }
                    best?.0
                }
            };
            // a re-triangulated support rocks about the nodes it shares with the old one
            let mut kept = [(0usize, [0.0; 2]); 3];
            let mut nk = 0;
            for a in anchors {
                if sup.contains(&a.0) {
                    kept[nk] = a;
                    nk += 1;
                }
            }
            pose = if sup == before || nk < 2 {
                place(x, sup, &anchors)?
            } else {
                place(x, sup, &kept[..nk])?
            };
        }
        prev = k;
        let g = centre_of_mass(x);
        // tip until stable
        let mut guard = 0;
        loop {
            let d = edge_distances(&pose, x, sup, g)?;
            let (mut worst, mut second) = (0usize, f64::INFINITY);
            for j in 1..3 {
                if d[j] < d[worst] {
                    worst = j;
                }
            }
            for (j, &dj) in d.iter().enumerate() {
                if j != worst && dj < second {
                    second = dj;
                }
            }
            if d[worst] >= 0.0 {
                break;
            }
            if second < 0.0 && (second - d[worst]) < 0.3 * (-d[worst]) {
                ambiguous = true;
            }
            guard += 1;
            if guard > 8 {
                return None;
            }
            let (p, q) = (sup[(worst + 1) % 3], sup[(worst + 2) % 3]);
            let next = hull
                .faces()
                .iter()
                .find(|f| f.contains(p) && f.contains(q) && sorted3(f.0) != sorted3(sup))?;
            let (gp, gq) = (pose.apply(node(x, p)?), pose.apply(node(x, q)?));
            let anchors = [(p, [gp[0], gp[1]]), (q, [gq[0], gq[1]])];
            sup = next.0;
            pose = place(x, sup, &anchors)?;
            tips = tips.saturating_add(1);
            if first_tip_step.is_none() && n <= PATH_STEPS {
                first_tip_step = Some(k as u8);
            }
        }
        if n == PATH_STEPS {
            extended_support = sorted3(sup).map(|i| i as u8);
        }
    }
    let end_face = faces.find(sup)?;
    let com1 = pose.apply(centre_of_mass(rest));
    let disp = [com1[0] - com0[0], com1[1] - com0[1], 0.0];
    let d = edge_distances(&pose, rest, sup, centre_of_mass(rest))?;
    let ext = extended_support.map(usize::from);
    let extended_face = faces.find(ext).or_else(|| {
        let bits = ext.iter().fold(0u16, |b, &i| b | (1 << i));
        (0..FACE_COUNT as FaceId)
            .find(|&f| faces.bar(f).is_some() && bits & !faces.region_bits(f) == 0)
    });
    Some(Outcome {
        first_tip_step,
        extended_support,
        extended_face,
        end_face,
        tips,
        displacement_body: mul_mtv(&m0, disp),
        end_margin_m: d[0].min(d[1]).min(d[2]),
        ambiguous,
    })
}

/// The strings a [`TipTable`] is derived for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strings {
    /// Constitutive law (tension-only cables go slack in the form finding too).
    pub law: StringLaw,
    /// Rest length of every string (m).
    pub rest_length_m: f64,
}

impl Strings {
    /// The strings of `robot` under `law`, with the preload in `pose` (as the plant's
    /// `PlantConfig::preload_pose`).
    pub fn of(robot: &Robot, law: StringLaw, pose: PreloadPose) -> Self {
        Self {
            law,
            rest_length_m: robot.params().string_rest_length_for_m(pose),
        }
    }
}

impl TipTable {
    /// Derives the table for `robot`: its Table 2 pose relaxed at the retracted length, its
    /// hull faces, and every action from every face (module docs). Bar lengths are the
    /// robot's retracted and extended lengths.
    pub fn derive(robot: &Robot) -> Result<Self, ModelError> {
        let p = robot.params();
        Self::derive_with(robot, p.bar_length_m, p.bar_max_length_m)
    }

    /// As [`derive`](Self::derive) with the actions running between `retracted_m` (all bars at
    /// rest) and `extended_m`.
    pub fn derive_with(
        robot: &Robot,
        retracted_m: f64,
        extended_m: f64,
    ) -> Result<Self, ModelError> {
        let strings = Strings {
            law: StringLaw::Bidirectional,
            rest_length_m: robot.params().string_rest_length_m(),
        };
        Self::derive_for(robot, strings, retracted_m, extended_m)
    }

    /// As [`derive_with`](Self::derive_with) for strings of another law or rest length, e.g.
    /// tension-only cables prestressed in the self-stressed form (`Strings::of`), as the
    /// plant builds them.
    pub fn derive_for(
        robot: &Robot,
        strings: Strings,
        retracted_m: f64,
        extended_m: f64,
    ) -> Result<Self, ModelError> {
        let (l0, law) = (strings.rest_length_m, strings.law);
        let fine = |v: f64| v.is_finite() && v > 0.0;
        if !(fine(l0) && fine(retracted_m) && fine(extended_m) && extended_m > retracted_m) {
            return Err(ModelError::BadParameters);
        }
        let mut rest: Shape = core::array::from_fn(|i| {
            let c = node_position(robot.nodes(), i);
            [c.x, c.y, c.z]
        });
        // continuation from the Table 2 lengths to the rest length
        let table2 = robot.params().bar_length_m;
        for k in 1..=8 {
            let l = table2 + (retracted_m - table2) * (k as f64 / 8.0);
            solve_with(&mut rest, &[l; BAR_COUNT], l0, law)?;
        }
        let faces = FaceSet::from_shape(&rest)?;
        let mut outcome = [[None; ACTION_COUNT]; FACE_COUNT];
        let mut xs = [rest; PATH_STEPS + 1];
        let rest_hull =
            Hull::of(&to_matrix(&rest)).ok_or(ModelError::Faces(FaceError::DegenerateHull))?;
        let mut hs = [rest_hull; PATH_STEPS + 1];
        for (a, &mask) in ACTIONS.iter().enumerate() {
            let mut ok = true;
            for k in 1..=PATH_STEPS {
                let u = k as f64 / PATH_STEPS as f64;
                let lens: [f64; BAR_COUNT] = core::array::from_fn(|b| {
                    if mask & (1 << b) != 0 {
                        retracted_m + (extended_m - retracted_m) * u
                    } else {
                        retracted_m
                    }
                });
                xs[k] = xs[k - 1];
                if solve_with(&mut xs[k], &lens, l0, law).is_err() {
                    ok = false;
                    break;
                }
                match hull_of(&xs[k]) {
                    Some(h) => hs[k] = h,
                    None => {
                        ok = false;
                        break;
                    }
                }
            }
            if !ok {
                continue;
            }
            for (f, row) in outcome.iter_mut().enumerate() {
                row[a] = simulate(&faces, &xs, &hs, f as FaceId);
            }
        }
        Ok(Self {
            faces,
            rest,
            outcome,
            retracted_m,
            extended_m,
        })
    }

    /// The faces.
    pub fn faces(&self) -> &FaceSet {
        &self.faces
    }

    /// The relaxed retracted shape (body frame, m).
    pub fn rest_shape(&self) -> &Shape {
        &self.rest
    }

    /// Lengths the actions run between (m).
    pub fn lengths_m(&self) -> (f64, f64) {
        (self.retracted_m, self.extended_m)
    }

    /// What action `action` (index into [`ACTIONS`]) does from `face`; `None` where the model
    /// has no answer (form finding or the hull failed along the path).
    pub fn outcome(&self, face: FaceId, action: usize) -> Option<&Outcome> {
        self.outcome.get(usize::from(face))?.get(action)?.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use crate::geom::dot;
    use std::println;

    #[test]
    fn actions_are_the_singles_then_the_pairs() {
        assert_eq!(&ACTIONS[..6], &[1, 2, 4, 8, 16, 32]);
        assert_eq!(ACTIONS[6], 0b11);
        assert_eq!(ACTIONS[20], 0b110000);
        for (k, a) in ACTIONS.iter().enumerate() {
            assert_eq!(a.count_ones(), if k < 6 { 1 } else { 2 });
            assert!(!ACTIONS[..k].contains(a));
        }
    }

    fn paper() -> &'static TipTable {
        static T: std::sync::OnceLock<TipTable> = std::sync::OnceLock::new();
        T.get_or_init(|| TipTable::derive(&Robot::paper()).unwrap())
    }

    fn moves(t: &TipTable, f: FaceId) -> impl Iterator<Item = (usize, &Outcome)> {
        (0..ACTION_COUNT).filter_map(move |a| {
            let o = t.outcome(f, a)?;
            (!t.faces().same_rhombus(o.end_face, f)).then_some((a, o))
        })
    }

    #[test]
    fn every_face_has_a_rolling_action_and_every_roll_reaches_a_neighbour() {
        let t = paper();
        let fs = t.faces();
        for f in 0..FACE_COUNT as FaceId {
            let mut big = 0;
            for (a, o) in moves(t, f) {
                let shared = (fs.region_bits(f) & fs.region_bits(o.end_face)).count_ones();
                let d = crate::geom::norm(o.displacement_body);
                // a closed face rolls across one of its edges onto a rhombus; a rhombus rolls
                // over a wing vertex onto the next rhombus
                match fs.bar(f) {
                    None => {
                        assert_eq!((shared, fs.bar(o.end_face).is_some()), (2, true), "{f} {a}")
                    }
                    Some(_) => assert_eq!(shared, 1, "{f} {a}"),
                }
                assert!(o.tips >= 1 && o.first_tip_step.is_some());
                assert!(d > 0.05 && d < 0.25, "{f} {a}: {d}");
                // the displacement lies in the ground plane of the start face
                assert!(dot(o.displacement_body, fs.normal(f)).abs() < 0.05 * d);
                big += 1;
            }
            assert!(big >= 3, "face {f}: {big} rolling actions");
        }
    }

    #[test]
    fn a_closed_face_rolls_with_three_single_bars_across_its_three_edges() {
        let t = paper();
        let fs = t.faces();
        for f in (0..FACE_COUNT as FaceId).filter(|&f| fs.bar(f).is_none()) {
            let mut ends = [0u16; 3];
            let mut n = 0;
            for (a, o) in moves(t, f).filter(|(a, _)| *a < BAR_COUNT) {
                if n < 3 {
                    ends[n] = fs.region_bits(o.end_face);
                }
                n += 1;
                // the bar pushes the face's node at one of its ends: the robot tips away from it
                let (s, e) = sixbar_model::BARS[a];
                assert!(fs.nodes(f).contains(&s) || fs.nodes(f).contains(&e));
            }
            assert_eq!(n, 3, "face {f}");
            assert!(ends[0] != ends[1] && ends[1] != ends[2] && ends[0] != ends[2]);
        }
    }

    #[test]
    fn derivation_is_deterministic_and_refuses_bad_lengths() {
        let a = TipTable::derive(&Robot::paper()).unwrap();
        assert_eq!(&a, paper());
        let r = Robot::paper();
        assert_eq!(
            TipTable::derive_with(&r, 0.2, 0.18),
            Err(ModelError::BadParameters)
        );
        assert_eq!(
            TipTable::derive_with(&r, f64::NAN, 0.26),
            Err(ModelError::BadParameters)
        );
        assert_eq!(a.lengths_m(), (0.18, 0.26));
    }

    #[test]
    fn a_taut_structure_does_not_tip() {
        // resting above the fold (0.217 m, every string taut, as a cable robot must to keep its
        // shape) the remaining stroke tips nothing; at 0.18 m the paper's robot rolls
        let taut = TipTable::derive_with(&Robot::paper(), 0.225, 0.26).unwrap();
        let n = |t: &TipTable| {
            (0..FACE_COUNT as FaceId)
                .map(|f| moves(t, f).count())
                .sum::<usize>()
        };
        assert_eq!(n(&taut), 0);
        assert!(n(paper()) > 100);
    }

    #[test]
    #[ignore = "prints the table; run with -- --ignored --nocapture"]
    fn print_table() {
        let t = paper();
        let fs = t.faces();
        for f in 0..20u8 {
            let n = fs.nodes(f);
            println!(
                "face {f} n{},n{},n{} bar {:?}",
                n[0] + 1,
                n[1] + 1,
                n[2] + 1,
                fs.bar(f).map(|b| b + 1)
            );
            for (a, mask) in ACTIONS.iter().enumerate() {
                if let Some(o) = t.outcome(f, a) {
                    let e = fs.nodes(o.end_face);
                    println!(
                        "   {:#08b} tip@{:?} ext{:?} end n{},n{},n{} tips {} d={:.3},{:.3},{:.3} |d|={:.3} margin {:.4} amb {}",
                        mask,
                        o.first_tip_step,
                        o.extended_support.map(|i| i + 1),
                        e[0] + 1,
                        e[1] + 1,
                        e[2] + 1,
                        o.tips,
                        o.displacement_body[0],
                        o.displacement_body[1],
                        o.displacement_body[2],
                        crate::geom::norm(o.displacement_body),
                        o.end_margin_m,
                        o.ambiguous
                    );
                } else {
                    println!("   {mask:#08b} none");
                }
            }
        }
    }
}
