//! The six-bar tensegrity robot of the reference paper, as data.
//!
//! * [`RobotParams`]: the parameters of Table 3 (SI units), with the paper's values as `Default`.
//! * [`Robot`]: the node matrix `N` (eq. 1-8, Table 2), the bar connection matrix `C_R`
//!   (eq. 9-21) and the string connection matrix `C_S` (eq. 22-23), the latter *derived* from the
//!   geometry because the paper's Table 1 and eq. (23) are wrong (see `docs/paper-errata.md`).
//!
//! Node indices are 0-based in code; the paper's names are 1-based (`n1` is index 0), and bar
//! `L_i` joins nodes `n_{2i-1}` and `n_{2i}` (eq. 9), i.e. indices `2i-2` and `2i-1`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod hull;
mod params;
mod robot;

pub use params::{MessageNumber, ParamError, PreloadPose, RobotParams, StringLaw};
pub use robot::{
    BAR_COUNT, BARS, CORRECTED_STRINGS, NODE_COUNT, PAPER_TABLE1_STRINGS, Robot, STRING_COUNT,
    derive_strings, node_name, node_plane, node_position, table2_nodes,
};

/// 3 x 12 node matrix (metres), columns are nodes `n1..n12` (eq. 7-8).
pub type NodeMatrix = nalgebra::SMatrix<f64, 3, NODE_COUNT>;
/// 6 x 12 bar connection matrix `C_R` (eq. 21): row `i` has -1 at the bar's start node, +1 at its end.
pub type BarConnection = nalgebra::SMatrix<f64, BAR_COUNT, NODE_COUNT>;
/// 24 x 12 string connection matrix `C_S` (eq. 22): row `k` has +1 at the string's start node, -1 at its end.
pub type StringConnection = nalgebra::SMatrix<f64, STRING_COUNT, NODE_COUNT>;
/// A 3-vector in metres (or m/s, N, depending on context).
pub type Vec3 = nalgebra::Vector3<f64>;
