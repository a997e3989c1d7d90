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
use sixbar_model::{BAR_COUNT, NODE_COUNT, PreloadPose, Robot, StringLaw, node_position};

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

/// Why a stored table was refused ([`TipTable::validate`], [`FaceSet::validate`]): which
/// invariant of a derived table it breaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableError {
    /// The action lengths are not finite and positive with `retracted < extended`.
    Lengths,
    /// A node of the rest shape is not finite.
    RestShape {
        /// The node (0-based).
        node: u8,
    },
    /// A face names a node out of range or twice, or the same three nodes as an earlier face.
    FaceNodes {
        /// The face.
        face: FaceId,
    },
    /// A face's normal is not a finite unit vector, not the outward normal of its nodes in the
    /// rest shape, or the rest shape is not on its inner side (not a hull face).
    FaceNormal {
        /// The face.
        face: FaceId,
    },
    /// A face's bar and partner do not make it one of the two faces of that bar's rhombus.
    Rhombus {
        /// The face.
        face: FaceId,
    },
    /// An outcome names a face or node out of range, an extended face that does not hold the
    /// extended support, a first tip past the path or without a tip, or is not finite.
    Outcome {
        /// The start face.
        face: FaceId,
        /// The action (index into [`ACTIONS`]).
        action: u8,
    },
}

impl core::fmt::Display for TableError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Lengths => {
                f.write_str("tip table: action lengths not finite, positive, increasing")
            }
            Self::RestShape { node } => {
                write!(f, "tip table: rest shape node {node} not finite")
            }
            Self::FaceNodes { face } => {
                write!(f, "tip table: face {face} has bad or repeated nodes")
            }
            Self::FaceNormal { face } => {
                write!(
                    f,
                    "tip table: face {face} is not an outward hull face of the rest shape"
                )
            }
            Self::Rhombus { face } => {
                write!(
                    f,
                    "tip table: face {face} has an inconsistent bar or partner"
                )
            }
            Self::Outcome { face, action } => {
                write!(
                    f,
                    "tip table: outcome of action {action} from face {face} is inconsistent"
                )
            }
        }
    }
}

/// Why an encoded table was refused ([`TipTable::from_postcard`]).
#[cfg(feature = "postcard")]
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Not a postcard encoding of a table: truncated, a bad variant tag or boolean, ...
    Encoding(postcard::Error),
    /// Bytes left after the table (how many).
    TrailingBytes(usize),
    /// Well-formed, but not a consistent table.
    Invalid(TableError),
}

#[cfg(feature = "postcard")]
impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Encoding(e) => write!(f, "tip table encoding: {e}"),
            Self::TrailingBytes(n) => write!(f, "tip table encoding: {n} bytes after the table"),
            Self::Invalid(e) => e.fmt(f),
        }
    }
}

/// What one action does from one start face, according to the model.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Outcome {
    /// Extension step (`1..=PATH_STEPS`; `0` if the start face itself is not stable) of the
    /// first tip; `None` if the extension tips nothing.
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
///
/// Derived with [`derive`](Self::derive) (and its variants), or, with the `serde` feature,
/// serialized once and read back (e.g. derived at build time and kept in flash, as the
/// Cortex-M firmware does: `firmware-sim/cortex-m/build.rs`): deserializing checks the table
/// with [`validate`](Self::validate), so a stored table carries the invariants of a derived
/// one. `from_postcard` and `from_postcard_into` (feature `postcard`) decode and validate
/// with a precise error.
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

    /// Checks that a table that was stored and read back (rather than derived) has the
    /// invariants of a derived one, so that the gait can trust it: finite, positive lengths
    /// with `retracted < extended`; a finite rest shape; a consistent face set
    /// ([`FaceSet::validate`]) whose faces are outward hull faces of the rest shape (each
    /// normal within 1e-9 of its nodes' outward normal, every node at most 1 nm outside its
    /// plane); and outcomes that name faces `< FACE_COUNT` and sorted, distinct support nodes
    /// `< NODE_COUNT`, an extended face whose rhombus holds the extended support, a first tip
    /// within the path (and then at least one tip), and finite numbers. A derived table always
    /// passes. It cannot tell a wrong but consistent table from the right one: that is what
    /// comparing with [`derive`](Self::derive) is for.
    pub fn validate(&self) -> Result<(), TableError> {
        /// Tolerances of the hull checks (unit normals, m).
        const NORMAL_TOL: f64 = 1e-9;
        const PLANE_TOL_M: f64 = 1e-9;
        let (r, e) = (self.retracted_m, self.extended_m);
        if !(r.is_finite() && e.is_finite() && r > 0.0 && e > r) {
            return Err(TableError::Lengths);
        }
        if let Some(node) = self
            .rest
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return Err(TableError::RestShape { node: node as u8 });
        }
        self.faces.validate()?;
        for face in 0..FACE_COUNT as FaceId {
            let [a, b, c] = self.faces.nodes(face);
            let n = self.faces.normal(face);
            let (Some(pa), Some(pb), Some(pc)) = (
                node(&self.rest, a),
                node(&self.rest, b),
                node(&self.rest, c),
            ) else {
                return Err(TableError::FaceNodes { face });
            };
            let outward = unit(cross(sub(pb, pa), sub(pc, pa)))
                .is_some_and(|m| dot(m, n) >= 1.0 - NORMAL_TOL);
            let supporting = self.rest.iter().all(|&p| dot(n, sub(p, pa)) <= PLANE_TOL_M);
            if !(outward && supporting) {
                return Err(TableError::FaceNormal { face });
            }
        }
        for (f, row) in self.outcome.iter().enumerate() {
            for (a, o) in row.iter().enumerate() {
                if o.as_ref().is_some_and(|o| !self.consistent(o)) {
                    return Err(TableError::Outcome {
                        face: f as FaceId,
                        action: a as u8,
                    });
                }
            }
        }
        Ok(())
    }

    /// [`validate`](Self::validate)'s checks of one outcome, against a validated face set.
    fn consistent(&self, o: &Outcome) -> bool {
        let is_face = |f: FaceId| usize::from(f) < FACE_COUNT;
        let [s0, s1, s2] = o.extended_support;
        let support = s0 < s1 && s1 < s2 && usize::from(s2) < NODE_COUNT;
        let bits = (1u16 << (s0 % 16)) | (1u16 << (s1 % 16)) | (1u16 << (s2 % 16));
        let extended = o
            .extended_face
            .is_none_or(|f| is_face(f) && bits & !self.faces.region_bits(f) == 0);
        let first_tip = o
            .first_tip_step
            .is_none_or(|k| usize::from(k) <= PATH_STEPS && o.tips >= 1);
        let finite =
            o.displacement_body.iter().all(|c| c.is_finite()) && o.end_margin_m.is_finite();
        support && extended && first_tip && finite && is_face(o.end_face)
    }

    /// Encodes the table with postcard into `buf` (the format of the `serde` derive: every
    /// field in declaration order, `f64` as its 8 little-endian bytes, so the encoding is
    /// exact); returns the used part. The paper robot's table takes about 19 KB.
    #[cfg(feature = "postcard")]
    pub fn to_postcard<'b>(&self, buf: &'b mut [u8]) -> Result<&'b mut [u8], postcard::Error> {
        postcard::to_slice(self, buf)
    }

    /// Decodes a table written by [`to_postcard`](Self::to_postcard) and
    /// [validates](Self::validate) it: all of `bytes` must be one table. A truncated,
    /// padded or damaged encoding is an error, never a panic. (A damage that still decodes to
    /// a consistent table, e.g. a changed low bit of a displacement, is not detected: the
    /// encoding has no checksum, see `docs/embedded.md`.)
    ///
    /// The fields are decoded in place, array element by element (not built by value
    /// through serde's array impls): besides the table, decoding takes about 2 KB of stack on
    /// the Cortex-M4F. Returning the table by value may take room for a second copy;
    /// [`from_postcard_into`](Self::from_postcard_into) avoids that.
    #[cfg(feature = "postcard")]
    pub fn from_postcard(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut table = Self::placeholder();
        table.decode_postcard_over(bytes)?;
        Ok(table)
    }

    /// As [`from_postcard`](Self::from_postcard), decoding into `place` rather than returning
    /// the table by value: for a caller that keeps the table in a long-lived place (a `static`,
    /// `main`'s frame) and should not need room for a second 21 KB copy while it is returned.
    /// On success `place` holds the table and a reference to it is returned; after an error it
    /// is `None` (never a partly decoded table).
    #[cfg(feature = "postcard")]
    pub fn from_postcard_into<'p>(
        bytes: &[u8],
        place: &'p mut Option<Self>,
    ) -> Result<&'p Self, DecodeError> {
        if let Err(e) = place
            .insert(Self::placeholder())
            .decode_postcard_over(bytes)
        {
            *place = None;
            return Err(e);
        }
        // `place` holds the decoded, validated table: this returns it (the closure never runs)
        Ok(place.get_or_insert_with(Self::placeholder))
    }

    /// [`from_postcard`](Self::from_postcard) over `self`, which holds garbage after an error.
    #[cfg(feature = "postcard")]
    fn decode_postcard_over(&mut self, bytes: &[u8]) -> Result<(), DecodeError> {
        use serde::de::DeserializeSeed;
        let mut de = postcard::Deserializer::from_bytes(bytes);
        wire::DecodeInto(self)
            .deserialize(&mut de)
            .map_err(DecodeError::Encoding)?;
        let rest = de.finalize().map_err(DecodeError::Encoding)?;
        if !rest.is_empty() {
            return Err(DecodeError::TrailingBytes(rest.len()));
        }
        self.validate().map_err(DecodeError::Invalid)
    }

    /// Zeros, invalid (zero lengths): what [`from_postcard`](Self::from_postcard) decodes over;
    /// never returned. Built at run time (filled in place), not kept as a 21 KB constant.
    #[cfg(feature = "postcard")]
    fn placeholder() -> Self {
        Self {
            faces: FaceSet {
                nodes: [[0; 3]; FACE_COUNT],
                normal: [[0.0; 3]; FACE_COUNT],
                bar: [None; FACE_COUNT],
                partner: [0; FACE_COUNT],
            },
            rest: [[0.0; 3]; NODE_COUNT],
            outcome: [[None; ACTION_COUNT]; FACE_COUNT],
            retracted_m: 0.0,
            extended_m: 0.0,
        }
    }
}

/// The stored form of a [`TipTable`] (serde): its fields in declaration order, the face set's
/// included. Deserializing a `TipTable` validates it ([`TipTable::validate`]).
#[cfg(feature = "serde")]
mod wire {
    use super::{ACTION_COUNT, FACE_COUNT, FaceSet, Outcome, Shape, TipTable};
    use crate::faces::wire::FaceSetDef;

    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(remote = "TipTable")]
    struct TipTableDef {
        // read unchecked: TipTable::validate checks the face set too, with a precise error
        #[serde(with = "FaceSetDef")]
        faces: FaceSet,
        rest: Shape,
        outcome: [[Option<Outcome>; ACTION_COUNT]; FACE_COUNT],
        retracted_m: f64,
        extended_m: f64,
    }

    impl serde::Serialize for TipTable {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            TipTableDef::serialize(self, s)
        }
    }

    impl<'de> serde::Deserialize<'de> for TipTable {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let t = TipTableDef::deserialize(d)?;
            t.validate().map_err(serde::de::Error::custom)?;
            Ok(t)
        }
    }

    /// Decodes the wire form of [`TipTableDef`] over an existing table, field by field and
    /// array element by array element in loops (for `TipTable::from_postcard`, which
    /// validates the result). Serde's own array impls would build every array by value with
    /// one unrolled call per element; on the Cortex-M4F this decoder needs about 4 KB of stack
    /// besides the table. Reads the sequence form that non-self-describing formats such as
    /// postcard use for structs and arrays.
    #[cfg(feature = "postcard")]
    pub(super) struct DecodeInto<'a>(pub(super) &'a mut TipTable);

    #[cfg(feature = "postcard")]
    mod into {
        use super::super::{FaceSet, Outcome, TipTable};
        use super::DecodeInto;
        use core::fmt;
        use core::marker::PhantomData;
        use serde::de::{DeserializeSeed, Deserializer, Error, Expected, SeqAccess, Visitor};

        /// "`n` elements", for the length errors.
        struct Elements(usize);

        impl Expected for Elements {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{} elements", self.0)
            }
        }

        /// Element `index` of `n` through `seed`; a missing one is an error.
        fn next<'de, A: SeqAccess<'de>, S: DeserializeSeed<'de>>(
            seq: &mut A,
            seed: S,
            index: usize,
            n: usize,
        ) -> Result<S::Value, A::Error> {
            seq.next_element_seed(seed)?
                .ok_or_else(|| Error::invalid_length(index, &Elements(n)))
        }

        /// `[T; N]` over an existing array, element by element (each `T` by value).
        struct ArrayOver<'a, T, const N: usize>(&'a mut [T; N]);

        impl<'de, T: serde::Deserialize<'de>, const N: usize> DeserializeSeed<'de> for ArrayOver<'_, T, N> {
            type Value = ();
            fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
                d.deserialize_tuple(N, self)
            }
        }

        impl<'de, T: serde::Deserialize<'de>, const N: usize> Visitor<'de> for ArrayOver<'_, T, N> {
            type Value = ();
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "an array of {N} elements")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
                for (i, slot) in self.0.iter_mut().enumerate() {
                    *slot = next(&mut seq, PhantomData, i, N)?;
                }
                Ok(())
            }
        }

        /// The outcome array over an existing one, row by row.
        struct RowsOver<'a, const R: usize, const C: usize>(&'a mut [[Option<Outcome>; C]; R]);

        impl<'de, const R: usize, const C: usize> DeserializeSeed<'de> for RowsOver<'_, R, C> {
            type Value = ();
            fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
                d.deserialize_tuple(R, self)
            }
        }

        impl<'de, const R: usize, const C: usize> Visitor<'de> for RowsOver<'_, R, C> {
            type Value = ();
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{R} rows of {C} outcomes")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
                for (i, row) in self.0.iter_mut().enumerate() {
                    next(&mut seq, ArrayOver(row), i, R)?;
                }
                Ok(())
            }
        }

        /// The face set over an existing one (its fields as `FaceSetDef` writes them).
        struct FacesOver<'a>(&'a mut FaceSet);

        impl<'de> DeserializeSeed<'de> for FacesOver<'_> {
            type Value = ();
            fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
                const FIELDS: &[&str] = &["nodes", "normal", "bar", "partner"];
                d.deserialize_struct("FaceSet", FIELDS, self)
            }
        }

        impl<'de> Visitor<'de> for FacesOver<'_> {
            type Value = ();
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a face set")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
                let FaceSet {
                    nodes,
                    normal,
                    bar,
                    partner,
                } = self.0;
                next(&mut seq, ArrayOver(nodes), 0, 4)?;
                next(&mut seq, ArrayOver(normal), 1, 4)?;
                next(&mut seq, ArrayOver(bar), 2, 4)?;
                next(&mut seq, ArrayOver(partner), 3, 4)
            }
        }

        impl<'de> DeserializeSeed<'de> for DecodeInto<'_> {
            type Value = ();
            fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
                const FIELDS: &[&str] = &["faces", "rest", "outcome", "retracted_m", "extended_m"];
                d.deserialize_struct("TipTable", FIELDS, self)
            }
        }

        impl<'de> Visitor<'de> for DecodeInto<'_> {
            type Value = ();
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a tip table")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
                // every field, in TipTableDef's order (a new field fails to compile here)
                let TipTable {
                    faces,
                    rest,
                    outcome,
                    retracted_m,
                    extended_m,
                } = self.0;
                next(&mut seq, FacesOver(faces), 0, 5)?;
                next(&mut seq, ArrayOver(rest), 1, 5)?;
                next(&mut seq, RowsOver(outcome), 2, 5)?;
                *retracted_m = next(&mut seq, PhantomData, 3, 5)?;
                *extended_m = next(&mut seq, PhantomData, 4, 5)?;
                Ok(())
            }
        }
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
    fn derived_tables_are_valid() {
        assert_eq!(paper().validate(), Ok(()));
        let r = Robot::paper();
        let taut = TipTable::derive_with(&r, 0.225, 0.26).unwrap();
        assert_eq!(taut.validate(), Ok(()));
        let cables = Strings::of(&r, StringLaw::TensionOnly, PreloadPose::SelfStressed);
        let t = TipTable::derive_for(&r, cables, 0.18, 0.26).unwrap();
        assert_eq!(t.validate(), Ok(()));
    }

    /// `paper()` with one change; the change must be refused with `want`.
    fn refused(change: impl FnOnce(&mut TipTable), want: TableError) {
        let mut t = *paper();
        change(&mut t);
        assert_eq!(t.validate(), Err(want));
        #[cfg(feature = "postcard")]
        {
            let mut buf = std::vec![0u8; 32 * 1024];
            let bytes = t.to_postcard(&mut buf).unwrap();
            assert_eq!(
                TipTable::from_postcard(bytes),
                Err(DecodeError::Invalid(want))
            );
            // serde's own entry point validates too
            assert!(postcard::from_bytes::<TipTable>(bytes).is_err());
        }
    }

    /// A face with a bar and a closed face, and the start face and action of an outcome.
    fn samples() -> (FaceId, FaceId, usize, usize) {
        let fs = paper().faces();
        let rh = (0..FACE_COUNT as FaceId)
            .find(|&f| fs.bar(f).is_some())
            .unwrap();
        let closed = (0..FACE_COUNT as FaceId)
            .find(|&f| fs.bar(f).is_none())
            .unwrap();
        let (f, a) = (0..FACE_COUNT)
            .flat_map(|f| (0..ACTION_COUNT).map(move |a| (f, a)))
            .find(|&(f, a)| paper().outcome[f][a].is_some_and(|o| o.extended_face.is_some()))
            .unwrap();
        (rh, closed, f, a)
    }

    #[test]
    fn tables_that_break_an_invariant_are_refused() {
        let (rh, closed, f, a) = samples();
        let (rhu, cu) = (usize::from(rh), usize::from(closed));
        let at = TableError::Outcome {
            face: f as FaceId,
            action: a as u8,
        };
        refused(|t| t.extended_m = t.retracted_m, TableError::Lengths);
        refused(|t| t.retracted_m = f64::NAN, TableError::Lengths);
        refused(|t| t.extended_m = f64::INFINITY, TableError::Lengths);
        refused(
            |t| t.rest[7][1] = f64::NAN,
            TableError::RestShape { node: 7 },
        );
        // faces: a node out of range, a node twice, two faces with the same nodes
        refused(
            |t| t.faces.nodes[3][1] = 12,
            TableError::FaceNodes { face: 3 },
        );
        refused(
            |t| t.faces.nodes[3][1] = t.faces.nodes[3][0],
            TableError::FaceNodes { face: 3 },
        );
        refused(
            |t| {
                t.faces.nodes[5] = t.faces.nodes[2];
                t.faces.nodes[5].rotate_left(1);
            },
            TableError::FaceNodes { face: 5 },
        );
        // normals: not unit, reversed, not the face's (the hull's neighbour's)
        refused(
            |t| t.faces.normal[4][0] *= 1.01,
            TableError::FaceNormal { face: 4 },
        );
        refused(
            |t| t.faces.normal[4] = scale(t.faces.normal[4], -1.0),
            TableError::FaceNormal { face: 4 },
        );
        refused(
            |t| t.faces.nodes[4].swap(0, 1),
            TableError::FaceNormal { face: 4 },
        );
        refused(
            |t| t.faces.normal.swap(4, 9),
            TableError::FaceNormal { face: 4 },
        );
        // rhombi: a partner out of range, a closed face with a partner, a rhombus face
        // without its bar, a bar of another rhombus, a partner that is not its partner's
        refused(
            |t| t.faces.partner[rhu] = 20,
            TableError::Rhombus { face: rh },
        );
        refused(
            |t| t.faces.partner[cu] = rh,
            TableError::Rhombus { face: closed },
        );
        refused(
            |t| t.faces.bar[rhu] = None,
            TableError::Rhombus { face: rh },
        );
        refused(
            |t| t.faces.bar[rhu] = t.faces.bar[rhu].map(|b| (b + 1) % 6),
            TableError::Rhombus { face: rh },
        );
        refused(
            |t| t.faces.bar[rhu] = Some(6),
            TableError::Rhombus { face: rh },
        );
        refused(
            |t| {
                let p = t.faces.partner[rhu];
                t.faces.partner[rhu] = closed;
                t.faces.bar[cu] = t.faces.bar[rhu];
                t.faces.partner[cu] = rh;
                let _ = p;
            },
            TableError::Rhombus {
                face: rh.min(closed),
            },
        );
        // outcomes: faces and nodes out of range, unsorted support, an extended face that does
        // not hold the support, a first tip past the path or without a tip, non-finite numbers
        fn pick(t: &mut TipTable, f: usize, a: usize) -> &mut Outcome {
            t.outcome[f][a].as_mut().unwrap()
        }
        refused(|t| pick(t, f, a).end_face = 20, at);
        refused(|t| pick(t, f, a).extended_face = Some(200), at);
        refused(|t| pick(t, f, a).extended_support = [0, 1, 12], at);
        refused(|t| pick(t, f, a).extended_support.swap(0, 2), at);
        refused(
            |t| {
                let e = pick(t, f, a).extended_face.unwrap();
                let far = (0..FACE_COUNT as FaceId)
                    .find(|&g| t.faces.region_bits(g) & t.faces.region_bits(e) == 0)
                    .unwrap();
                pick(t, f, a).extended_face = Some(far);
            },
            at,
        );
        refused(
            |t| pick(t, f, a).first_tip_step = Some(PATH_STEPS as u8 + 1),
            at,
        );
        refused(
            |t| {
                pick(t, f, a).first_tip_step = Some(3);
                pick(t, f, a).tips = 0;
            },
            at,
        );
        refused(|t| pick(t, f, a).displacement_body[2] = f64::INFINITY, at);
        refused(|t| pick(t, f, a).end_margin_m = f64::NAN, at);
    }

    #[cfg(feature = "postcard")]
    fn encoded(t: &TipTable) -> std::vec::Vec<u8> {
        let mut buf = std::vec![0u8; 32 * 1024];
        t.to_postcard(&mut buf).unwrap().to_vec()
    }

    #[cfg(feature = "postcard")]
    #[test]
    fn postcard_round_trip_is_exact() {
        let bytes = encoded(paper());
        let back = TipTable::from_postcard(&bytes).unwrap();
        assert_eq!(&back, paper());
        // bit for bit: the decoded table encodes to the same bytes
        assert_eq!(encoded(&back), bytes);
        // smaller than the table in memory (no padding, u8 fields as one byte)
        assert!(
            bytes.len() < core::mem::size_of::<TipTable>(),
            "{}",
            bytes.len()
        );
        // the serde entry point gives the same table
        assert_eq!(&postcard::from_bytes::<TipTable>(&bytes).unwrap(), paper());
        // a too small buffer is an error
        let mut small = [0u8; 1000];
        assert_eq!(
            paper().to_postcard(&mut small),
            Err(postcard::Error::SerializeBufferFull)
        );
    }

    #[cfg(feature = "postcard")]
    #[test]
    fn decoding_in_place_gives_the_table_or_nothing() {
        let bytes = encoded(paper());
        let mut place = None;
        assert_eq!(
            TipTable::from_postcard_into(&bytes, &mut place),
            Ok(paper())
        );
        assert_eq!(place.as_ref(), Some(paper()));
        // over an existing table, a damaged encoding leaves nothing behind
        let mut bad = bytes.clone();
        bad[0] = 12; // face 0, node 12
        assert_eq!(
            TipTable::from_postcard_into(&bad, &mut place),
            Err(DecodeError::Invalid(TableError::FaceNodes { face: 0 }))
        );
        assert_eq!(place, None);
        let mut place = Some(*paper());
        assert!(TipTable::from_postcard_into(&bytes[..100], &mut place).is_err());
        assert_eq!(place, None);
    }

    #[cfg(feature = "postcard")]
    #[test]
    fn truncated_padded_or_garbage_encodings_are_refused() {
        let bytes = encoded(paper());
        for n in 0..bytes.len() {
            assert!(
                matches!(
                    TipTable::from_postcard(&bytes[..n]),
                    Err(DecodeError::Encoding(_))
                ),
                "prefix of {n} bytes"
            );
        }
        let mut padded = bytes.clone();
        padded.extend_from_slice(&[0, 0, 0]);
        assert_eq!(
            TipTable::from_postcard(&padded),
            Err(DecodeError::TrailingBytes(3))
        );
        assert!(TipTable::from_postcard(&[0xff; 64]).is_err());
        assert!(TipTable::from_postcard(&std::vec![0u8; bytes.len()]).is_err());
    }

    #[cfg(feature = "postcard")]
    #[test]
    fn every_damaged_byte_is_refused_or_decodes_to_exactly_what_it_encodes() {
        let bytes = encoded(paper());
        let mut refused = 0usize;
        for i in 0..bytes.len() {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut b = bytes.clone();
                b[i] ^= flip;
                match TipTable::from_postcard(&b) {
                    Err(_) => refused += 1,
                    // accepted: a consistent table that encodes to exactly these bytes, so it
                    // differs from the original in some bit (PartialEq cannot tell: the sign of
                    // a zero coordinate)
                    Ok(t) => assert!(encoded(&t) == b, "byte {i} ^ {flip:#x}"),
                }
            }
            // the face nodes come first: any damage there is refused
            if i < 3 * FACE_COUNT {
                let mut b = bytes.clone();
                b[i] ^= 0xff;
                assert!(TipTable::from_postcard(&b).is_err(), "node byte {i}");
            }
        }
        std::println!("{refused} of {} damaged encodings refused", 3 * bytes.len());
        assert!(refused > 0);
    }

    #[cfg(feature = "postcard")]
    #[test]
    fn a_face_set_deserializes_only_when_consistent() {
        let fs = *paper().faces();
        let mut buf = [0u8; 2048];
        let bytes = postcard::to_slice(&fs, &mut buf).unwrap();
        assert_eq!(postcard::from_bytes::<FaceSet>(bytes), Ok(fs));
        let mut bad = fs;
        bad.partner.swap(0, 1);
        assert_eq!(bad.validate(), Err(TableError::Rhombus { face: 0 }));
        let bytes = postcard::to_slice(&bad, &mut buf).unwrap();
        assert!(postcard::from_bytes::<FaceSet>(bytes).is_err());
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
