//! Round trips across two processes: the real sixbar path and its baselines, side by side.
//!
//! Every case has the same layout: this process ("ping", the firmware side) sends a 64-byte
//! message (the size of an [`ActuatorCommandFrame`]) and waits for a 144-byte answer (a
//! [`SensorFrame`]) from an echo process ("pong", the plant side) that this process spawns
//! (`sixbar bench --role echo`, see [`Launcher`]); one round trip is timed from before the send
//! to after the answer has been received and checked. Crossbeam is the exception: its echo
//! is a thread of this process (a channel does not cross processes).
//!
//! | case | ping side | echo side |
//! | --- | --- | --- |
//! | `sixbar-*` | `IpcBank::command` + `IpcBank::read` (lockstep), real frames | `PlantPorts` + `CommandGate` + `SensorFrame` |
//! | `iceoryx2-raw-*` | bare `[u8; 64]` publisher, `[u8; 144]` subscriber | the mirror |
//! | `uds-*` | `UnixDatagram` | `UnixDatagram` |
//! | `udp-*` | `UdpSocket` on 127.0.0.1 | `UdpSocket` on 127.0.0.1 |
//! | `crossbeam-*` | bounded(1) channels to a thread | a thread |
//!
//! Waiting: `busy-poll` spins on a non-blocking receive on both sides (each side burns a
//! core); `waitset` (iceoryx2: the listener in a WaitSet, woken by the peer's notifier) and
//! `blocking` (sockets: blocking `recv`; crossbeam: blocking `recv`) sleep in the kernel.
//! The sixbar publisher notifies after every frame in both modes (`sixbar_ipc::Tx::send`);
//! the raw iceoryx2 baseline notifies only in `waitset` mode, as iceoryx2's own
//! publish-subscribe benchmark does not notify at all.
//!
//! Every iceoryx2 case runs under its own file prefix (and instance name), so parallel runs
//! never meet, and removes what it created afterwards.

use crate::BenchError;
use crate::affinity::{MaskGuard, pin, pin_current};
use crate::stats::{latency_histogram, record};
use hdrhistogram::Histogram;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{
    CallbackProgression, NodeName, ServiceName, SignalHandlingMode, WaitSet, WaitSetBuilder,
};
use serde::{Deserialize, Serialize};
use sixbar_hal::{ActuatorBank, BankCommand, BankReadings};
use sixbar_ipc::bank::{BankOptions, FirmwarePorts, Pacing};
use sixbar_ipc::cleanup::{leftover_files, remove_domain_if_idle, terminate, termination_flag};
use sixbar_ipc::gate::CommandGate;
use sixbar_ipc::{IpcConfig, PlantPorts, Service, WaitMode};
use sixbar_msgs::{ActuatorCommandFrame, CommandLimits, CommandMode, PlantInfoFrame, SensorFrame};
use std::io::{self, BufRead, BufReader, Write};
use std::net::UdpSocket;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Bytes sent by the ping side: an actuator command frame.
pub const PING_BYTES: usize = size_of::<ActuatorCommandFrame>();
/// Bytes answered by the echo side: a sensor frame.
pub const PONG_BYTES: usize = size_of::<SensorFrame>();

type Ping = [u8; PING_BYTES];
type Pong = [u8; PONG_BYTES];

/// The sequence number that asks a baseline echo to exit.
const STOP: u64 = u64::MAX;
/// Round trips of the start-up handshake are retried at this interval.
const HANDSHAKE_RETRY: Duration = Duration::from_millis(20);
/// An echo with no message for this long exits (it was orphaned).
const ECHO_IDLE_TIMEOUT: Duration = Duration::from_secs(30);
/// Iterations of a busy-poll loop between two looks at the clock.
const SPINS_PER_CLOCK_READ: u32 = 256;

/// The transport of a case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    /// The real path: sixbar frames over the sixbar-ipc services.
    Sixbar,
    /// iceoryx2 publish-subscribe of a bare payload.
    Iceoryx2Raw,
    /// A Unix domain datagram socket.
    Uds,
    /// UDP on 127.0.0.1.
    Udp,
    /// A crossbeam channel between two threads.
    Crossbeam,
}

impl Transport {
    /// Every transport, the real path first.
    pub const ALL: [Self; 5] = [
        Self::Sixbar,
        Self::Iceoryx2Raw,
        Self::Uds,
        Self::Udp,
        Self::Crossbeam,
    ];

    /// The name prefix of its entries.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Sixbar => "sixbar",
            Self::Iceoryx2Raw => "iceoryx2-raw",
            Self::Uds => "uds",
            Self::Udp => "udp",
            Self::Crossbeam => "crossbeam",
        }
    }

    const fn is_iceoryx2(self) -> bool {
        matches!(self, Self::Sixbar | Self::Iceoryx2Raw)
    }
}

/// How both sides wait for the other.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Spin on a non-blocking receive.
    BusyPoll,
    /// Sleep until woken: an iceoryx2 WaitSet, or a blocking socket/channel receive.
    Blocking,
}

/// One measured path: a transport in a mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Case {
    /// The transport.
    pub transport: Transport,
    /// The waiting mode.
    pub mode: Mode,
}

impl Case {
    /// The ten cases in the order they run and are reported.
    pub const ALL: [Self; 10] = {
        let mut out = [Self {
            transport: Transport::Sixbar,
            mode: Mode::BusyPoll,
        }; 10];
        let mut i = 0;
        while i < 5 {
            out[2 * i] = Self {
                transport: Transport::ALL[i],
                mode: Mode::BusyPoll,
            };
            out[2 * i + 1] = Self {
                transport: Transport::ALL[i],
                mode: Mode::Blocking,
            };
            i += 1;
        }
        out
    };

    /// The entry name: `sixbar-busy-poll`, `sixbar-waitset`, `uds-blocking`, ...
    pub fn name(&self) -> String {
        let mode = match (self.mode, self.transport.is_iceoryx2()) {
            (Mode::BusyPoll, _) => "busy-poll",
            (Mode::Blocking, true) => "waitset",
            (Mode::Blocking, false) => "blocking",
        };
        format!("{}-{mode}", self.transport.name())
    }

    /// The case of an entry name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    fn wait_mode(&self) -> WaitMode {
        match self.mode {
            Mode::BusyPoll => WaitMode::BusyPoll,
            Mode::Blocking => WaitMode::Event,
        }
    }
}

/// How to start an echo process: `exe args... --echo-spec <JSON>`; the program must call
/// [`serve_echo`] with the parsed spec (`sixbar bench --role echo` does).
#[derive(Clone, Debug)]
pub struct Launcher {
    /// The executable (`std::env::current_exe()` for `sixbar`).
    pub exe: PathBuf,
    /// Arguments before `--echo-spec`, e.g. `["bench", "--role", "echo"]`.
    pub args: Vec<String>,
}

/// What an echo process serves (passed to it as JSON).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EchoSpec {
    /// The case.
    pub case: Case,
    /// iceoryx2 instance name.
    pub instance: String,
    /// iceoryx2 file prefix.
    pub prefix: String,
    /// Sockets: the address (path or `ip:port`) to bind.
    pub bind: Option<String>,
    /// Sockets: the ping side's address to send to.
    pub peer: Option<String>,
    /// CPU to pin the echo process to.
    pub cpu: Option<usize>,
}

/// Settings of a round-trip run.
#[derive(Clone, Debug, PartialEq)]
pub struct RoundTripConfig {
    /// Round trips before the measurement (not recorded).
    pub warmup: u64,
    /// Recorded round trips.
    pub samples: u64,
    /// CPU of the ping side (this thread), if pinned.
    pub cpu_ping: Option<usize>,
    /// CPU of the echo side, if pinned.
    pub cpu_echo: Option<usize>,
    /// Start of every iceoryx2 prefix of this run (unique per run, e.g. `sxb<pid>`); each case
    /// appends its own suffix.
    pub prefix_base: String,
    /// A round trip that takes longer fails the case (the peer is gone).
    pub timeout: Duration,
    /// Where the Unix sockets are created (a fresh directory of this run).
    pub work_dir: PathBuf,
}

/// One round trip of a [`Link`]; `Ok(false)` when the answer did not come within the link's
/// timeout.
trait Link {
    fn round_trip(&mut self, seq: u64) -> Result<bool, BenchError>;
    /// Changes the timeout of later round trips.
    fn set_timeout(&mut self, timeout: Duration) -> Result<(), BenchError>;
    /// Asks the echo side to exit.
    fn stop(&mut self) -> Result<(), BenchError>;
}

fn link_err(case: &Case, detail: impl std::fmt::Display) -> BenchError {
    BenchError::Link {
        case: case.name(),
        detail: detail.to_string(),
    }
}

fn seq_of(b: &[u8]) -> u64 {
    let mut s = [0u8; 8];
    s.copy_from_slice(&b[..8]);
    u64::from_le_bytes(s)
}

/// A message of `N` bytes carrying `seq` in its first 8 bytes and a fill pattern after.
fn message<const N: usize>(seq: u64) -> [u8; N] {
    let mut m = [0u8; N];
    m[..8].copy_from_slice(&seq.to_le_bytes());
    for (i, b) in m.iter_mut().enumerate().skip(8) {
        *b = (i as u8) ^ (seq as u8);
    }
    m
}

/// Retries round trip 0 until the echo answers (it may still be connecting), within `within`.
fn handshake(
    link: &mut dyn Link,
    case: &Case,
    within: Duration,
    timeout: Duration,
) -> Result<(), BenchError> {
    link.set_timeout(HANDSHAKE_RETRY)?;
    let end = Instant::now() + within;
    // the first round trip whose answer arrives proves both directions are connected
    while !link.round_trip(0)? {
        if Instant::now() >= end {
            return Err(link_err(
                case,
                format!("the echo side did not answer within {within:?}"),
            ));
        }
    }
    link.set_timeout(timeout)
}

/// Pins this thread to the ping CPU (if asked), warms up, then times `samples` round trips.
fn measure(
    link: &mut dyn Link,
    case: &Case,
    config: &RoundTripConfig,
) -> Result<Histogram<u64>, BenchError> {
    if let Some(cpu) = config.cpu_ping {
        pin_current(cpu).map_err(|e| BenchError::Io {
            what: "pinning the ping side".into(),
            source: e,
        })?;
    }
    let mut h = latency_histogram();
    for i in 0..config.warmup + config.samples {
        let seq = i + 1;
        let t0 = Instant::now();
        let answered = link.round_trip(seq)?;
        let ns = t0.elapsed().as_nanos().min(u128::from(u64::MAX)) as u64;
        if !answered {
            return Err(link_err(
                case,
                format!("no answer to round trip {seq} within {:?}", config.timeout),
            ));
        }
        if i >= config.warmup {
            record(&mut h, ns);
        }
    }
    Ok(h)
}

// ---------------------------------------------------------------------------------------------
// the sixbar path

/// The firmware side: the HAL bank over the sixbar services, in lockstep (each read waits for
/// the answer to the command just sent).
struct SixbarLink<'a> {
    bank: sixbar_ipc::bank::IpcBank<'a>,
    case: Case,
}

impl SixbarLink<'_> {
    fn command_for(seq: u64) -> BankCommand {
        // distinct, valid lengths so that an answer can be matched to its command
        let l = 0.18 + (seq % 80) as f32 * 0.001;
        BankCommand {
            target_length_m: [l, 0.26 - (l - 0.18), l, 0.18, 0.26, l],
        }
    }
}

impl Link for SixbarLink<'_> {
    fn round_trip(&mut self, seq: u64) -> Result<bool, BenchError> {
        let cmd = Self::command_for(seq);
        self.bank.set_stamp(seq, seq * 1000);
        self.bank
            .command(&cmd)
            .map_err(|e| link_err(&self.case, e))?;
        match self.bank.read() {
            Ok(r) if r.lengths_m() == cmd.target_length_m => Ok(true),
            Ok(r) => Err(link_err(
                &self.case,
                format!(
                    "answer to command {seq} carries lengths {:?}, sent {:?}",
                    r.lengths_m(),
                    cmd.target_length_m
                ),
            )),
            Err(sixbar_ipc::bank::BankError::Timeout(_)) => Ok(false),
            Err(e) => Err(link_err(&self.case, e)),
        }
    }

    fn set_timeout(&mut self, _timeout: Duration) -> Result<(), BenchError> {
        // fixed in the bank's options; the sixbar path needs no handshake (see `ping_sixbar`)
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BenchError> {
        self.bank.send_hold()?;
        Ok(())
    }
}

fn ping_sixbar(
    case: &Case,
    ipc: &IpcConfig,
    config: &RoundTripConfig,
) -> Result<Histogram<u64>, BenchError> {
    let ports = FirmwarePorts::open(ipc)?;
    let options = BankOptions {
        answer_timeout: config.timeout,
        wait: case.wait_mode(),
        pacing: Pacing::Lockstep,
        period_us: 1000,
        limits: CommandLimits::PAPER,
    };
    let mut bank = ports.bank(options)?;
    let stop = AtomicBool::new(false);
    bank.connect(Duration::from_secs(10), &stop)?;
    // lockstep starts with the plant's initial readings (read, tick, command, ...): take them,
    // so that every later read is the answer to the command just sent
    bank.read()
        .map_err(|e| link_err(case, format!("reading the initial frame: {e}")))?;
    let mut link = SixbarLink { bank, case: *case };
    // the plant side published its first frame before announcing itself, so the bank is
    // connected: the first command is answered (no handshake retries needed)
    let h = measure(&mut link, case, config);
    link.stop()?;
    h
}

/// The plant side of the sixbar path: admits every command through the real gate and answers
/// with a sensor frame whose lengths are the commanded ones; a Hold command ends it.
fn echo_sixbar(
    spec: &EchoSpec,
    ready: &mut dyn Write,
    stop: &AtomicBool,
) -> Result<(), BenchError> {
    let ipc = IpcConfig::with_prefix(&spec.instance, &spec.prefix)?;
    let ports = PlantPorts::open(&ipc)?;
    let waiter = ports.command_waiter(spec.case.wait_mode())?;
    let mut gate = CommandGate::new(CommandLimits::PAPER);
    let mut r = BankReadings::default();
    r.actuators.iter_mut().for_each(|a| a.length_m = 0.18);
    let mut seq = 1;
    // the configuration the firmware side checks at connect (a lockstep plant, the paper's
    // stroke); its step is the period: the echo has no physics
    ports.publish_info(&PlantInfoFrame::new(
        0,
        1000,
        1_000_000,
        (
            f64::from(CommandLimits::PAPER.min_length_m),
            f64::from(CommandLimits::PAPER.max_length_m),
        ),
        0.0,
        f64::INFINITY,
        f64::INFINITY,
        true,
    ))?;
    ports.serve_late_joiners()?;
    ports
        .state
        .send(&SensorFrame::new(ports.session(), seq, 0, &r))?;
    announce(ready, "sixbar")?;
    let mut idle = Idle::new();
    let mut connected = false;
    loop {
        let mut got = false;
        while let Some(f) = ports.commands.try_recv()? {
            got = true;
            let Ok(a) = gate.admit(&f) else { continue };
            if a.mode == CommandMode::Hold {
                return Ok(());
            }
            r.time_us += 1000;
            r.actuators
                .iter_mut()
                .zip(a.command.target_length_m)
                .for_each(|(x, l)| x.length_m = l);
            seq += 1;
            ports
                .state
                .send(&SensorFrame::new(ports.session(), seq, a.sequence, &r))?;
            connected = true;
        }
        if got {
            idle.reset();
        } else {
            if !connected {
                // hand the first frame (history) to a firmware that subscribed after it was sent
                ports.serve_late_joiners()?;
            }
            idle.check(stop)?;
        }
        waiter.wait(Duration::from_millis(50))?;
    }
}

// ---------------------------------------------------------------------------------------------
// raw iceoryx2

/// Bare-payload publish-subscribe, with an event service of the same name in WaitSet mode.
struct RawPorts {
    publisher_ping: Option<Publisher<Service, Ping, ()>>,
    publisher_pong: Option<Publisher<Service, Pong, ()>>,
    subscriber_ping: Option<Subscriber<Service, Ping, ()>>,
    subscriber_pong: Option<Subscriber<Service, Pong, ()>>,
    notifier: Option<Notifier<Service>>,
    listener: Option<Listener<Service>>,
    _node: Node<Service>,
}

fn iox<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> BenchError {
    move |e| BenchError::Iceoryx2 {
        what,
        detail: format!("{e:?}"),
    }
}

impl RawPorts {
    /// `ping_side`: publishes pings and subscribes to pongs (else the mirror).
    fn open(ipc: &IpcConfig, ping_side: bool, events: bool) -> Result<Self, BenchError> {
        let config = ipc.iceoryx2_config()?;
        let name = if ping_side {
            "bench-raw-ping"
        } else {
            "bench-raw-echo"
        };
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(iox("node name"))?)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Service>()
            .map_err(iox("creating a node"))?;
        let svc = |dir: &str| {
            ServiceName::new(&format!("sixbar-bench/{}/{dir}", ipc.instance()))
                .map_err(iox("service name"))
        };
        let (ping_name, pong_name) = (svc("ping")?, svc("pong")?);
        let ping = node
            .service_builder(&ping_name)
            .publish_subscribe::<Ping>()
            .open_or_create()
            .map_err(iox("ping service"))?;
        let pong = node
            .service_builder(&pong_name)
            .publish_subscribe::<Pong>()
            .open_or_create()
            .map_err(iox("pong service"))?;
        let mut ports = Self {
            publisher_ping: None,
            publisher_pong: None,
            subscriber_ping: None,
            subscriber_pong: None,
            notifier: None,
            listener: None,
            _node: node,
        };
        if ping_side {
            ports.publisher_ping = Some(
                ping.publisher_builder()
                    .create()
                    .map_err(iox("ping publisher"))?,
            );
            ports.subscriber_pong = Some(
                pong.subscriber_builder()
                    .create()
                    .map_err(iox("pong subscriber"))?,
            );
        } else {
            ports.publisher_pong = Some(
                pong.publisher_builder()
                    .create()
                    .map_err(iox("pong publisher"))?,
            );
            ports.subscriber_ping = Some(
                ping.subscriber_builder()
                    .create()
                    .map_err(iox("ping subscriber"))?,
            );
        }
        if events {
            let (out, inp) = if ping_side {
                (&ping_name, &pong_name)
            } else {
                (&pong_name, &ping_name)
            };
            let ev_out = ports
                ._node
                .service_builder(out)
                .event()
                .open_or_create()
                .map_err(iox("event service"))?;
            let ev_in = ports
                ._node
                .service_builder(inp)
                .event()
                .open_or_create()
                .map_err(iox("event service"))?;
            ports.notifier = Some(
                ev_out
                    .notifier_builder()
                    .create()
                    .map_err(iox("notifier"))?,
            );
            ports.listener = Some(ev_in.listener_builder().create().map_err(iox("listener"))?);
        }
        Ok(ports)
    }
}

fn raw_waitset() -> Result<WaitSet<Service>, BenchError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Service>()
        .map_err(iox("WaitSet"))
}

/// Waits for the listener's next notification (at most `timeout`) and consumes all pending
/// ones. Returns whether one came.
fn wait_event(
    ws: &WaitSet<Service>,
    listener: &Listener<Service>,
    timeout: Duration,
) -> Result<bool, BenchError> {
    let mut woke = false;
    ws.wait_and_process_once_with_timeout(
        |_| {
            woke = true;
            CallbackProgression::Stop
        },
        timeout,
    )
    .map_err(iox("waiting in the WaitSet"))?;
    listener.try_wait(|_| {}).map_err(iox("consuming events"))?;
    Ok(woke)
}

struct RawLink<'a> {
    ports: &'a RawPorts,
    waitset: Option<(&'a WaitSet<Service>, &'a Listener<Service>)>,
    timeout: Duration,
}

impl Link for RawLink<'_> {
    fn round_trip(&mut self, seq: u64) -> Result<bool, BenchError> {
        let (Some(publisher), Some(subscriber)) =
            (&self.ports.publisher_ping, &self.ports.subscriber_pong)
        else {
            return Err(BenchError::Invalid(
                "raw iceoryx2 link without ping ports".into(),
            ));
        };
        publisher
            .send_copy(message::<PING_BYTES>(seq))
            .map_err(iox("sending a ping"))?;
        if let Some(n) = &self.ports.notifier {
            n.notify().map_err(iox("notifying"))?;
        }
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            while let Some(s) = subscriber.receive().map_err(iox("receiving a pong"))? {
                if seq_of(s.payload()) == seq {
                    return Ok(true);
                }
            }
            match self.waitset {
                Some((ws, listener)) => {
                    let left = self.timeout.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        return Ok(false);
                    }
                    wait_event(ws, listener, left)?;
                }
                None => {
                    std::hint::spin_loop();
                    spins += 1;
                    if spins.is_multiple_of(SPINS_PER_CLOCK_READ) && start.elapsed() >= self.timeout
                    {
                        return Ok(false);
                    }
                }
            }
        }
    }

    fn set_timeout(&mut self, timeout: Duration) -> Result<(), BenchError> {
        self.timeout = timeout;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BenchError> {
        if let Some(p) = &self.ports.publisher_ping {
            p.send_copy(message::<PING_BYTES>(STOP))
                .map_err(iox("sending stop"))?;
        }
        if let Some(n) = &self.ports.notifier {
            n.notify().map_err(iox("notifying"))?;
        }
        Ok(())
    }
}

fn ping_raw(
    case: &Case,
    ipc: &IpcConfig,
    config: &RoundTripConfig,
) -> Result<Histogram<u64>, BenchError> {
    let events = case.mode == Mode::Blocking;
    let ports = RawPorts::open(ipc, true, events)?;
    let ws = raw_waitset()?;
    let _guard = match &ports.listener {
        Some(l) => Some(
            ws.attach_notification(l)
                .map_err(iox("attaching to the WaitSet"))?,
        ),
        None => None,
    };
    let mut link = RawLink {
        ports: &ports,
        waitset: ports.listener.as_ref().map(|l| (&ws, l)),
        timeout: config.timeout,
    };
    handshake(&mut link, case, Duration::from_secs(10), config.timeout)?;
    let h = measure(&mut link, case, config);
    link.stop()?;
    h
}

fn echo_raw(spec: &EchoSpec, ready: &mut dyn Write, stop: &AtomicBool) -> Result<(), BenchError> {
    let ipc = IpcConfig::with_prefix(&spec.instance, &spec.prefix)?;
    let events = spec.case.mode == Mode::Blocking;
    let ports = RawPorts::open(&ipc, false, events)?;
    let ws = raw_waitset()?;
    let _guard = match &ports.listener {
        Some(l) => Some(
            ws.attach_notification(l)
                .map_err(iox("attaching to the WaitSet"))?,
        ),
        None => None,
    };
    let (Some(publisher), Some(subscriber)) = (&ports.publisher_pong, &ports.subscriber_ping)
    else {
        return Err(BenchError::Invalid(
            "raw iceoryx2 echo without its ports".into(),
        ));
    };
    announce(ready, "iceoryx2-raw")?;
    let mut idle = Idle::new();
    loop {
        let mut got = false;
        while let Some(s) = subscriber.receive().map_err(iox("receiving a ping"))? {
            got = true;
            let seq = seq_of(s.payload());
            if seq == STOP {
                return Ok(());
            }
            publisher
                .send_copy(message::<PONG_BYTES>(seq))
                .map_err(iox("sending a pong"))?;
            if let Some(n) = &ports.notifier {
                n.notify().map_err(iox("notifying"))?;
            }
        }
        if got {
            idle.reset();
            continue;
        }
        idle.check(stop)?;
        match &ports.listener {
            Some(l) => {
                wait_event(&ws, l, Duration::from_millis(50))?;
            }
            None => std::hint::spin_loop(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// sockets

/// The datagram operations the two socket kinds share.
trait Dgram {
    fn send(&self, buf: &[u8]) -> io::Result<usize>;
    fn recv(&self, buf: &mut [u8]) -> io::Result<usize>;
    fn set_nonblocking(&self, on: bool) -> io::Result<()>;
    fn set_read_timeout(&self, t: Option<Duration>) -> io::Result<()>;
}

macro_rules! dgram {
    ($t:ty) => {
        impl Dgram for $t {
            fn send(&self, buf: &[u8]) -> io::Result<usize> {
                <$t>::send(self, buf)
            }
            fn recv(&self, buf: &mut [u8]) -> io::Result<usize> {
                <$t>::recv(self, buf)
            }
            fn set_nonblocking(&self, on: bool) -> io::Result<()> {
                <$t>::set_nonblocking(self, on)
            }
            fn set_read_timeout(&self, t: Option<Duration>) -> io::Result<()> {
                <$t>::set_read_timeout(self, t)
            }
        }
    };
}
dgram!(UnixDatagram);
dgram!(UdpSocket);

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
    )
}

/// Receives one datagram: spinning on a non-blocking socket until `timeout`, or blocking with
/// the socket's read timeout. `Ok(None)` on timeout.
fn recv_dgram(
    sock: &dyn Dgram,
    buf: &mut [u8],
    busy: bool,
    timeout: Duration,
) -> io::Result<Option<usize>> {
    if !busy {
        return match sock.recv(buf) {
            Ok(n) => Ok(Some(n)),
            Err(e) if is_timeout(&e) || e.kind() == io::ErrorKind::Interrupted => Ok(None),
            Err(e) => Err(e),
        };
    }
    let start = Instant::now();
    let mut spins = 0u32;
    loop {
        match sock.recv(buf) {
            Ok(n) => return Ok(Some(n)),
            Err(e) if is_timeout(&e) || e.kind() == io::ErrorKind::Interrupted => {
                std::hint::spin_loop();
                spins += 1;
                if spins.is_multiple_of(SPINS_PER_CLOCK_READ) && start.elapsed() >= timeout {
                    return Ok(None);
                }
            }
            Err(e) => return Err(e),
        }
    }
}

struct SocketLink<'a> {
    sock: &'a dyn Dgram,
    busy: bool,
    timeout: Duration,
    case: Case,
}

impl Link for SocketLink<'_> {
    fn round_trip(&mut self, seq: u64) -> Result<bool, BenchError> {
        let ping: Ping = message(seq);
        self.sock
            .send(&ping)
            .map_err(|e| link_err(&self.case, format!("send: {e}")))?;
        let mut buf = [0u8; PONG_BYTES + 1];
        let start = Instant::now();
        loop {
            let left = self.timeout.saturating_sub(start.elapsed());
            match recv_dgram(self.sock, &mut buf, self.busy, left) {
                Ok(Some(n)) if n == PONG_BYTES && seq_of(&buf) == seq => return Ok(true),
                // an answer to an earlier handshake retry
                Ok(Some(n)) if n == PONG_BYTES => {}
                Ok(Some(n)) => {
                    return Err(link_err(
                        &self.case,
                        format!("answer of {n} bytes, expected {PONG_BYTES}"),
                    ));
                }
                Ok(None) => return Ok(false),
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => return Ok(false),
                Err(e) => return Err(link_err(&self.case, format!("recv: {e}"))),
            }
            if start.elapsed() >= self.timeout {
                return Ok(false);
            }
        }
    }

    fn set_timeout(&mut self, timeout: Duration) -> Result<(), BenchError> {
        self.timeout = timeout;
        if !self.busy {
            self.sock
                .set_read_timeout(Some(timeout))
                .map_err(|e| link_err(&self.case, e))?;
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BenchError> {
        let ping: Ping = message(STOP);
        self.sock
            .send(&ping)
            .map_err(|e| link_err(&self.case, format!("send: {e}")))?;
        Ok(())
    }
}

fn serve_dgram(sock: &dyn Dgram, busy: bool, stop: &AtomicBool) -> Result<(), BenchError> {
    let io_err = |what: &str, e: io::Error| BenchError::Io {
        what: format!("echo {what}"),
        source: e,
    };
    if busy {
        sock.set_nonblocking(true)
            .map_err(|e| io_err("set_nonblocking", e))?;
    } else {
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(|e| io_err("set_read_timeout", e))?;
    }
    let mut buf = [0u8; PING_BYTES + 1];
    let mut idle = Idle::new();
    loop {
        match recv_dgram(sock, &mut buf, busy, Duration::from_millis(50)) {
            Ok(Some(PING_BYTES)) => {
                idle.reset();
                let seq = seq_of(&buf);
                if seq == STOP {
                    return Ok(());
                }
                let pong: Pong = message(seq);
                sock.send(&pong).map_err(|e| io_err("send", e))?;
            }
            Ok(Some(_)) => {}
            Ok(None) => idle.check(stop)?,
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => idle.check(stop)?,
            Err(e) => return Err(io_err("recv", e)),
        }
    }
}

fn echo_uds(spec: &EchoSpec, ready: &mut dyn Write, stop: &AtomicBool) -> Result<(), BenchError> {
    let (Some(bind), Some(peer)) = (&spec.bind, &spec.peer) else {
        return Err(BenchError::Invalid(
            "uds echo needs bind and peer paths".into(),
        ));
    };
    let io_err = |what: String, e| BenchError::Io { what, source: e };
    let sock = UnixDatagram::bind(bind).map_err(|e| io_err(format!("binding {bind}"), e))?;
    sock.connect(peer)
        .map_err(|e| io_err(format!("connecting to {peer}"), e))?;
    announce(ready, bind)?;
    let r = serve_dgram(&sock, spec.case.mode == Mode::BusyPoll, stop);
    let _ = std::fs::remove_file(bind);
    r
}

fn echo_udp(spec: &EchoSpec, ready: &mut dyn Write, stop: &AtomicBool) -> Result<(), BenchError> {
    let Some(peer) = &spec.peer else {
        return Err(BenchError::Invalid(
            "udp echo needs the peer's address".into(),
        ));
    };
    let io_err = |what: String, e| BenchError::Io { what, source: e };
    let bind = spec.bind.as_deref().unwrap_or("127.0.0.1:0");
    let sock = UdpSocket::bind(bind).map_err(|e| io_err(format!("binding {bind}"), e))?;
    sock.connect(peer)
        .map_err(|e| io_err(format!("connecting to {peer}"), e))?;
    let local = sock
        .local_addr()
        .map_err(|e| io_err("local address".into(), e))?;
    announce(ready, &local.to_string())?;
    serve_dgram(&sock, spec.case.mode == Mode::BusyPoll, stop)
}

fn socket_link_run(
    case: &Case,
    sock: &dyn Dgram,
    config: &RoundTripConfig,
) -> Result<Histogram<u64>, BenchError> {
    let busy = case.mode == Mode::BusyPoll;
    sock.set_nonblocking(busy).map_err(|e| link_err(case, e))?;
    let mut link = SocketLink {
        sock,
        busy,
        timeout: config.timeout,
        case: *case,
    };
    handshake(&mut link, case, Duration::from_secs(10), config.timeout)?;
    let h = measure(&mut link, case, config);
    link.stop()?;
    h
}

// ---------------------------------------------------------------------------------------------
// crossbeam

fn crossbeam_case(case: &Case, config: &RoundTripConfig) -> Result<Histogram<u64>, BenchError> {
    use crossbeam_channel::{RecvTimeoutError, TryRecvError, bounded};
    let busy = case.mode == Mode::BusyPoll;
    let (ping_tx, ping_rx) = bounded::<Ping>(1);
    let (pong_tx, pong_rx) = bounded::<Pong>(1);
    let cpu = config.cpu_echo;
    let echo = std::thread::Builder::new()
        .name("bench-echo".into())
        .spawn(move || -> io::Result<()> {
            if let Some(c) = cpu {
                pin_current(c)?;
            }
            loop {
                let ping = if busy {
                    match ping_rx.try_recv() {
                        Ok(p) => p,
                        Err(TryRecvError::Empty) => {
                            std::hint::spin_loop();
                            continue;
                        }
                        Err(TryRecvError::Disconnected) => return Ok(()),
                    }
                } else {
                    match ping_rx.recv_timeout(ECHO_IDLE_TIMEOUT) {
                        Ok(p) => p,
                        Err(_) => return Ok(()),
                    }
                };
                let seq = seq_of(&ping);
                if seq == STOP || pong_tx.send(message(seq)).is_err() {
                    return Ok(());
                }
            }
        })
        .map_err(|e| BenchError::Io {
            what: "spawning the echo thread".into(),
            source: e,
        })?;

    struct ChanLink {
        tx: crossbeam_channel::Sender<Ping>,
        rx: crossbeam_channel::Receiver<Pong>,
        busy: bool,
        timeout: Duration,
    }
    impl Link for ChanLink {
        fn round_trip(&mut self, seq: u64) -> Result<bool, BenchError> {
            if self.tx.send(message(seq)).is_err() {
                return Err(BenchError::Link {
                    case: "crossbeam".into(),
                    detail: "the echo thread is gone".into(),
                });
            }
            let start = Instant::now();
            let mut spins = 0u32;
            loop {
                let got = if self.busy {
                    match self.rx.try_recv() {
                        Ok(p) => Some(p),
                        Err(TryRecvError::Empty) => None,
                        Err(TryRecvError::Disconnected) => return Ok(false),
                    }
                } else {
                    match self
                        .rx
                        .recv_timeout(self.timeout.saturating_sub(start.elapsed()))
                    {
                        Ok(p) => Some(p),
                        Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => {
                            return Ok(false);
                        }
                    }
                };
                match got {
                    Some(p) if seq_of(&p) == seq => return Ok(true),
                    Some(_) => {}
                    None => {
                        std::hint::spin_loop();
                        spins += 1;
                        if spins.is_multiple_of(SPINS_PER_CLOCK_READ)
                            && start.elapsed() >= self.timeout
                        {
                            return Ok(false);
                        }
                    }
                }
            }
        }
        fn set_timeout(&mut self, timeout: Duration) -> Result<(), BenchError> {
            self.timeout = timeout;
            Ok(())
        }
        fn stop(&mut self) -> Result<(), BenchError> {
            let _ = self.tx.send(message(STOP));
            Ok(())
        }
    }

    let mut link = ChanLink {
        tx: ping_tx,
        rx: pong_rx,
        busy,
        timeout: config.timeout,
    };
    let h = measure(&mut link, case, config);
    link.stop()?;
    drop(link);
    let joined = echo
        .join()
        .map_err(|_| link_err(case, "the echo thread panicked"))?;
    joined.map_err(|e| BenchError::Io {
        what: "pinning the echo thread".into(),
        source: e,
    })?;
    h
}

// ---------------------------------------------------------------------------------------------
// the echo process

/// Prints the readiness line the ping side waits for.
fn announce(out: &mut dyn Write, info: &str) -> Result<(), BenchError> {
    writeln!(out, "ready {info}")
        .and_then(|()| out.flush())
        .map_err(|e| BenchError::Io {
            what: "announcing readiness".into(),
            source: e,
        })
}

/// Time since the last message; an orphaned echo gives up.
struct Idle(Instant);

impl Idle {
    fn new() -> Self {
        Self(Instant::now())
    }
    fn reset(&mut self) {
        self.0 = Instant::now();
    }
    fn check(&self, stop: &AtomicBool) -> Result<(), BenchError> {
        if stop.load(Ordering::Relaxed) {
            return Err(BenchError::Terminated);
        }
        if self.0.elapsed() > ECHO_IDLE_TIMEOUT {
            return Err(BenchError::Invalid(format!(
                "no message for {ECHO_IDLE_TIMEOUT:?}: the ping side is gone"
            )));
        }
        Ok(())
    }
}

/// The echo side of a case (`sixbar bench --role echo`): pins itself if asked, announces
/// `ready <info>` on `ready` once it can answer, answers until the ping side says stop, and
/// returns. SIGTERM, the death of the parent (`PR_SET_PDEATHSIG`) or 30 s without a message end
/// it early (with an error) after releasing its resources.
pub fn serve_echo(spec: &EchoSpec, ready: &mut dyn Write) -> Result<(), BenchError> {
    let stop = termination_flag()?;
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number and nothing else.
    unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        )
    };
    if let Some(cpu) = spec.cpu {
        pin_current(cpu).map_err(|e| BenchError::Io {
            what: "pinning the echo process".into(),
            source: e,
        })?;
    }
    match spec.case.transport {
        Transport::Sixbar => echo_sixbar(spec, ready, &stop),
        Transport::Iceoryx2Raw => echo_raw(spec, ready, &stop),
        Transport::Uds => echo_uds(spec, ready, &stop),
        Transport::Udp => echo_udp(spec, ready, &stop),
        Transport::Crossbeam => Err(BenchError::Invalid(
            "crossbeam runs in threads, not in an echo process".into(),
        )),
    }
}

/// A running echo process; dropped: asked to stop (SIGTERM), then killed if it does not.
struct EchoChild {
    child: Option<Child>,
    case: Case,
}

impl EchoChild {
    fn spawn(launcher: &Launcher, spec: &EchoSpec) -> Result<(Self, String), BenchError> {
        let json = serde_json::to_string(spec).map_err(|e| BenchError::Invalid(e.to_string()))?;
        let mut cmd = Command::new(&launcher.exe);
        cmd.args(&launcher.args)
            .arg("--echo-spec")
            .arg(json)
            .stdin(Stdio::null())
            .stdout(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| BenchError::Io {
            what: format!("starting the echo process {}", launcher.exe.display()),
            source: e,
        })?;
        let stdout = child.stdout.take();
        let mut me = Self {
            child: Some(child),
            case: spec.case,
        };
        let Some(stdout) = stdout else {
            return Err(me.failed("has no stdout"));
        };
        // read the readiness line on a thread, so that a silent child cannot hang us
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let r = BufReader::new(stdout).read_line(&mut line).map(|_| line);
            let _ = tx.send(r);
        });
        match rx.recv_timeout(Duration::from_secs(20)) {
            Ok(Ok(line)) => match line.trim().strip_prefix("ready ") {
                Some(info) => Ok((me, info.to_owned())),
                None => Err(me.failed(&format!("did not start (said {:?})", line.trim()))),
            },
            Ok(Err(e)) => Err(me.failed(&format!("could not be read: {e}"))),
            Err(_) => Err(me.failed("did not get ready within 20 s")),
        }
    }

    fn failed(&mut self, what: &str) -> BenchError {
        let status = self
            .child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten());
        BenchError::Echo {
            case: self.case.name(),
            detail: match status {
                Some(s) => format!("{what}; it exited with {s}"),
                None => what.to_owned(),
            },
        }
    }

    /// Waits for the echo to exit by itself (after stop), then checks its status.
    fn finish(mut self) -> Result<(), BenchError> {
        let Some(mut child) = self.child.take() else {
            return Ok(());
        };
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            match child.try_wait() {
                Ok(Some(s)) if s.success() => return Ok(()),
                Ok(Some(s)) => {
                    return Err(BenchError::Echo {
                        case: self.case.name(),
                        detail: format!("exited with {s}"),
                    });
                }
                Ok(None) if Instant::now() < end => std::thread::sleep(Duration::from_millis(2)),
                Ok(None) | Err(_) => {
                    self.child = Some(child);
                    return Err(BenchError::Echo {
                        case: self.case.name(),
                        detail: "did not exit after stop".into(),
                    });
                }
            }
        }
    }
}

impl Drop for EchoChild {
    fn drop(&mut self) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        let _ = terminate(child.id());
        let end = Instant::now() + Duration::from_secs(3);
        while Instant::now() < end {
            if let Ok(Some(_)) = child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// The result of one case.
#[derive(Debug)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Round-trip latencies (nanoseconds).
    pub histogram: Histogram<u64>,
    /// iceoryx2 files of the case's prefix left behind (should be none).
    pub leftover_files: Vec<PathBuf>,
}

/// Measures one case: spawns its echo (a process, or a thread for crossbeam), pins both sides
/// if asked, handshakes, warms up, records `config.samples` round trips, stops the echo and
/// cleans up. The calling thread's CPU mask is restored afterwards.
pub fn run_case(
    case: Case,
    index: usize,
    config: &RoundTripConfig,
    launcher: &Launcher,
) -> Result<CaseResult, BenchError> {
    let _mask = MaskGuard::save().map_err(|e| BenchError::Io {
        what: "reading the CPU mask".into(),
        source: e,
    })?;
    // the ping side is pinned in `measure`, after the echo was spawned: a child process or
    // thread inherits the mask of the thread that creates it
    if case.transport == Transport::Crossbeam {
        let histogram = crossbeam_case(&case, config)?;
        return Ok(CaseResult {
            case,
            histogram,
            leftover_files: Vec::new(),
        });
    }
    let prefix = format!("{}c{index}_", config.prefix_base);
    let instance = format!("bench-{index}");
    let ipc = IpcConfig::with_prefix(&instance, &prefix)?;
    let mut spec = EchoSpec {
        case,
        instance,
        prefix,
        bind: None,
        peer: None,
        cpu: config.cpu_echo,
    };
    let histogram = match case.transport {
        Transport::Sixbar | Transport::Iceoryx2Raw => {
            let r = (|| -> Result<Histogram<u64>, BenchError> {
                let (child, _) = EchoChild::spawn(launcher, &spec)?;
                let h = if case.transport == Transport::Sixbar {
                    ping_sixbar(&case, &ipc, config)?
                } else {
                    ping_raw(&case, &ipc, config)?
                };
                child.finish()?;
                Ok(h)
            })();
            // whatever happened: remove what iceoryx2 left for this prefix
            let _ = remove_domain_if_idle(&ipc);
            r?
        }
        Transport::Uds => {
            let dir = config.work_dir.join(format!("uds-{index}"));
            std::fs::create_dir_all(&dir).map_err(|e| BenchError::Io {
                what: format!("creating {}", dir.display()),
                source: e,
            })?;
            let (ping_path, echo_path) = (dir.join("ping.sock"), dir.join("echo.sock"));
            let _ = std::fs::remove_file(&ping_path);
            let sock = UnixDatagram::bind(&ping_path).map_err(|e| BenchError::Io {
                what: format!("binding {}", ping_path.display()),
                source: e,
            })?;
            spec.bind = Some(path_str(&echo_path)?);
            spec.peer = Some(path_str(&ping_path)?);
            let r = (|| -> Result<Histogram<u64>, BenchError> {
                let (child, _) = EchoChild::spawn(launcher, &spec)?;
                sock.connect(&echo_path).map_err(|e| BenchError::Io {
                    what: format!("connecting to {}", echo_path.display()),
                    source: e,
                })?;
                let h = socket_link_run(&case, &sock, config)?;
                child.finish()?;
                Ok(h)
            })();
            let _ = std::fs::remove_dir_all(&dir);
            r?
        }
        Transport::Udp => {
            let sock = UdpSocket::bind("127.0.0.1:0").map_err(|e| BenchError::Io {
                what: "binding a UDP socket on 127.0.0.1".into(),
                source: e,
            })?;
            let local = sock.local_addr().map_err(|e| BenchError::Io {
                what: "local address".into(),
                source: e,
            })?;
            spec.bind = Some("127.0.0.1:0".into());
            spec.peer = Some(local.to_string());
            let (child, echo_addr) = EchoChild::spawn(launcher, &spec)?;
            sock.connect(&echo_addr).map_err(|e| BenchError::Io {
                what: format!("connecting to {echo_addr}"),
                source: e,
            })?;
            let h = socket_link_run(&case, &sock, config)?;
            child.finish()?;
            h
        }
        Transport::Crossbeam => {
            return Err(BenchError::Invalid("crossbeam has no echo process".into()));
        }
    };
    let leftover_files = if case.transport.is_iceoryx2() {
        leftover_files(&ipc)?
    } else {
        Vec::new()
    };
    Ok(CaseResult {
        case,
        histogram,
        leftover_files,
    })
}

fn path_str(p: &Path) -> Result<String, BenchError> {
    p.to_str()
        .map(str::to_owned)
        .ok_or_else(|| BenchError::Invalid(format!("path {} is not UTF-8", p.display())))
}

/// Pins process `pid` (all threads it creates later) to `cpu`.
pub fn pin_process(pid: u32, cpu: usize) -> io::Result<()> {
    let pid = libc::pid_t::try_from(pid).map_err(|_| io::Error::other("pid out of range"))?;
    pin(pid, &[cpu])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn case_names_are_the_documented_ones() {
        let names: Vec<_> = Case::ALL.iter().map(Case::name).collect();
        assert_eq!(
            names,
            [
                "sixbar-busy-poll",
                "sixbar-waitset",
                "iceoryx2-raw-busy-poll",
                "iceoryx2-raw-waitset",
                "uds-busy-poll",
                "uds-blocking",
                "udp-busy-poll",
                "udp-blocking",
                "crossbeam-busy-poll",
                "crossbeam-blocking"
            ]
        );
        for c in Case::ALL {
            assert_eq!(Case::from_name(&c.name()), Some(c));
        }
        assert_eq!(Case::from_name("tcp-busy-poll"), None);
        assert_eq!((PING_BYTES, PONG_BYTES), (64, 144));
    }

    #[test]
    fn messages_carry_their_sequence() {
        let m: Pong = message(0x0102_0304_0506_0708);
        assert_eq!(seq_of(&m), 0x0102_0304_0506_0708);
        assert_ne!(message::<PING_BYTES>(1), message::<PING_BYTES>(2));
    }

    #[test]
    fn spec_round_trips_through_json() {
        let spec = EchoSpec {
            case: Case {
                transport: Transport::Udp,
                mode: Mode::Blocking,
            },
            instance: "bench-3".into(),
            prefix: "sxb1c3_".into(),
            bind: Some("127.0.0.1:0".into()),
            peer: Some("127.0.0.1:4000".into()),
            cpu: Some(1),
        };
        let back: EchoSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
    }

    #[test]
    fn crossbeam_round_trips_in_both_modes() {
        let config = RoundTripConfig {
            warmup: 10,
            samples: 200,
            cpu_ping: None,
            cpu_echo: None,
            prefix_base: "unused".into(),
            timeout: Duration::from_secs(5),
            work_dir: std::env::temp_dir(),
        };
        for mode in [Mode::BusyPoll, Mode::Blocking] {
            let h = crossbeam_case(
                &Case {
                    transport: Transport::Crossbeam,
                    mode,
                },
                &config,
            )
            .unwrap();
            assert_eq!(h.len(), 200);
            assert!(h.min() > 0);
        }
    }

    /// The socket echo loop against a socket pair in this process.
    #[test]
    fn uds_echo_answers_and_stops() {
        let (a, b) = UnixDatagram::pair().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let echo = std::thread::spawn(move || serve_dgram(&b, false, &s));
        let config = RoundTripConfig {
            warmup: 5,
            samples: 100,
            cpu_ping: None,
            cpu_echo: None,
            prefix_base: "unused".into(),
            timeout: Duration::from_secs(5),
            work_dir: std::env::temp_dir(),
        };
        let case = Case {
            transport: Transport::Uds,
            mode: Mode::Blocking,
        };
        let h = socket_link_run(&case, &a, &config).unwrap();
        assert_eq!(h.len(), 100);
        echo.join().unwrap().unwrap();
    }

    /// A peer that never answers: a clean timeout error, not a hang.
    #[test]
    fn a_silent_peer_is_a_timeout() {
        let (a, _b) = UnixDatagram::pair().unwrap();
        let mut link = SocketLink {
            sock: &a,
            busy: true,
            timeout: Duration::from_millis(30),
            case: Case {
                transport: Transport::Uds,
                mode: Mode::BusyPoll,
            },
        };
        a.set_nonblocking(true).unwrap();
        let t0 = Instant::now();
        assert!(!link.round_trip(1).unwrap());
        assert!(t0.elapsed() >= Duration::from_millis(30));
        let err = handshake(
            &mut link,
            &Case {
                transport: Transport::Uds,
                mode: Mode::BusyPoll,
            },
            Duration::from_millis(60),
            Duration::from_secs(1),
        );
        assert!(matches!(err, Err(BenchError::Link { .. })), "{err:?}");
    }
}
