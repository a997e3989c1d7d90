//! The sixbar frames over iceoryx2 0.10 shared memory.
//!
//! One publish-subscribe service per direction, each paired with an event service of the same
//! name so that a waiting side can block in a [`WaitSet`](iceoryx2::prelude::WaitSet) instead
//! of spinning (or spin on purpose, [`WaitMode::BusyPoll`], for latency work, or briefly first,
//! [`WaitMode::Hybrid`], what the processes do by default):
//!
//! | service name | payload | publisher -> subscribers |
//! | --- | --- | --- |
//! | `sixbar/<instance>/command` | [`ActuatorCommandFrame`] | firmware -> plant (and observers) |
//! | `sixbar/<instance>/state` | [`SensorFrame`] | plant -> firmware |
//! | `sixbar/<instance>/telemetry` | [`TelemetryFrame`] | plant -> observers |
//! | `sixbar/<instance>/operator` | [`OperatorFrame`] | `sixbar ctl` -> firmware |
//! | `sixbar/<instance>/plant_info` | [`PlantInfoFrame`] | plant -> controllers (once, kept as history) |
//! | `sixbar/<instance>/operator_ack` | [`OperatorAckFrame`] | firmware -> `sixbar ctl` (one per operator frame) |
//!
//! * [`IpcConfig`]: the instance name (every service name carries it) and the iceoryx2 file
//!   prefix, so that parallel runs never see each other.
//! * [`Endpoint`]: one iceoryx2 node per process; it opens [`Tx`] (publisher + notifier) and
//!   [`Rx`] (subscriber + listener) for any [`Wire`] frame type.
//! * [`Waiter`]: waits for the next frame of one [`Rx`], in a WaitSet or by busy polling.
//! * [`bank::IpcBank`]: the firmware side as a HAL [`ActuatorBank`](sixbar_hal::ActuatorBank),
//!   indistinguishable for the controller from the mock or the in-process plant.
//! * [`PlantPorts`] and [`gate::CommandGate`]: the plant side and its checks of incoming commands.
//! * [`cleanup`]: SIGINT/SIGTERM handling, dead-node cleanup and a check for leftover files.
//! * [`rt`]: absolute-deadline pacing on the monotonic clock, latency percentiles.
//!
//! Examples: `publisher` and `subscriber` (one frame type, one direction), and
//! `own_controller` (a controller of your own driving `sixbar plant` through the bank).

pub mod bank;
pub mod cleanup;
mod config;
mod endpoint;
pub mod gate;
mod plant_ports;
pub mod rt;
mod wait;

pub use config::{ConfigError, DEFAULT_PREFIX, InstanceName, IpcConfig, PREFIX_ENV};
pub use endpoint::{Endpoint, Qos, Rx, Tx, Wire, count_nodes};
pub use plant_ports::PlantPorts;
pub use wait::{HYBRID_SPIN, WaitMode, Waiter, new_waitset};

pub use iceoryx2;
pub use sixbar_hal::{ActuatorBank, BankCommand, BankReadings};
pub use sixbar_msgs::{
    ActuatorCommandFrame, OperatorAckFrame, OperatorFrame, PlantInfoFrame, PlantMismatch,
    SensorFrame, TelemetryFrame,
};

/// The iceoryx2 service flavour used throughout: inter-process, single-threaded ports.
pub type Service = iceoryx2::service::ipc::Service;

/// Which service a frame type travels on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Channel {
    /// Actuator commands, firmware -> plant.
    Command,
    /// Sensor frames, plant -> firmware.
    State,
    /// Ground-truth telemetry, plant -> observers.
    Telemetry,
    /// Operator commands -> firmware.
    Operator,
    /// The plant's configuration, plant -> controllers.
    PlantInfo,
    /// The firmware's acknowledgements of operator commands -> operators.
    OperatorAck,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Self; 6] = [
        Self::Command,
        Self::State,
        Self::Telemetry,
        Self::Operator,
        Self::PlantInfo,
        Self::OperatorAck,
    ];

    /// The last element of the service name.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Command => "command",
            Self::State => "state",
            Self::Telemetry => "telemetry",
            Self::Operator => "operator",
            Self::PlantInfo => "plant_info",
            Self::OperatorAck => "operator_ack",
        }
    }
}

/// What can go wrong in the transport.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// An iceoryx2 call failed.
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx {
        /// What was being done.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Bad instance name or prefix.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The peer did not answer in time.
    #[error("no answer within {0:?}")]
    Timeout(std::time::Duration),
    /// SIGINT or SIGTERM arrived while waiting.
    #[error("interrupted by a termination request")]
    Terminated,
    /// The controller's settings do not fit the plant's (from its [`PlantInfoFrame`]).
    #[error("{0}")]
    Mismatch(PlantMismatch),
    /// Another live process already serves this role on the instance (a second plant).
    #[error(
        "instance {instance:?} already has a {role} (another live process publishes its frames): \
         stop it, or use another --instance"
    )]
    Occupied {
        /// The instance name.
        instance: String,
        /// The role, e.g. `plant`.
        role: &'static str,
    },
}

impl IpcError {
    pub(crate) fn iox(what: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Self::Iceoryx {
            what: what.into(),
            detail: e.to_string(),
        }
    }
}

/// A session id for this process run: nonzero, and different for every run in practice (process
/// id mixed with the clock), so a peer can tell a restarted process from the old one.
pub fn new_session_id() -> u32 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    // FNV-1a over pid and time
    let mut h: u32 = 0x811c_9dc5;
    for b in u64::from(std::process::id())
        .to_le_bytes()
        .into_iter()
        .chain((nanos as u64).to_le_bytes())
    {
        h = (h ^ u32::from(b)).wrapping_mul(0x0100_0193);
    }
    h.max(1)
}
