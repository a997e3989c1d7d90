//! Convex-hull faces of the node set: the faces the robot can rest on.
//!
//! A six-bar tensegrity in general position has an icosahedral hull: 20 triangles, 8 of them
//! bounded by three strings ("closed" faces) and 12 that contain a bar edge.

use crate::{NODE_COUNT, NodeMatrix, Vec3, node_position};

/// Most faces a hull of 12 points in general position has (2V - 4).
pub const MAX_FACES: usize = 20;

/// A hull face: three node indices, ordered so that `(b - a) x (c - a)` points outward.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Face(pub [usize; 3]);

impl Face {
    /// The same face with its nodes sorted ascending, for comparing faces.
    pub fn sorted(self) -> [usize; 3] {
        let mut n = self.0;
        n.sort_unstable();
        n
    }

    /// Unit outward normal for the given node positions (NaN for a degenerate face, or one
    /// with a node index past the last node).
    pub fn normal(&self, nodes: &NodeMatrix) -> Vec3 {
        let [pa, pb, pc] = self.0.map(|i| crate::node_position(nodes, i));
        (pb - pa).cross(&(pc - pa)).normalize()
    }

    /// Centroid of the face (node indices past the last node count as the origin).
    pub fn centroid(&self, nodes: &NodeMatrix) -> Vec3 {
        let [pa, pb, pc] = self.0.map(|i| crate::node_position(nodes, i));
        (pa + pb + pc) / 3.0
    }

    /// Whether the face contains node `n`.
    pub fn contains(&self, n: usize) -> bool {
        self.0.contains(&n)
    }
}

/// The hull faces of a node set, at most [`MAX_FACES`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hull {
    faces: [Face; MAX_FACES],
    len: usize,
}

impl Hull {
    /// Computes the hull by testing every node triple (220 of them): a triple is a face when all
    /// other nodes lie strictly behind its plane. Returns `None` for a degenerate set (four or
    /// more coplanar hull points, or more faces than a general-position hull has).
    pub fn of(nodes: &NodeMatrix) -> Option<Self> {
        Self::of_any(nodes).filter(|h| h.len == MAX_FACES)
    }

    /// Like [`Hull::of`], but also for node sets where some nodes lie strictly inside the hull
    /// (fewer than 20 faces, e.g. a deformed shape whose bar pulls two nodes inwards). Still
    /// `None` for four or more coplanar hull points.
    pub fn of_any(nodes: &NodeMatrix) -> Option<Self> {
        let mut faces = [Face([0, 0, 0]); MAX_FACES];
        let mut len = 0;
        let scale = nodes.abs().max().max(f64::MIN_POSITIVE);
        let eps = 1e-9 * scale * scale * scale;
        for a in 0..NODE_COUNT {
            for b in (a + 1)..NODE_COUNT {
                for c in (b + 1)..NODE_COUNT {
                    // owned columns (`node_position`): nalgebra's view arithmetic links a panic
                    let (pa, pb, pc) = (
                        node_position(nodes, a),
                        node_position(nodes, b),
                        node_position(nodes, c),
                    );
                    let n = (pb - pa).cross(&(pc - pa));
                    let (mut pos, mut neg) = (0, 0);
                    for k in 0..NODE_COUNT {
                        if k == a || k == b || k == c {
                            continue;
                        }
                        let s = n.dot(&(node_position(nodes, k) - pa));
                        if s > eps {
                            pos += 1;
                        } else if s < -eps {
                            neg += 1;
                        }
                    }
                    let others = NODE_COUNT - 3;
                    let face = if neg == others {
                        Face([a, b, c])
                    } else if pos == others {
                        Face([a, c, b])
                    } else {
                        continue;
                    };
                    // more faces than a general-position hull has
                    *faces.get_mut(len)? = face;
                    len += 1;
                }
            }
        }
        // Euler: a closed triangulated hull of v vertices has exactly 2v - 4 faces (20 for all
        // 12); fewer means a face was missed (coplanar points)
        let mut used = 0u32;
        for f in faces.iter().take(len) {
            for &n in &f.0 {
                used |= 1 << n;
            }
        }
        let v = used.count_ones() as usize;
        (v >= 4 && len == 2 * v - 4).then_some(Self { faces, len })
    }

    /// The faces, in a fixed (lexicographic by sorted nodes) order.
    pub fn faces(&self) -> &[Face] {
        self.faces.get(..self.len).unwrap_or(&[])
    }

    /// Finds a face by its three nodes in any order.
    pub fn find(&self, nodes: [usize; 3]) -> Option<Face> {
        let mut want = nodes;
        want.sort_unstable();
        self.faces().iter().copied().find(|f| f.sorted() == want)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BARS, CORRECTED_STRINGS, Robot};

    #[test]
    fn table2_hull_is_an_icosahedron_of_8_string_and_12_bar_faces() {
        let r = Robot::paper();
        let hull = Hull::of(r.nodes()).expect("general position");
        assert_eq!(hull.faces().len(), 20);
        let is_string = |a: usize, b: usize| {
            CORRECTED_STRINGS
                .iter()
                .any(|&(s, e)| (s, e) == (a, b) || (e, s) == (a, b))
        };
        let is_bar = |a: usize, b: usize| {
            BARS.iter()
                .any(|&(s, e)| (s, e) == (a, b) || (e, s) == (a, b))
        };
        let (mut closed, mut with_bar) = (0, 0);
        for f in hull.faces() {
            let [a, b, c] = f.0;
            let edges = [(a, b), (b, c), (c, a)];
            let s = edges.iter().filter(|&&(x, y)| is_string(x, y)).count();
            let bb = edges.iter().filter(|&&(x, y)| is_bar(x, y)).count();
            assert_eq!(s + bb, 3, "every hull edge is a string or a bar: {f:?}");
            if bb == 0 {
                closed += 1
            } else {
                with_bar += 1
            }
            // outward: the centroid of the robot (origin) is behind every face
            assert!(f.normal(r.nodes()).dot(&f.centroid(r.nodes())) > 0.0);
        }
        assert_eq!((closed, with_bar), (8, 12));
        // the paper's side-lying pose: bar L6 (n11-n12) lies on the face with n5
        assert!(hull.find([4, 10, 11]).is_some());
        assert!(hull.find([0, 1, 2]).is_none());
    }

    #[test]
    fn of_any_accepts_nodes_inside_the_hull_but_not_coplanar_ones() {
        let r = Robot::paper();
        // Table 2 in general position (a small fixed perturbation), then n9 pulled to the centre:
        // 11 hull vertices, 18 faces
        let mut n = *r.nodes();
        for (k, v) in n.iter_mut().enumerate() {
            *v += 1e-3 * (((k * 7919) % 13) as f64 / 13.0 - 0.5);
        }
        n.set_column(8, &Vec3::new(0.0, 0.0, 0.01));
        assert!(Hull::of(&n).is_none());
        let h = Hull::of_any(&n).expect("11 points in general position");
        assert_eq!(h.faces().len(), 18);
        assert!(h.faces().iter().all(|f| !f.contains(8)));
        // a cube has coplanar hull points: refused by both
        let mut cube = NodeMatrix::zeros();
        for k in 0..8 {
            cube.set_column(
                k,
                &Vec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64),
            );
        }
        for k in 8..NODE_COUNT {
            cube.set_column(k, &Vec3::new(0.5, 0.5, 0.3 + 0.1 * (k - 8) as f64));
        }
        assert!(Hull::of_any(&cube).is_none());
    }
}
