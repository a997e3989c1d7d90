//! Node matrix, bars and strings of the six-bar tensegrity (section 2 of the paper).

use crate::{BarConnection, NodeMatrix, ParamError, RobotParams, StringConnection, Vec3};
use nalgebra::SMatrix;

/// Number of nodes (bar end caps).
pub const NODE_COUNT: usize = 12;
/// Number of bars (actuated prismatic pairs).
pub const BAR_COUNT: usize = 6;
/// Number of strings (spring-dampers).
pub const STRING_COUNT: usize = 24;

/// Bars as (start, end) node indices: `L_i = n_{2i} - n_{2i-1}` (eq. 9).
pub const BARS: [(usize, usize); BAR_COUNT] = [(0, 1), (2, 3), (4, 5), (6, 7), (8, 9), (10, 11)];

/// Table 1 of the paper exactly as printed (0-based). Eight entries join nodes that are far apart
/// (232.8 mm instead of 134.9 mm) and `S16` repeats `S2`; kept only so the tests can show what is wrong with it.
pub const PAPER_TABLE1_STRINGS: [(usize, usize); STRING_COUNT] = [
    (4, 3),
    (4, 1),
    (4, 10),
    (5, 9),
    (5, 8),
    (6, 11),
    (2, 9),
    (8, 7),
    (0, 10),
    (0, 6),
    (6, 2),
    (7, 0),
    (2, 7),
    (8, 1),
    (1, 10),
    (4, 1),
    (8, 0),
    (9, 7),
    (5, 3),
    (11, 3),
    (4, 11),
    (11, 2),
    (6, 10),
    (9, 3),
];

/// The corrected string network (0-based (start, end) pairs), in the order of Table 1.
///
/// Derived from the geometry ([`derive_strings`]): every node joins the four nearest nodes of
/// the other two bar planes. The entries of Table 1 that already satisfy this are kept as
/// printed; in the seven that join an XQY node (n1-n4) to a ZQY node (n5-n8), Table 1 names the
/// wrong end of the XQY bar (n1 <-> n2, n3 <-> n4), and `S16`, a duplicate of `S2`, becomes the one
/// string left over, n6-n1. See `docs/paper-errata.md`.
pub const CORRECTED_STRINGS: [(usize, usize); STRING_COUNT] = [
    (4, 2),
    (4, 0),
    (4, 10),
    (5, 9),
    (5, 8),
    (6, 11),
    (2, 9),
    (8, 7),
    (0, 10),
    (1, 6),
    (6, 3),
    (7, 1),
    (3, 7),
    (8, 1),
    (1, 10),
    (5, 0),
    (8, 0),
    (9, 7),
    (5, 2),
    (11, 3),
    (4, 11),
    (11, 2),
    (6, 10),
    (9, 3),
];

/// The paper's 1-based node name, e.g. `node_name(0) == "n1"`.
pub fn node_name(index: usize) -> &'static str {
    const NAMES: [&str; NODE_COUNT] = [
        "n1", "n2", "n3", "n4", "n5", "n6", "n7", "n8", "n9", "n10", "n11", "n12",
    ];
    NAMES.get(index).copied().unwrap_or("n?")
}

/// Which bar plane a node belongs to (0: XQY, 1: ZQY, 2: ZQX).
pub fn node_plane(index: usize) -> usize {
    index / 4
}

/// The robot: validated parameters and the Table 2 pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Robot {
    params: RobotParams,
    nodes: NodeMatrix,
}

impl Robot {
    /// Builds the robot in the symmetric pose of eq. (1)-(8) / Table 2 (bars retracted).
    pub fn new(params: RobotParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            nodes: table2_nodes(params.bar_spacing_m, params.bar_length_m),
        })
    }

    /// The paper's robot (Tables 2-3).
    pub fn paper() -> Self {
        Self {
            params: RobotParams::default(),
            nodes: table2_nodes(0.2, 0.18),
        }
    }

    /// Parameters the robot was built from.
    pub fn params(&self) -> &RobotParams {
        &self.params
    }

    /// Node matrix `N` (eq. 8), metres.
    pub fn nodes(&self) -> &NodeMatrix {
        &self.nodes
    }

    /// Position of node `i` (0-based) in the Table 2 pose; the origin for an index past the
    /// last node (there are [`NODE_COUNT`]), so that no input can panic.
    pub fn node(&self, i: usize) -> Vec3 {
        node_position(&self.nodes, i)
    }

    /// Bars as node-index pairs (eq. 9).
    pub fn bars(&self) -> &'static [(usize, usize); BAR_COUNT] {
        &BARS
    }

    /// Strings as node-index pairs (the corrected Table 1).
    pub fn strings(&self) -> &'static [(usize, usize); STRING_COUNT] {
        &CORRECTED_STRINGS
    }

    /// `C_R` (6 x 12): row `i` is -1 at the start node of bar `L_{i+1}`, +1 at its end (eq. 13, 21).
    pub fn bar_connection(&self) -> BarConnection {
        incidence::<BAR_COUNT>(&BARS, -1.0)
    }

    /// `C_S` (24 x 12): row `k` is +1 at the start node of `S_{k+1}`, -1 at its end (eq. 22).
    pub fn string_connection(&self) -> StringConnection {
        incidence::<STRING_COUNT>(&CORRECTED_STRINGS, 1.0)
    }

    /// Bar matrix `R = N C_R^T` (eq. 20), 3 x 6: column `i` is `L_{i+1}`.
    pub fn bar_vectors(&self) -> SMatrix<f64, 3, BAR_COUNT> {
        self.nodes * self.bar_connection().transpose()
    }

    /// String matrix `S = N C_S^T` (eq. 22), 3 x 24: column `k` is start minus end of `S_{k+1}`.
    pub fn string_vectors(&self) -> SMatrix<f64, 3, STRING_COUNT> {
        self.nodes * self.string_connection().transpose()
    }

    /// Bar lengths in the Table 2 pose (m): the column norms of `R` (eq. 20), computed from
    /// the node pairs directly so that no 12 x 6 matrix is built on a small stack.
    pub fn bar_lengths_m(&self) -> [f64; BAR_COUNT] {
        BARS.map(|(a, b)| (self.node(b) - self.node(a)).norm())
    }

    /// String lengths in the Table 2 pose (m): the column norms of `S` (eq. 22), from the node
    /// pairs directly.
    pub fn string_lengths_m(&self) -> [f64; STRING_COUNT] {
        CORRECTED_STRINGS.map(|(a, b)| (self.node(a) - self.node(b)).norm())
    }
}

/// Column `i` of a node matrix, or the origin if there is no such node. Reads the
/// column-major storage through a checked slice, so that no panicking path is linked into a
/// firmware image (nalgebra's `column(i).into_owned()` keeps one).
pub fn node_position(nodes: &NodeMatrix, i: usize) -> Vec3 {
    match nodes.as_slice().chunks_exact(3).nth(i) {
        Some(&[x, y, z]) => Vec3::new(x, y, z),
        _ => Vec3::zeros(),
    }
}

/// Nodes of eq. (1), (3), (5) for spacing `d` and bar length `l` (metres).
pub fn table2_nodes(d: f64, l: f64) -> NodeMatrix {
    let (h, a) = (0.5 * d, 0.5 * l);
    #[rustfmt::skip]
    let cols: [[f64; 3]; NODE_COUNT] = [
        [-h, -a, 0.0], [-h, a, 0.0], [h, -a, 0.0], [h, a, 0.0],   // XQY, eq. (1)
        [0.0, -h, -a], [0.0, -h, a], [0.0, h, -a], [0.0, h, a],   // ZQY, eq. (3)
        [-a, 0.0, h], [a, 0.0, h], [-a, 0.0, -h], [a, 0.0, -h],   // ZQX, eq. (5)
    ];
    NodeMatrix::from_fn(|r, c| cols[c][r])
}

fn incidence<const M: usize>(
    pairs: &[(usize, usize); M],
    start_sign: f64,
) -> SMatrix<f64, M, NODE_COUNT> {
    let mut c = SMatrix::<f64, M, NODE_COUNT>::zeros();
    // The pairs are constants inside the matrix; `get_mut` keeps a panic path out of the image.
    for (k, &(s, e)) in pairs.iter().enumerate() {
        if let Some(v) = c.get_mut((k, s)) {
            *v = start_sign;
        }
        if let Some(v) = c.get_mut((k, e)) {
            *v = -start_sign;
        }
    }
    c
}

/// Derives the string network from node positions: each node is joined to its four nearest
/// nodes in the other two bar planes. Returns the 24 pairs sorted `(low, high)` in ascending
/// order, or `None` if the geometry does not give every node exactly four such neighbours
/// with a consistent (symmetric) choice.
pub fn derive_strings(nodes: &NodeMatrix) -> Option<[(usize, usize); STRING_COUNT]> {
    // adjacency as one bit mask per node: bit j of adj[i] means "i chose j"
    let mut adj = [0u16; NODE_COUNT];
    for (i, mask) in adj.iter_mut().enumerate() {
        // the 8 candidates of the other planes, sorted by distance
        let mut cand = [(f64::INFINITY, 0usize); 8];
        let others = (0..NODE_COUNT).filter(|&j| node_plane(j) != node_plane(i));
        for (slot, j) in cand.iter_mut().zip(others) {
            *slot = ((nodes.column(i) - nodes.column(j)).norm(), j);
        }
        cand.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let (fourth, fifth) = (cand[3].0, cand[4].0);
        // the 4th and 5th nearest must be distinct, or the choice is ambiguous
        let separated = fifth - fourth > 1e-9 * fifth; // false for NaN too
        if !separated {
            return None;
        }
        *mask = cand[..4].iter().fold(0, |m, &(_, j)| m | (1 << j));
    }
    let mut out = [(0usize, 0usize); STRING_COUNT];
    let mut slots = out.iter_mut();
    for (i, &mask) in adj.iter().enumerate() {
        for (j, &other) in adj.iter().enumerate().skip(i + 1) {
            let (ij, ji) = (mask & (1 << j) != 0, other & (1 << i) != 0);
            if ij != ji {
                return None; // not a symmetric choice
            }
            if ij {
                *slots.next()? = (i, j);
            }
        }
    }
    // every slot filled exactly: 12 nodes x 4 strings / 2
    slots.next().is_none().then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(pairs: &[(usize, usize); STRING_COUNT]) -> [(usize, usize); STRING_COUNT] {
        let mut s = pairs.map(|(a, b)| (a.min(b), a.max(b)));
        s.sort_unstable();
        s
    }

    #[test]
    fn node_matrix_is_table2() {
        let r = Robot::paper();
        #[rustfmt::skip]
        let table2_mm: [[f64; 3]; 12] = [
            [-100.0, -90.0, 0.0], [-100.0, 90.0, 0.0], [100.0, -90.0, 0.0], [100.0, 90.0, 0.0],
            [0.0, -100.0, -90.0], [0.0, -100.0, 90.0], [0.0, 100.0, -90.0], [0.0, 100.0, 90.0],
            [-90.0, 0.0, 100.0], [90.0, 0.0, 100.0], [-90.0, 0.0, -100.0], [90.0, 0.0, -100.0],
        ];
        for (i, p) in table2_mm.iter().enumerate() {
            for (ax, want_mm) in p.iter().enumerate() {
                assert!(
                    (r.nodes()[(ax, i)] * 1000.0 - want_mm).abs() < 1e-9,
                    "node {i} axis {ax}"
                );
            }
        }
        assert_eq!(Robot::new(RobotParams::default()).unwrap(), r);
    }

    #[test]
    fn bar_matrix_reproduces_eq_9_to_21() {
        let r = Robot::paper();
        let bars = r.bar_vectors();
        for (i, &(s, e)) in BARS.iter().enumerate() {
            // eq. (9): L_i = n_{2i} - n_{2i-1}
            assert_eq!(s, 2 * i);
            assert_eq!(e, 2 * i + 1);
            let expect = r.node(e) - r.node(s);
            assert!((bars.column(i) - expect).norm() < 1e-15);
            assert!((bars.column(i).norm() - 0.18).abs() < 1e-12);
        }
        // eq. (13): C_R1^T block
        let cr = r.bar_connection();
        assert_eq!(cr[(0, 0)], -1.0);
        assert_eq!(cr[(0, 1)], 1.0);
        assert_eq!(cr[(1, 2)], -1.0);
        assert_eq!(cr[(1, 3)], 1.0);
        // eq. (21): block diagonal, each plane's bars touch only its own 4 nodes
        for i in 0..BAR_COUNT {
            for n in 0..NODE_COUNT {
                if cr[(i, n)] != 0.0 {
                    assert_eq!(node_plane(n), i / 2);
                }
            }
        }
    }

    #[test]
    fn string_connection_is_a_proper_incidence_matrix() {
        let r = Robot::paper();
        let cs = r.string_connection();
        for k in 0..STRING_COUNT {
            let row = cs.row(k);
            assert_eq!(
                row.iter().filter(|&&v| v == 1.0).count(),
                1,
                "S{} +1",
                k + 1
            );
            assert_eq!(
                row.iter().filter(|&&v| v == -1.0).count(),
                1,
                "S{} -1",
                k + 1
            );
            assert_eq!(row.iter().filter(|&&v| v == 0.0).count(), NODE_COUNT - 2);
        }
        // node degrees: 4 strings and 1 bar each
        let cr = r.bar_connection();
        for n in 0..NODE_COUNT {
            assert_eq!(
                cs.column(n).iter().filter(|v| **v != 0.0).count(),
                4,
                "node {n}"
            );
            assert_eq!(
                cr.column(n).iter().filter(|v| **v != 0.0).count(),
                1,
                "node {n}"
            );
        }
        // no duplicate strings and no string along a bar or within a plane
        let s = sorted(&CORRECTED_STRINGS);
        for w in s.windows(2) {
            assert_ne!(w[0], w[1]);
        }
        for &(a, b) in &CORRECTED_STRINGS {
            assert_ne!(node_plane(a), node_plane(b));
        }
    }

    #[test]
    fn string_matrix_reproduces_eq_22_and_all_lengths_are_equal() {
        let r = Robot::paper();
        let s = r.string_vectors();
        for (k, &(a, b)) in CORRECTED_STRINGS.iter().enumerate() {
            assert!((s.column(k) - (r.node(a) - r.node(b))).norm() < 1e-15);
        }
        let expect = r.params().initial_string_length_m();
        for (k, len) in r.string_lengths_m().into_iter().enumerate() {
            assert!((len - s.column(k).norm()).abs() < 1e-15);
            assert!((len - expect).abs() < 1e-12, "{len} vs {expect}");
        }
    }

    #[test]
    fn corrected_table_is_the_derived_network_for_many_shapes() {
        let want = sorted(&CORRECTED_STRINGS);
        for &(d, l) in &[
            (0.2, 0.18),
            (0.09, 0.18),
            (0.15, 0.30),
            (0.3, 0.2),
            (0.12, 0.26),
        ] {
            let got = derive_strings(&table2_nodes(d, l)).expect("unambiguous");
            assert_eq!(got, want, "d={d} l={l}");
        }
    }

    #[test]
    fn paper_table1_is_wrong_as_printed() {
        let r = Robot::paper();
        let good = sorted(&CORRECTED_STRINGS);
        let bad: usize = PAPER_TABLE1_STRINGS
            .iter()
            .filter(|&&(a, b)| good.binary_search(&(a.min(b), a.max(b))).is_err())
            .count();
        assert_eq!(
            bad, 8,
            "eight Table 1 entries are not strings of the geometry"
        );
        assert_eq!(
            PAPER_TABLE1_STRINGS[1], PAPER_TABLE1_STRINGS[15],
            "S2 == S16"
        );
        // the bad entries are long: 232.8 mm instead of 134.9 mm
        let (a, b) = PAPER_TABLE1_STRINGS[0];
        assert!(((r.node(a) - r.node(b)).norm() - 0.232_809).abs() < 1e-5);
        // every kept entry is identical to the paper
        let kept = CORRECTED_STRINGS
            .iter()
            .zip(PAPER_TABLE1_STRINGS.iter())
            .filter(|(c, p)| c == p)
            .count();
        assert_eq!(kept, 16);
    }

    #[test]
    fn names_are_one_based() {
        assert_eq!(node_name(0), "n1");
        assert_eq!(node_name(11), "n12");
        assert_eq!(node_name(12), "n?");
        let r = Robot::paper();
        assert_eq!(r.node(11), Vec3::new(0.09, 0.0, -0.1));
        assert_eq!(r.node(12), Vec3::zeros());
        assert_eq!(r.node(usize::MAX), Vec3::zeros());
    }
}
