//! The faces the robot can rest on, and which one it rests on according to its sensors.
//!
//! The faces are the 20 triangles of the convex hull (`sixbar_model::hull::Hull`) of the
//! relaxed, retracted shape ([`crate::shape`]): 8 "closed" faces bounded by three strings and
//! 12 that lie on the six *rhombi*: a bar's two ends and the two "wing" nodes strung to both of
//! them. The hull splits each rhombus into two nearly coplanar triangles, along the bar (the
//! paper's robot: folded by about 11 degrees along it) or along the wing diagonal (a prestressed
//! tensegrity); resting on a rhombus the robot lies on one of them and may rock onto the other
//! or onto the other diagonal. A face's *partner* is the other face of its rhombus.
//!
//! Sensing ([`FaceSet::sense`]): three touching end caps that form a face give that face. Any
//! other contact set (two caps of one bar, the four caps of a rhombus, the other diagonal, a
//! transitional pose) is resolved with the IMU: the face whose outward normal, rotated into the
//! world by the measured orientation, points most nearly straight down, among the faces that
//! agree with the contacts when that is possible.

use crate::geom::{V3, cross, dot, rotate_inv, sub, unit, unit_quat};
use crate::shape::Shape;
use crate::tipmodel::TableError;
use sixbar_model::hull::{Hull, MAX_FACES};
use sixbar_model::{BAR_COUNT, BARS, CORRECTED_STRINGS, NODE_COUNT, NodeMatrix};

/// Number of hull faces of a six-bar tensegrity in general position.
pub const FACE_COUNT: usize = MAX_FACES;

/// A face index `0..FACE_COUNT` in the lexicographic order of its sorted nodes.
pub type FaceId = u8;

/// Why a face set could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaceError {
    /// The shape has no proper convex hull of 20 triangles (degenerate geometry).
    DegenerateHull,
    /// A bar's rhombus (the bar and the two nodes strung to both its ends) is not split into
    /// exactly two hull faces.
    BarNotOnHull {
        /// Bar index (0-based).
        bar: u8,
    },
}

/// The hull faces of the rest shape with their geometry in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceSet {
    // crate-visible for the tip table's validation tests
    pub(crate) nodes: [[u8; 3]; FACE_COUNT],
    pub(crate) normal: [V3; FACE_COUNT],
    pub(crate) bar: [Option<u8>; FACE_COUNT],
    pub(crate) partner: [FaceId; FACE_COUNT],
}

/// How the sensed face was decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SensedBy {
    /// Exactly three touching end caps forming this face.
    Contacts,
    /// The contacts named a rhombus; the IMU chose the wing.
    ContactsAndImu,
    /// The IMU alone.
    Imu,
}

/// A sensed resting face.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensed {
    /// The face.
    pub face: FaceId,
    /// How it was decided.
    pub by: SensedBy,
    /// Cosine between the face's rotated outward normal and straight down (1: flat on it);
    /// `None` when the IMU reading was unusable.
    pub alignment: Option<f64>,
}

pub(crate) fn to_matrix(x: &Shape) -> NodeMatrix {
    NodeMatrix::from_fn(|r, c| x[c][r])
}

/// The nodes of bar `b`'s rhombus as a bit set: its two ends and every node strung to both of
/// them (two in a six-bar tensegrity; [`CORRECTED_STRINGS`]). Empty for `b >= BAR_COUNT`.
fn rhombus_bits(b: usize) -> u16 {
    let Some(&(s, e)) = BARS.get(b) else {
        return 0;
    };
    let strung = |x: usize, y: usize| {
        CORRECTED_STRINGS
            .iter()
            .any(|&(p, q)| (p, q) == (x, y) || (q, p) == (x, y))
    };
    let mut rhombus = (1u16 << s) | (1u16 << e);
    for c in 0..NODE_COUNT {
        if strung(s, c) && strung(e, c) {
            rhombus |= 1 << c;
        }
    }
    rhombus
}

/// Three node indices as a bit set (indices of 16 and more are dropped).
fn node_bits(n: [u8; 3]) -> u16 {
    n.iter().fold(0u16, |m, &i| {
        m | 1u16.checked_shl(u32::from(i)).unwrap_or(0)
    })
}

impl FaceSet {
    /// The hull faces of `rest` (body frame, e.g. [`crate::shape::solve`] of the Table 2 pose).
    pub fn from_shape(rest: &Shape) -> Result<Self, FaceError> {
        let hull = Hull::of(&to_matrix(rest)).ok_or(FaceError::DegenerateHull)?;
        let hf = hull.faces();
        if hf.len() != FACE_COUNT {
            return Err(FaceError::DegenerateHull);
        }
        let mut nodes = [[0u8; 3]; FACE_COUNT];
        let mut normal = [[0.0; 3]; FACE_COUNT];
        for ((f, face_nodes), face_normal) in hf.iter().zip(&mut nodes).zip(&mut normal) {
            let [a, b, c] = f.0;
            let (Some(&pa), Some(&pb), Some(&pc)) = (rest.get(a), rest.get(b), rest.get(c)) else {
                return Err(FaceError::DegenerateHull);
            };
            *face_nodes = [a as u8, b as u8, c as u8];
            *face_normal =
                unit(cross(sub(pb, pa), sub(pc, pa))).ok_or(FaceError::DegenerateHull)?;
        }
        // rhombi from the string network: bar (a, b) and the two nodes strung to both ends
        let mut bar = [None; FACE_COUNT];
        let mut partner: [FaceId; FACE_COUNT] = core::array::from_fn(|k| k as FaceId);
        for b in 0..BAR_COUNT {
            let rhombus = rhombus_bits(b);
            let mut on = [0usize; 2];
            let mut n = 0;
            for (k, f) in nodes.iter().enumerate() {
                if node_bits(*f) & !rhombus == 0 {
                    if n < 2 {
                        on[n] = k;
                    }
                    n += 1;
                }
            }
            if rhombus.count_ones() != 4 || n != 2 {
                return Err(FaceError::BarNotOnHull { bar: b as u8 });
            }
            for (f, other) in [(on[0], on[1]), (on[1], on[0])] {
                if let (Some(bar), Some(partner)) = (bar.get_mut(f), partner.get_mut(f)) {
                    *bar = Some(b as u8);
                    *partner = other as FaceId;
                }
            }
        }
        Ok(Self {
            nodes,
            normal,
            bar,
            partner,
        })
    }

    /// Checks what [`from_shape`](Self::from_shape) guarantees and the gait relies on, for a
    /// face set that was stored and read back rather than derived: every face has three
    /// distinct nodes `< NODE_COUNT` and no two faces the same three; every normal is a finite
    /// unit vector; a face's partner is a face whose partner it is; a face has a bar exactly
    /// when its partner is another face, both name the same bar, and together they cover that
    /// bar's rhombus (its ends and its two wing nodes), each bar on exactly two faces.
    /// (Whether the normals belong to a shape is [`TipTable::validate`]'s check.)
    ///
    /// [`TipTable::validate`]: crate::TipTable::validate
    pub fn validate(&self) -> Result<(), TableError> {
        for (k, n) in self.nodes.iter().enumerate() {
            let face = k as FaceId;
            let distinct = n[0] != n[1] && n[1] != n[2] && n[0] != n[2];
            let repeated = self
                .nodes
                .iter()
                .take(k)
                .any(|m| node_bits(*m) == node_bits(*n));
            if !distinct || n.iter().any(|&i| usize::from(i) >= NODE_COUNT) || repeated {
                return Err(TableError::FaceNodes { face });
            }
        }
        for (k, n) in self.normal.iter().enumerate() {
            let len2 = dot(*n, *n);
            if !(n.iter().all(|c| c.is_finite()) && (len2 - 1.0).abs() <= 1e-9) {
                return Err(TableError::FaceNormal { face: k as FaceId });
            }
        }
        let mut faces_of_bar = [0u8; BAR_COUNT];
        for (k, (&bar, &partner)) in self.bar.iter().zip(&self.partner).enumerate() {
            let face = k as FaceId;
            let bad = Err(TableError::Rhombus { face });
            let Some(&back) = self.partner.get(usize::from(partner)) else {
                return bad;
            };
            match bar {
                None if partner == face => {}
                Some(b) if partner != face && back == face => {
                    let (Some(count), Some(other)) = (
                        faces_of_bar.get_mut(usize::from(b)),
                        self.bar.get(usize::from(partner)),
                    ) else {
                        return bad;
                    };
                    let rhombus = rhombus_bits(usize::from(b));
                    let (a, c) = (
                        self.nodes.get(k).copied().map(node_bits),
                        self.nodes.get(usize::from(partner)).copied().map(node_bits),
                    );
                    let covers = matches!((a, c), (Some(a), Some(c)) if a | c == rhombus);
                    if *other != bar || !covers || rhombus.count_ones() != 4 {
                        return bad;
                    }
                    *count += 1;
                }
                _ => return bad,
            }
        }
        if let Some(b) = faces_of_bar.iter().position(|&n| n != 2) {
            // a bar named by other than two faces: report its first face (or face 0)
            let face = self
                .bar
                .iter()
                .position(|&x| x == Some(b as u8))
                .unwrap_or(0);
            return Err(TableError::Rhombus {
                face: face as FaceId,
            });
        }
        Ok(())
    }

    /// Nodes of face `f` (0-based), ordered so that the normal points outward.
    pub fn nodes(&self, f: FaceId) -> [usize; 3] {
        self.nodes[usize::from(f) % FACE_COUNT].map(usize::from)
    }

    /// Outward unit normal of face `f` in the body frame.
    pub fn normal(&self, f: FaceId) -> V3 {
        self.normal[usize::from(f) % FACE_COUNT]
    }

    /// The bar of face `f`'s rhombus, if any (`None`: a closed, all-string face).
    pub fn bar(&self, f: FaceId) -> Option<usize> {
        self.bar[usize::from(f) % FACE_COUNT].map(usize::from)
    }

    /// The other face of `f`'s rhombus (`f` itself for a closed face).
    pub fn partner(&self, f: FaceId) -> FaceId {
        self.partner[usize::from(f) % FACE_COUNT]
    }

    /// The face with these three nodes (any order).
    pub fn find(&self, nodes: [usize; 3]) -> Option<FaceId> {
        let mut want = nodes;
        want.sort_unstable();
        self.nodes
            .iter()
            .position(|f| {
                let mut s = f.map(usize::from);
                s.sort_unstable();
                s == want
            })
            .map(|k| k as FaceId)
    }

    /// Whether `a` and `b` are the same face or the two faces of one rhombus.
    pub fn same_rhombus(&self, a: FaceId, b: FaceId) -> bool {
        a == b || self.partner(a) == b
    }

    /// The nodes of `f`'s rhombus as a bit set (three bits for a closed face).
    pub fn region_bits(&self, f: FaceId) -> u16 {
        let mut bits = 0u16;
        for n in self
            .nodes(f)
            .iter()
            .chain(self.nodes(self.partner(f)).iter())
        {
            bits |= 1 << n;
        }
        bits
    }

    /// The face whose outward normal is closest to `down_body` (a unit vector in the body frame),
    /// among the faces allowed by `allowed(face)`; with its alignment (cosine).
    pub fn closest_to_down(
        &self,
        down_body: V3,
        allowed: impl Fn(FaceId) -> bool,
    ) -> Option<(FaceId, f64)> {
        let mut best: Option<(FaceId, f64)> = None;
        for k in 0..FACE_COUNT as FaceId {
            if !allowed(k) {
                continue;
            }
            let c = dot(self.normal(k), down_body);
            if best.is_none_or(|(_, b)| c > b) {
                best = Some((k, c));
            }
        }
        best
    }

    /// The resting face from the contact bits and the IMU orientation (module docs).
    pub fn sense(&self, ground_contact: u16, orientation_wxyz: [f32; 4]) -> Option<Sensed> {
        let contact = ground_contact & ((1u16 << NODE_COUNT) - 1);
        let down = unit_quat(orientation_wxyz).map(|q| rotate_inv(q, [0.0, 0.0, -1.0]));
        if contact.count_ones() == 3 {
            let mut n = [0usize; 3];
            let mut k = 0;
            for i in 0..NODE_COUNT {
                if contact & (1 << i) != 0 && k < 3 {
                    n[k] = i;
                    k += 1;
                }
            }
            if let Some(face) = self.find(n) {
                let alignment = down.map(|d| dot(self.normal(face), d));
                return Some(Sensed {
                    face,
                    by: SensedBy::Contacts,
                    alignment,
                });
            }
        }
        let down = down?;
        if contact.count_ones() >= 2 {
            // faces whose rhombus contains every touching cap
            let fits = |f: FaceId| contact & !self.region_bits(f) == 0;
            if let Some((face, c)) = self.closest_to_down(down, fits) {
                return Some(Sensed {
                    face,
                    by: SensedBy::ContactsAndImu,
                    alignment: Some(c),
                });
            }
        }
        let (face, c) = self.closest_to_down(down, |_| true)?;
        Some(Sensed {
            face,
            by: SensedBy::Imu,
            alignment: Some(c),
        })
    }
}

/// The stored form of a [`FaceSet`] (serde): its fields in declaration order. Deserializing a
/// `FaceSet` checks it with [`FaceSet::validate`]; [`FaceSetDef`](wire::FaceSetDef) reads one
/// unchecked, for a caller that validates the whole table ([`crate::TipTable`]) itself.
#[cfg(feature = "serde")]
pub(crate) mod wire {
    use super::{FACE_COUNT, FaceId, FaceSet, V3};

    #[derive(serde::Serialize, serde::Deserialize)]
    #[serde(remote = "FaceSet")]
    pub(crate) struct FaceSetDef {
        nodes: [[u8; 3]; FACE_COUNT],
        normal: [V3; FACE_COUNT],
        bar: [Option<u8>; FACE_COUNT],
        partner: [FaceId; FACE_COUNT],
    }

    impl serde::Serialize for FaceSet {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            FaceSetDef::serialize(self, s)
        }
    }

    impl<'de> serde::Deserialize<'de> for FaceSet {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let f = FaceSetDef::deserialize(d)?;
            f.validate().map_err(serde::de::Error::custom)?;
            Ok(f)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{norm, rotate};
    use sixbar_model::Robot;

    pub(crate) fn rest_shape() -> Shape {
        let r = Robot::paper();
        let mut x: Shape = core::array::from_fn(|i| {
            let c = r.nodes().column(i);
            [c[0], c[1], c[2]]
        });
        crate::shape::solve(&mut x, &[0.18; 6], r.params().string_rest_length_m()).unwrap();
        x
    }

    /// The quaternion that turns `from` onto `to` (unit vectors, not opposite).
    fn quat_between(from: V3, to: V3) -> [f32; 4] {
        let c = cross(from, to);
        let w = 1.0 + dot(from, to);
        let n = libm::sqrt(w * w + dot(c, c));
        [w / n, c[0] / n, c[1] / n, c[2] / n].map(|v| v as f32)
    }

    #[test]
    fn eight_closed_faces_and_six_rhombi() {
        let fs = FaceSet::from_shape(&rest_shape()).unwrap();
        let closed = (0..20u8).filter(|&f| fs.bar(f).is_none()).count();
        assert_eq!(closed, 8);
        for f in 0..20u8 {
            let p = fs.partner(f);
            assert_eq!(fs.partner(p), f);
            assert_eq!(fs.bar(f).is_some(), p != f);
            if let Some(b) = fs.bar(f) {
                assert_eq!(fs.bar(p), Some(b));
                // nearly coplanar: folded by less than 15 degrees
                assert!(dot(fs.normal(f), fs.normal(p)) > 0.966);
                assert_eq!(fs.region_bits(f).count_ones(), 4);
            }
            assert!(norm(fs.normal(f)) > 0.999_999);
        }
        // the plant's default rest face n5, n11, n12 lies on bar L6
        let f = fs.find([4, 10, 11]).unwrap();
        assert_eq!(fs.bar(f), Some(5));
    }

    #[test]
    fn sensing_by_contacts_and_by_imu() {
        let x = rest_shape();
        let fs = FaceSet::from_shape(&x).unwrap();
        for f in 0..20u8 {
            let [a, b, c] = fs.nodes(f);
            // the orientation that puts face f down: its normal onto world -z
            let q = quat_between(fs.normal(f), [0.0, 0.0, -1.0]);
            let d = rotate(q.map(f64::from), fs.normal(f));
            assert!((d[2] + 1.0).abs() < 1e-6);
            let bits = (1 << a) | (1 << b) | (1 << c);
            let s = fs.sense(bits, q).unwrap();
            assert_eq!((s.face, s.by), (f, SensedBy::Contacts));
            assert!(s.alignment.unwrap() > 0.999_99);
            // no contacts: the IMU alone
            let s = fs.sense(0, q).unwrap();
            assert_eq!((s.face, s.by), (f, SensedBy::Imu));
            // the two caps of the bar of a rhombus: the IMU picks the wing
            if let Some(bar) = fs.bar(f) {
                let (s0, e0) = BARS[bar];
                let s = fs.sense((1 << s0) | (1 << e0), q).unwrap();
                assert_eq!((s.face, s.by), (f, SensedBy::ContactsAndImu));
            }
        }
        // no usable IMU and no face in the contacts: unknown
        assert_eq!(fs.sense(0b11, [0.0; 4]), None);
        assert_eq!(fs.sense(0, [f32::NAN, 0.0, 0.0, 0.0]), None);
    }
}
