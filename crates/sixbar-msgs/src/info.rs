//! The plant's configuration frame: plant -> controllers, published once when the plant
//! starts and kept in the service's history, so that a controller that connects later can
//! check its own control period and stroke against the plant's before it sends a command.

use crate::{Frame, FrameKind, Header, PlantFlags, assert_layout};

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// What a controller must agree on with the plant (plant -> controllers). 72 bytes.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(iceoryx2_bb_derive_macros::ZeroCopySend),
    type_name("sixbar::PlantInfoFrame")
)]
#[repr(C)]
pub struct PlantInfoFrame {
    /// Kind [`FrameKind::PlantInfo`]; `session` is the plant's, as in its sensor frames.
    pub header: Header,
    /// The control period the plant accepts commands for (microseconds).
    pub period_us: u32,
    /// The physics step (nanoseconds; a whole fraction of the period).
    pub physics_step_ns: u32,
    /// Shortest bar length the actuators reach (metres, Table 3: 0.18).
    pub retracted_length_m: f64,
    /// Longest bar length (metres, Table 3: 0.26).
    pub extended_length_m: f64,
    /// How far outside the stroke a target may lie and still be accepted, clamped (metres).
    pub command_tolerance_m: f64,
    /// The actuators' speed limit (m/s).
    pub max_speed_m_per_s: f64,
    /// The actuators' force limit (newtons).
    pub max_force_n: f64,
    /// [`PlantFlags`] bits that describe the configuration: only [`PlantFlags::LOCKSTEP`].
    pub flags: u32,
    /// A digest of the plant's model settings (robot parameters, step, strings, contacts,
    /// friction, resting face), for a controller built from the same options to compare with
    /// its own (`sixbar_firmware::options::model_digest`); 0: not given (an older plant, or a
    /// test double). Once `reserved`, always zero.
    pub model_digest: u32,
}

assert_layout!(PlantInfoFrame, size = 72, align = 8, {
    header @ 0, period_us @ 16, physics_step_ns @ 20, retracted_length_m @ 24,
    extended_length_m @ 32, command_tolerance_m @ 40, max_speed_m_per_s @ 48, max_force_n @ 56,
    flags @ 64, model_digest @ 68,
});

/// A controller setting that does not fit the plant (see [`PlantInfoFrame::mismatch`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlantMismatch {
    /// The control periods differ: the plant would reject every command.
    Period {
        /// The plant's (microseconds).
        plant_us: u32,
        /// The controller's (microseconds).
        controller_us: u32,
    },
    /// The controller may command lengths outside the plant's stroke (with its tolerance).
    Stroke {
        /// The plant's stroke (metres).
        plant_m: (f64, f64),
        /// The controller's (metres, as it commands them).
        controller_m: (f32, f32),
    },
    /// The controller waits for an answer to every command, but the plant runs on its own
    /// real-time clock.
    LockstepAgainstRealtime,
    /// The plant's model settings differ from those the controller describes in its
    /// recording ([`PlantInfoFrame::model_digest`] against the controller's).
    Model {
        /// The plant's digest.
        plant_digest: u32,
        /// The controller's.
        controller_digest: u32,
    },
}

impl core::fmt::Display for PlantMismatch {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::Period {
                plant_us,
                controller_us,
            } => write!(
                f,
                "the plant runs a {plant_us} us control period and this controller \
                 {controller_us} us: the plant would reject every command (give both the same \
                 --period-us)"
            ),
            Self::Stroke {
                plant_m,
                controller_m,
            } => write!(
                f,
                "the plant's bars stroke {}-{} m and this controller commands {}-{} m: the \
                 plant would reject the targets outside its stroke (give both the same --robot, \
                 or keep --min-length-m/--max-length-m within the plant's)",
                plant_m.0, plant_m.1, controller_m.0, controller_m.1
            ),
            Self::LockstepAgainstRealtime => write!(
                f,
                "the plant runs on its real-time clock and this controller in lockstep (give \
                 both the same --clock)"
            ),
            Self::Model {
                plant_digest,
                controller_digest,
            } => write!(
                f,
                "the plant runs another model than this firmware's plant-model options \
                 (--robot, --dt, --string-law, --preload-pose, --rest-face, \
                 --friction-direction; model digest {plant_digest:08x} against \
                 {controller_digest:08x}): the recording's header would describe the wrong \
                 plant; give the firmware the options the plant was started with"
            ),
        }
    }
}

impl PlantInfoFrame {
    /// The frame of a plant; `lockstep`: it advances one period per command.
    #[allow(clippy::too_many_arguments)]
    pub const fn new(
        session: u32,
        period_us: u32,
        physics_step_ns: u32,
        stroke_m: (f64, f64),
        command_tolerance_m: f64,
        max_speed_m_per_s: f64,
        max_force_n: f64,
        lockstep: bool,
    ) -> Self {
        Self {
            header: Header::new(FrameKind::PlantInfo, session, 1),
            period_us,
            physics_step_ns,
            retracted_length_m: stroke_m.0,
            extended_length_m: stroke_m.1,
            command_tolerance_m,
            max_speed_m_per_s,
            max_force_n,
            flags: if lockstep { PlantFlags::LOCKSTEP } else { 0 },
            model_digest: 0,
        }
    }

    /// The same frame with the digest of the plant's model settings (nonzero).
    pub const fn with_model_digest(mut self, digest: u32) -> Self {
        self.model_digest = digest;
        self
    }

    /// Whether the plant advances one control period per command.
    pub const fn lockstep(&self) -> bool {
        PlantFlags(self.flags).has(PlantFlags::LOCKSTEP)
    }

    /// The first reason why a controller with this period (microseconds), commanded stroke
    /// (metres, as [`CommandLimits`](crate::CommandLimits) has it) and pacing cannot drive this
    /// plant, or `None` when it can. The stroke check allows the plant's command tolerance;
    /// a narrower stroke than the plant's is fine.
    pub fn mismatch(
        &self,
        period_us: u32,
        stroke_m: (f32, f32),
        lockstep: bool,
    ) -> Option<PlantMismatch> {
        if period_us != self.period_us {
            return Some(PlantMismatch::Period {
                plant_us: self.period_us,
                controller_us: period_us,
            });
        }
        let (lo, hi) = (f64::from(stroke_m.0), f64::from(stroke_m.1));
        let tol = self.command_tolerance_m.max(0.0);
        // NaN on either side is a mismatch: every comparison below is written to fail on it
        let within =
            lo >= self.retracted_length_m - tol && hi <= self.extended_length_m + tol && lo <= hi;
        if !within {
            return Some(PlantMismatch::Stroke {
                plant_m: (self.retracted_length_m, self.extended_length_m),
                controller_m: stroke_m,
            });
        }
        if lockstep && !self.lockstep() {
            return Some(PlantMismatch::LockstepAgainstRealtime);
        }
        None
    }
}

impl Frame for PlantInfoFrame {
    const KIND: FrameKind = FrameKind::PlantInfo;
    const TYPE_NAME: &'static str = "sixbar::PlantInfoFrame";
    fn header(&self) -> &Header {
        &self.header
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    fn paper(lockstep: bool) -> PlantInfoFrame {
        PlantInfoFrame::new(7, 1000, 125_000, (0.18, 0.26), 1e-4, 0.05, 400.0, lockstep)
    }

    #[test]
    fn a_controller_of_the_same_setup_fits() {
        let p = paper(true);
        assert_eq!(p.header.check(FrameKind::PlantInfo), Ok(()));
        assert_eq!(p.mismatch(1000, (0.18, 0.26), true), None);
        // a narrower stroke, or one within the tolerance, fits too
        assert_eq!(p.mismatch(1000, (0.19, 0.25), true), None);
        assert_eq!(p.mismatch(1000, (0.17995, 0.26005), true), None);
        // a real-time controller may drive a lockstep plant (one period per command)
        assert_eq!(p.mismatch(1000, (0.18, 0.26), false), None);
        assert_eq!(paper(false).mismatch(1000, (0.18, 0.26), false), None);
    }

    #[test]
    fn each_mismatch_is_named() {
        let p = paper(true);
        assert_eq!(
            p.mismatch(500, (0.18, 0.26), true),
            Some(PlantMismatch::Period {
                plant_us: 1000,
                controller_us: 500
            })
        );
        let wide = p.mismatch(1000, (0.18, 0.30), true).unwrap();
        assert!(matches!(wide, PlantMismatch::Stroke { .. }), "{wide:?}");
        let msg = std::format!("{wide}");
        assert!(
            msg.contains("0.18-0.26 m") && msg.contains("0.18-0.3 m"),
            "{msg}"
        );
        // the values as the controller has them, not rounded until both sides look alike
        let close = std::format!("{}", p.mismatch(1000, (0.179_85, 0.26), true).unwrap());
        assert!(close.contains("commands 0.17985-0.26 m"), "{close}");
        assert!(p.mismatch(1000, (0.17, 0.26), true).is_some());
        assert!(p.mismatch(1000, (f32::NAN, 0.26), true).is_some());
        assert!(p.mismatch(1000, (0.18, f32::NAN), true).is_some());
        assert!(p.mismatch(1000, (0.25, 0.19), true).is_some());
        assert_eq!(
            paper(false).mismatch(1000, (0.18, 0.26), true),
            Some(PlantMismatch::LockstepAgainstRealtime)
        );
    }
}
