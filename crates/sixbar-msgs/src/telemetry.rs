//! The telemetry frame: plant -> observers, the simulator's ground truth.

use crate::{
    BAR_COUNT, Frame, FrameKind, Header, NODE_COUNT, PlantFlags, RejectionCounters, STRING_COUNT,
    assert_layout,
};

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Ground truth of one control period, for observers (CLI, recorder, Python). 1384 bytes.
///
/// Values are `f64` as the simulator computes them, so an observer sees exactly what the
/// in-process run sees. Positions are world coordinates (metres), z up, ground at z = 0.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::TelemetryFrame")
)]
#[repr(C)]
pub struct TelemetryFrame {
    /// Kind [`FrameKind::Telemetry`]; `session` is the plant's.
    pub header: Header,
    /// Plant (simulated) time (microseconds).
    pub time_us: u64,
    /// `header.sequence` of the last command applied (0: none yet).
    pub answers_sequence: u64,
    /// Command frames applied since the plant started.
    pub commands_applied: u64,
    /// Node positions `n1..n12` (metres), the columns of the node matrix (eq. 7-8).
    pub node_position_m: [[f64; 3]; NODE_COUNT],
    /// Node velocities (m/s).
    pub node_velocity_m_s: [[f64; 3]; NODE_COUNT],
    /// Centre of mass (metres).
    pub center_of_mass_m: [f64; 3],
    /// Centre-of-mass velocity (m/s).
    pub center_of_mass_velocity_m_s: [f64; 3],
    /// Bar lengths `L1..L6`, end cap to end cap (metres).
    pub bar_length_m: [f64; BAR_COUNT],
    /// Actuator (element) force of each bar (newtons, positive pushes the ends apart).
    pub actuator_force_n: [f64; BAR_COUNT],
    /// Tension of each string `S1..S24` (newtons).
    pub string_tension_n: [f64; STRING_COUNT],
    /// Ground normal force on each node (newtons).
    pub contact_normal_n: [f64; NODE_COUNT],
    /// Ground friction force on each node (newtons, world frame).
    pub contact_friction_n: [[f64; 3]; NODE_COUNT],
    /// Kinetic energy (joules).
    pub kinetic_energy_j: f64,
    /// Potential energy: gravity, strings and contacts (joules).
    pub potential_energy_j: f64,
    /// Command frames rejected since the plant started, by reason.
    pub rejections: RejectionCounters,
    /// Ground contact: bit `i` set when node `n_{i+1}` touches the ground.
    pub ground_contact: u16,
    /// Zero.
    pub reserved: u16,
    /// [`PlantFlags`] bits.
    pub flags: u32,
}

assert_layout!(TelemetryFrame, size = 1384, align = 8, {
    header @ 0, time_us @ 16, answers_sequence @ 24, commands_applied @ 32, node_position_m @ 40,
    node_velocity_m_s @ 328, center_of_mass_m @ 616, center_of_mass_velocity_m_s @ 640,
    bar_length_m @ 664, actuator_force_n @ 712, string_tension_n @ 760, contact_normal_n @ 952,
    contact_friction_n @ 1048, kinetic_energy_j @ 1336, potential_energy_j @ 1344,
    rejections @ 1352, ground_contact @ 1376, reserved @ 1378, flags @ 1380,
});

impl TelemetryFrame {
    /// An all-zero frame with a valid header, to be filled in.
    pub const fn new(session: u32, sequence: u64) -> Self {
        Self {
            header: Header::new(FrameKind::Telemetry, session, sequence),
            time_us: 0,
            answers_sequence: 0,
            commands_applied: 0,
            node_position_m: [[0.0; 3]; NODE_COUNT],
            node_velocity_m_s: [[0.0; 3]; NODE_COUNT],
            center_of_mass_m: [0.0; 3],
            center_of_mass_velocity_m_s: [0.0; 3],
            bar_length_m: [0.0; BAR_COUNT],
            actuator_force_n: [0.0; BAR_COUNT],
            string_tension_n: [0.0; STRING_COUNT],
            contact_normal_n: [0.0; NODE_COUNT],
            contact_friction_n: [[0.0; 3]; NODE_COUNT],
            kinetic_energy_j: 0.0,
            potential_energy_j: 0.0,
            rejections: RejectionCounters::ZERO,
            ground_contact: 0,
            reserved: 0,
            flags: 0,
        }
    }

    /// The plant flags.
    pub const fn flags(&self) -> PlantFlags {
        PlantFlags(self.flags)
    }
}

impl Frame for TelemetryFrame {
    const KIND: FrameKind = FrameKind::Telemetry;
    const TYPE_NAME: &'static str = "sixbar::TelemetryFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}
