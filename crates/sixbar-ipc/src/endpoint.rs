//! One iceoryx2 node per process, and the typed ports it opens.

use crate::{Channel, IpcConfig, IpcError, Service};
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    CallbackProgression, LogLevel, NodeName, ServiceName, SignalHandlingMode, ZeroCopySend,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use sixbar_msgs::{
    ActuatorCommandFrame, Frame, OperatorAckFrame, OperatorFrame, PlantInfoFrame, SensorFrame,
    TelemetryFrame,
};
use std::fmt::Debug;
use std::sync::Once;

/// Quality of service of one channel. Every process asks for the same values, so whoever comes
/// first creates the service and the others open it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Frames a subscriber can queue before the oldest is overwritten (safe overflow).
    pub buffer: usize,
    /// Frames a late subscriber receives on connection.
    pub history: usize,
    /// Publishers at once (a crashed one keeps its slot until dead-node cleanup).
    pub max_publishers: usize,
    /// Subscribers at once.
    pub max_subscribers: usize,
}

/// A frame type with its channel and quality of service.
pub trait Wire: Frame + ZeroCopySend + Debug + Send + 'static {
    /// The service it travels on.
    const CHANNEL: Channel;
    /// Its quality of service.
    const QOS: Qos;
}

impl Wire for ActuatorCommandFrame {
    const CHANNEL: Channel = Channel::Command;
    const QOS: Qos = Qos {
        buffer: 8,
        history: 0,
        max_publishers: 4,
        max_subscribers: 8,
    };
}

impl Wire for SensorFrame {
    const CHANNEL: Channel = Channel::State;
    const QOS: Qos = Qos {
        buffer: 8,
        history: 1,
        max_publishers: 4,
        max_subscribers: 8,
    };
}

impl Wire for TelemetryFrame {
    const CHANNEL: Channel = Channel::Telemetry;
    const QOS: Qos = Qos {
        buffer: 64,
        history: 1,
        max_publishers: 4,
        max_subscribers: 8,
    };
}

impl Wire for OperatorFrame {
    const CHANNEL: Channel = Channel::Operator;
    const QOS: Qos = Qos {
        buffer: 16,
        history: 0,
        max_publishers: 8,
        max_subscribers: 4,
    };
}

impl Wire for PlantInfoFrame {
    const CHANNEL: Channel = Channel::PlantInfo;
    // sent once; the history hands it to every subscriber that connects later
    const QOS: Qos = Qos {
        buffer: 2,
        history: 1,
        max_publishers: 4,
        max_subscribers: 8,
    };
}

impl Wire for OperatorAckFrame {
    const CHANNEL: Channel = Channel::OperatorAck;
    // one publisher (the firmware; a crashed one keeps its slot until cleanup), a subscriber per
    // `sixbar ctl` in flight (the operator service takes 8 of them at once) and observers; no
    // history: a ctl subscribes before it sends, so its answer cannot come before it
    const QOS: Qos = Qos {
        buffer: 16,
        history: 0,
        max_publishers: 4,
        max_subscribers: 12,
    };
}

/// The publish-subscribe service of `T` and its event service of the same name.
type Services<T> = (
    publish_subscribe::PortFactory<Service, T, ()>,
    event::PortFactory<Service>,
);

/// Nodes per service: the plant, the firmware, a restarted one of each before cleanup, and
/// observers.
const MAX_NODES: usize = 16;

pub(crate) fn init_logging() {
    static ONCE: Once = Once::new();
    // iceoryx2 warns on the console about every peer that vanished; a survivor of a crash
    // handles that itself. `IOX2_LOG_LEVEL=info` (or debug, trace) brings them back.
    ONCE.call_once(|| iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Error));
}

/// A process's iceoryx2 node for one instance.
///
/// Signal handling of iceoryx2 is disabled: the process installs its own SIGINT/SIGTERM
/// handler (see [`crate::cleanup::termination_flag`]) and leaves its loops cleanly so that
/// every destructor runs and the shared memory is released.
pub struct Endpoint {
    node: Node<Service>,
    config: IpcConfig,
}

impl Debug for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Endpoint")
            .field("config", &self.config)
            .field("node", &self.node.name())
            .finish()
    }
}

impl Endpoint {
    /// Creates the node `role` (e.g. `sixbar-plant`). iceoryx2 removes the stale resources of
    /// dead nodes on creation.
    pub fn open(config: &IpcConfig, role: &str) -> Result<Self, IpcError> {
        init_logging();
        let iox = config.iceoryx2_config()?;
        let name = NodeName::new(role)
            .map_err(|e| IpcError::iox(format!("node name {role:?}"), format!("{e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&iox)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Service>()
            .map_err(|e| IpcError::iox("creating the node", e))?;
        Ok(Self {
            node,
            config: config.clone(),
        })
    }

    /// The configuration this endpoint was opened with.
    pub fn config(&self) -> &IpcConfig {
        &self.config
    }

    /// The iceoryx2 node.
    pub fn node(&self) -> &Node<Service> {
        &self.node
    }

    fn service_name<T: Wire>(&self) -> Result<ServiceName, IpcError> {
        let s = self.config.service_name(T::CHANNEL);
        ServiceName::new(&s)
            .map_err(|e| IpcError::iox(format!("service name {s:?}"), format!("{e:?}")))
    }

    fn services<T: Wire>(&self) -> Result<Services<T>, IpcError> {
        let name = self.service_name::<T>()?;
        let q = T::QOS;
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(q.buffer)
            .history_size(q.history)
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| IpcError::iox(format!("opening publish-subscribe service {name}"), e))?;
        let events = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(q.max_publishers + 2)
            .max_listeners(q.max_subscribers + 2)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| IpcError::iox(format!("opening event service {name}"), e))?;
        Ok((pubsub, events))
    }

    /// A publisher of `T` with its notifier.
    pub fn tx<T: Wire>(&self) -> Result<Tx<T>, IpcError> {
        let (pubsub, events) = self.services::<T>()?;
        let publisher = pubsub
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| IpcError::iox(format!("creating a {} publisher", T::CHANNEL.name()), e))?;
        let notifier = events
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::iox(format!("creating a {} notifier", T::CHANNEL.name()), e))?;
        Ok(Tx {
            publisher,
            notifier,
            _pubsub: pubsub,
            _events: events,
        })
    }

    /// A subscriber of `T` with its listener.
    pub fn rx<T: Wire>(&self) -> Result<Rx<T>, IpcError> {
        let (pubsub, events) = self.services::<T>()?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(T::QOS.buffer)
            .create()
            .map_err(|e| {
                IpcError::iox(format!("creating a {} subscriber", T::CHANNEL.name()), e)
            })?;
        let listener = events
            .listener_builder()
            .create()
            .map_err(|e| IpcError::iox(format!("creating a {} listener", T::CHANNEL.name()), e))?;
        Ok(Rx {
            subscriber,
            listener,
            _pubsub: pubsub,
            _events: events,
        })
    }

    /// Removes the stale resources of dead nodes (of any instance with this prefix). Returns
    /// how many dead nodes were cleaned up.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    /// The number of alive and dead nodes under this prefix.
    pub fn count_nodes(&self) -> Result<(usize, usize), IpcError> {
        count_nodes(&self.config)
    }
}

/// The number of alive and dead nodes under `config`'s prefix (without creating a node).
pub fn count_nodes(config: &IpcConfig) -> Result<(usize, usize), IpcError> {
    let iox = config.iceoryx2_config()?;
    let (mut alive, mut dead) = (0, 0);
    Node::<Service>::list(&iox, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::iox("listing nodes", e))?;
    Ok((alive, dead))
}

/// Publishes frames of one type and wakes the subscribers' listeners.
pub struct Tx<T: Wire> {
    publisher: Publisher<Service, T, ()>,
    notifier: Notifier<Service>,
    _pubsub: publish_subscribe::PortFactory<Service, T, ()>,
    _events: event::PortFactory<Service>,
}

impl<T: Wire> Tx<T> {
    /// Publishers on this channel now, this one included (a crashed process keeps its slot
    /// until dead-node cleanup).
    pub fn publishers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory;
        self._pubsub.dynamic_config().number_of_publishers()
    }

    /// Refuses with [`IpcError::Occupied`] (`role` on `config`'s instance) when another live
    /// process publishes on this channel too. A dead process's slot is freed first (dead-node
    /// cleanup), so a restarted process takes over from one that crashed.
    pub fn ensure_sole_publisher(
        &self,
        config: &IpcConfig,
        role: &'static str,
    ) -> Result<(), IpcError> {
        if self.publishers() > 1 {
            crate::cleanup::cleanup_dead_nodes(config)?;
            if self.publishers() > 1 {
                return Err(IpcError::Occupied {
                    instance: config.instance().to_string(),
                    role,
                });
            }
        }
        Ok(())
    }

    /// Writes `frame` into shared memory, delivers it and notifies. Returns the number of
    /// subscribers it was delivered to.
    pub fn send(&self, frame: &T) -> Result<usize, IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::iox("loaning a sample", e))?;
        let delivered = sample
            .write_payload(*frame)
            .send()
            .map_err(|e| IpcError::iox("sending a sample", e))?;
        self.notifier
            .notify()
            .map_err(|e| IpcError::iox("notifying", e))?;
        Ok(delivered)
    }

    /// Delivers history to subscribers that connected since the last send.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| IpcError::iox("updating connections", e))
    }
}

/// Receives frames of one type; its listener wakes a [`Waiter`](crate::Waiter).
pub struct Rx<T: Wire> {
    subscriber: Subscriber<Service, T, ()>,
    listener: Listener<Service>,
    _pubsub: publish_subscribe::PortFactory<Service, T, ()>,
    _events: event::PortFactory<Service>,
}

impl<T: Wire> Rx<T> {
    /// Publishers on this channel now (a crashed process keeps its slot until dead-node
    /// cleanup).
    pub fn publishers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory;
        self._pubsub.dynamic_config().number_of_publishers()
    }

    /// The oldest unread frame, if any (copied out of shared memory; every bit pattern of a
    /// frame is a valid value, so a corrupt sender cannot cause undefined behaviour here).
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| IpcError::iox("receiving a sample", e))?;
        Ok(sample.map(|s| *s.payload()))
    }

    /// Reads every unread frame and returns the newest.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        while let Some(f) = self.try_recv()? {
            last = Some(f);
        }
        Ok(last)
    }

    /// Consumes pending notifications (call before draining the frames).
    pub fn clear_events(&self) -> Result<(), IpcError> {
        self.listener
            .try_wait(|_| {})
            .map_err(|e| IpcError::iox("consuming events", e))?;
        Ok(())
    }

    /// The listener that the publisher's notifier wakes.
    pub fn listener(&self) -> &Listener<Service> {
        &self.listener
    }
}
