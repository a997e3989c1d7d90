//! The plant side: commands in, sensor frames and telemetry out.

use crate::wait::new_waitset;
use crate::{Endpoint, IpcConfig, IpcError, Rx, Service, Tx, WaitMode, Waiter};
use iceoryx2::prelude::WaitSet;
use sixbar_msgs::{ActuatorCommandFrame, PlantInfoFrame, SensorFrame, TelemetryFrame};

/// The plant process's ports.
pub struct PlantPorts {
    endpoint: Endpoint,
    /// Actuator commands from the firmware (check them with [`CommandGate`](crate::gate::CommandGate)).
    pub commands: Rx<ActuatorCommandFrame>,
    /// Sensor frames to the firmware.
    pub state: Tx<SensorFrame>,
    /// Ground truth to observers.
    pub telemetry: Tx<TelemetryFrame>,
    /// The plant's configuration, sent once ([`PlantPorts::publish_info`]).
    info: Tx<PlantInfoFrame>,
    waitset: WaitSet<Service>,
    session: u32,
}

impl PlantPorts {
    /// Opens the plant's node `sixbar-plant` and its ports. Refuses with
    /// [`IpcError::Occupied`] when another live process already publishes sensor frames on the
    /// instance: two plants would answer one firmware in turn, each a restart to it. The slot
    /// of a plant that died is freed first (dead-node cleanup), so a restarted plant takes over.
    pub fn open(config: &IpcConfig) -> Result<Self, IpcError> {
        let endpoint = Endpoint::open(config, "sixbar-plant")?;
        let state: Tx<SensorFrame> = endpoint.tx()?;
        state.ensure_sole_publisher(config, "plant")?;
        Ok(Self {
            commands: endpoint.rx()?,
            state,
            telemetry: endpoint.tx()?,
            info: endpoint.tx()?,
            waitset: new_waitset()?,
            session: crate::new_session_id(),
            endpoint,
        })
    }

    /// The node.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// This process's session id (in every frame header it sends).
    pub fn session(&self) -> u32 {
        self.session
    }

    /// Publishes the plant's configuration (its header gets this session). Call it once,
    /// before the first sensor frame: the service keeps it as history for every controller
    /// that connects later ([`PlantPorts::serve_late_joiners`] hands it over).
    pub fn publish_info(&self, info: &PlantInfoFrame) -> Result<(), IpcError> {
        let mut f = *info;
        f.header.session = self.session;
        self.info.send(&f).map(|_| ())
    }

    /// Delivers the configuration and the last sensor and telemetry frame (history) to
    /// subscribers that connected since the last send: a plant that waits for commands calls
    /// this while it waits, so that a (re)started firmware gets the plant's state at once. The
    /// configuration goes first, so a controller that has the plant's state has it too.
    pub fn serve_late_joiners(&self) -> Result<(), IpcError> {
        self.info.update_connections()?;
        self.state.update_connections()?;
        self.telemetry.update_connections()
    }

    /// Delivers the configuration to controllers that connected since the last call (cheap
    /// when none did): a plant on its real-time clock calls this before each sensor frame.
    pub fn serve_info(&self) -> Result<(), IpcError> {
        self.info.update_connections()
    }

    /// A waiter for command frames.
    pub fn command_waiter(&self, mode: WaitMode) -> Result<Waiter<'_>, IpcError> {
        Waiter::new(&self.commands, &self.waitset, mode)
    }
}
