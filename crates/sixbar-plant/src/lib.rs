//! The plant: a multibody simulation of the six-bar tensegrity robot that stands in for the
//! paper's MSC ADAMS model (section 3, Tables 2-3).
//!
//! * [`Plant`]: the robot of a [`sixbar_model::Robot`] as six actuated uniform rods, 24
//!   spring-damper strings of the corrected network, ground and bar-bar contact with friction,
//!   gravity; fixed-step, deterministic ([`world`] has the formulation).
//! * [`Plant::settle`]: relaxes the Table 2 pose (not an equilibrium with Table 3) and puts it
//!   down on a chosen hull face; [`SettleReport`] tells what it became.
//! * [`Plant::readings`]: what the sensors see, as the HAL's [`BankReadings`];
//!   [`Plant::snapshot`]: the ground truth ([`Snapshot`]).
//! * [`PlantBank`]: the plant behind the HAL's [`ActuatorBank`] for in-process lockstep, and
//!   [`run_lockstep`], the one loop that `sixbar simulate` and the two-process demo share.
//! * [`metrics`]: the locomotion metrics of section 3.2; [`trajectory`]: the CSV writer;
//!   [`ensemble`]: perturbed robots and spreads for sensitivity and convergence studies.
//!
//! Units are SI; world `z` is up and the ground is the plane `z = 0`. Node indices are 0-based
//! (`n1` is index 0) as everywhere in code; user-facing text uses the paper's 1-based names.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod config;
pub mod ensemble;
mod imu;
mod lockstep;
pub mod metrics;
mod plant;
pub mod trajectory;
pub mod world;

pub use config::{
    ActuatorParams, ContactParams, FrictionParams, PlantConfig, PreloadPose, StringLaw,
};
pub use lockstep::{LockstepSummary, PlantBank, run_lockstep};
pub use plant::{DEFAULT_REST_FACE, Plant, SettleReport, Snapshot};

use sixbar_hal::ErrorKind;

/// Why a plant could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The robot parameters are invalid.
    #[error("invalid robot parameters: {0}")]
    Robot(#[from] sixbar_model::ParamError),
    /// A configuration field is invalid.
    #[error("invalid plant configuration: `{field}` = {}: {reason}", sixbar_model::MessageNumber(*.value))]
    Config {
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
        /// What is required.
        reason: &'static str,
    },
    /// The requested resting face is not a face of the convex hull.
    #[error("{}{} is not a face of the convex hull{}; valid faces: {}",
        if *.default { "the default rest face " } else { "" },
        face_name(.face),
        if *.default { " of this robot (choose one with --rest-face)" } else { "" },
        .valid.iter().map(face_name).collect::<Vec<_>>().join(" "))]
    UnknownRestFace {
        /// The requested nodes (0-based).
        face: [usize; 3],
        /// No face was asked for: `face` is [`DEFAULT_REST_FACE`].
        default: bool,
        /// The hull's faces (0-based, each sorted).
        valid: Vec<[usize; 3]>,
    },
    /// The requested resting face is a face of the Table 2 hull but not of the self-stressed
    /// form that cables prestressed in it contract the robot to before it is put down, so the
    /// robot could not rest on it.
    #[error("{} is not a face of the self-stressed form the robot contracts to before it is put \
             down (its strings are prestressed in that form: --preload-pose self-stressed, the \
             default for tension-only strings); its faces: {}",
        face_name(.face),
        .valid.iter().map(face_name).collect::<Vec<_>>().join(" "))]
    RestFaceNotOnRelaxedForm {
        /// The requested nodes (0-based).
        face: [usize; 3],
        /// The self-stressed form's faces (0-based, each sorted).
        valid: Vec<[usize; 3]>,
    },
    /// The node set has no proper convex hull (degenerate geometry).
    #[error("the robot's nodes have no proper convex hull (degenerate geometry)")]
    DegenerateHull,
    /// Inconsistent topology or initial state of a [`world::World`].
    #[error("invalid world: {0}")]
    Topology(&'static str),
}

/// A face as the paper's 1-based names, e.g. `n5,n11,n12`.
pub fn face_name(face: &[usize; 3]) -> String {
    let mut f = *face;
    f.sort_unstable();
    f.iter()
        .map(|&i| {
            if i < 12 {
                sixbar_model::node_name(i).to_string()
            } else {
                format!("n{}", i + 1)
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Why a command was refused (nothing of it was applied).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("command for bar L{} refused: target {target_m} m {reason}", .bar + 1)]
pub struct CommandRejected {
    /// Bar index (0-based; `L1` is 0).
    pub bar: usize,
    /// The refused target (m).
    pub target_m: f32,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl sixbar_hal::Error for CommandRejected {
    fn kind(&self) -> ErrorKind {
        ErrorKind::InvalidCommand
    }
}
