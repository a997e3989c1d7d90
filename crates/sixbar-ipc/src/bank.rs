//! The firmware side: a HAL [`ActuatorBank`] over the command and state services.
//!
//! `read()` returns the plant's sensor frame and `command()` publishes a command frame, so
//! `sixbar_control::drive(ctrl, bank, now)` runs over shared memory exactly as on the mock.
//! Two ways to pace the readings ([`Pacing`]):
//! * **lockstep**: `read()` waits for the frame that answers the last command sent (the plant
//!   advances one period per command), at most the answer timeout, then fails with
//!   [`ErrorKind::Timeout`];
//! * **latest**: `read()` returns the newest frame at once (a plant on its own real-time
//!   clock), and fails with [`ErrorKind::Timeout`] when no frame arrived within the timeout.
//!
//! A new plant session (the plant restarted) is detected from the frame header; the bank
//! then accepts the new plant's frames, shifts their time stamps so that the readings' clock
//! continues after the old plant's (the controller sees time go forward, never back), and
//! reports the restart once through [`IpcBank::take_plant_restart`]. Within one plant session
//! the time stamps are the plant's, unchanged.

use crate::wait::new_waitset;
use crate::{Endpoint, IpcConfig, IpcError, Rx, Service, Tx, WaitMode, Waiter};
use iceoryx2::prelude::WaitSet;
use sixbar_hal::{ActuatorBank, BankCommand, BankReadings, ErrorKind, ErrorType};
use sixbar_msgs::{
    ActuatorCommandFrame, CommandFlags, CommandLimits, CommandMode, ControllerFault,
    ControllerStateCode, FrameKind, OperatorAckFrame, OperatorCode, OperatorFrame, OperatorOutcome,
    PlantInfoFrame, Rejection, SensorFrame, SequenceGuard,
};
use std::cell::{Cell, OnceCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How `read()` obtains its frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Wait for the answer to the last command (deterministic simulated time).
    Lockstep,
    /// Take the newest frame of a plant that runs on its own clock.
    Latest,
}

/// Options of [`IpcBank`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BankOptions {
    /// Lockstep: the longest wait for an answer. Latest: the oldest acceptable frame.
    pub answer_timeout: Duration,
    /// Block in a WaitSet or busy-poll while waiting.
    pub wait: WaitMode,
    /// See [`Pacing`].
    pub pacing: Pacing,
    /// Control period written into every command frame (microseconds).
    pub period_us: u32,
    /// Commands outside these are refused locally with [`ErrorKind::InvalidCommand`], as the
    /// mock bank does (the plant would reject them too).
    pub limits: CommandLimits,
}

impl Default for BankOptions {
    fn default() -> Self {
        Self {
            answer_timeout: Duration::from_millis(10),
            wait: WaitMode::Event,
            pacing: Pacing::Lockstep,
            period_us: 1000,
            limits: CommandLimits::PAPER,
        }
    }
}

/// What went wrong in a bank call.
#[derive(Debug, thiserror::Error)]
pub enum BankError {
    /// No (fresh) answer within the timeout.
    #[error("no sensor frame within {0:?}")]
    Timeout(Duration),
    /// The command was refused before sending.
    #[error("command refused: {0}")]
    Invalid(Rejection),
    /// The transport failed.
    #[error(transparent)]
    Link(#[from] IpcError),
}

impl sixbar_hal::Error for BankError {
    fn kind(&self) -> ErrorKind {
        match self {
            Self::Timeout(_) => ErrorKind::Timeout,
            Self::Invalid(_) => ErrorKind::InvalidCommand,
            Self::Link(_) => ErrorKind::Communication,
        }
    }
}

/// Counters of an [`IpcBank`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct BankStats {
    /// Command frames published.
    pub commands_sent: u64,
    /// Successful reads.
    pub readings: u64,
    /// Reads that timed out.
    pub timeouts: u64,
    /// Sensor frames that answered an older command (late answers, plant heartbeats).
    pub skipped_frames: u64,
    /// Sensor frames with a wrong protocol version or kind, or answering a sequence number
    /// above [`SequenceGuard::MAX_SEQUENCE`].
    pub invalid_frames: u64,
    /// Plant restarts seen (a new session in the frame header).
    pub plant_restarts: u64,
    /// Commands refused locally.
    pub refused_commands: u64,
    /// Longest wait for an answer in a successful lockstep read (nanoseconds).
    pub max_answer_wait_ns: u64,
}

/// One operator frame as [`FirmwarePorts::operator_commands`] took it: the frame (its header
/// names it in the acknowledgement) and its command, or why the frame was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OperatorRequest {
    /// The frame as received.
    pub frame: OperatorFrame,
    /// Its command, or why it was refused (never to be applied).
    pub command: Result<OperatorCode, Rejection>,
}

/// The firmware's ports: commands out, sensor frames and operator commands in, and the
/// acknowledgements of the operator commands out.
pub struct FirmwarePorts {
    endpoint: Endpoint,
    commands: Tx<ActuatorCommandFrame>,
    // opened before `state`: a plant hands its configuration over before its state, so a
    // firmware that has the plant's first sensor frame has its configuration too
    info: Rx<PlantInfoFrame>,
    // the newest configuration received: kept here, not in a bank, because the service hands
    // each frame to this subscriber once
    newest_info: Cell<Option<PlantInfoFrame>>,
    state: Rx<SensorFrame>,
    operator: Rx<OperatorFrame>,
    // opened by the first `operator_commands`: only a controller that takes the operator frames
    // answers them, and `sixbar ctl` tells one that does not by the absence of a publisher
    acks: OnceCell<Tx<OperatorAckFrame>>,
    /// The sequence number of the last acknowledgement sent.
    ack_sequence: Cell<u64>,
    waitset: WaitSet<Service>,
    session: u32,
}

impl FirmwarePorts {
    /// Opens the firmware's node `sixbar-firmware` and its ports. Refuses with
    /// [`IpcError::Occupied`] when another live process already publishes command frames on
    /// the instance: two firmwares would drive one plant in turn (each session a new firmware
    /// to it) and fault each other with tracking errors. The slot of a firmware that died is
    /// freed first (dead-node cleanup), so a restarted firmware takes over.
    pub fn open(config: &IpcConfig) -> Result<Self, IpcError> {
        let endpoint = Endpoint::open(config, "sixbar-firmware")?;
        let commands: Tx<ActuatorCommandFrame> = endpoint.tx()?;
        commands.ensure_sole_publisher(config, "firmware")?;
        let info = endpoint.rx()?;
        Ok(Self {
            commands,
            info,
            newest_info: Cell::new(None),
            state: endpoint.rx()?,
            operator: endpoint.rx()?,
            acks: OnceCell::new(),
            ack_sequence: Cell::new(0),
            waitset: new_waitset()?,
            session: crate::new_session_id(),
            endpoint,
        })
    }

    /// The node.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// This process's session id (in every command frame header).
    pub fn session(&self) -> u32 {
        self.session
    }

    /// The newest plant configuration received, after taking any pending ones.
    fn newest_info(&self) -> Result<Option<PlantInfoFrame>, IpcError> {
        while let Some(i) = self.info.try_recv()? {
            if i.header.check(FrameKind::PlantInfo).is_ok() {
                self.newest_info.set(Some(i));
            }
        }
        Ok(self.newest_info.get())
    }

    /// Drains the operator channel: each frame with its command, or why it was refused.
    /// Answer each with [`FirmwarePorts::acknowledge`] once it is handled: `sixbar ctl` waits
    /// for that answer.
    ///
    /// The first call opens the acknowledgement publisher (`sixbar/<instance>/operator_ack`):
    /// a controller that never takes its operator frames (the `own_controller` example) has
    /// none, and `sixbar ctl` then judges by the command frames alone.
    pub fn operator_commands(&self) -> Result<Vec<OperatorRequest>, IpcError> {
        // a publisher that cannot be opened (the service's publishers all taken) costs the
        // answers, not the control loop: `acknowledge` tries again and reports it
        let _ = self.ack_publisher();
        let mut out = Vec::new();
        while let Some(frame) = self.operator.try_recv()? {
            let command = frame.header.check(FrameKind::Operator).and_then(|()| {
                frame.command().ok_or(Rejection::UnknownOperatorCommand {
                    found: frame.command,
                })
            });
            out.push(OperatorRequest { frame, command });
        }
        Ok(out)
    }

    fn ack_publisher(&self) -> Result<&Tx<OperatorAckFrame>, IpcError> {
        if let Some(tx) = self.acks.get() {
            return Ok(tx);
        }
        let tx = self.endpoint.tx()?;
        Ok(self.acks.get_or_init(|| tx))
    }

    /// Publishes the acknowledgement of `request`: what became of it (`outcome`), the
    /// controller's state after it, and the index of the tick that handled it. Returns the
    /// number of subscribers it reached.
    pub fn acknowledge(
        &self,
        request: &OperatorRequest,
        outcome: OperatorOutcome,
        state: (ControllerStateCode, ControllerFault),
        tick: u64,
    ) -> Result<usize, IpcError> {
        let sequence = self.ack_sequence.get() + 1;
        let ack = OperatorAckFrame::new(
            self.session,
            sequence,
            &request.frame,
            outcome,
            state.0,
            state.1,
            tick,
        );
        let delivered = self.ack_publisher()?.send(&ack)?;
        self.ack_sequence.set(sequence);
        Ok(delivered)
    }

    /// The bank over these ports.
    pub fn bank(&self, options: BankOptions) -> Result<IpcBank<'_>, IpcError> {
        Ok(IpcBank {
            waiter: Waiter::new(&self.state, &self.waitset, options.wait)?,
            ports: self,
            options,
            next_sequence: 1,
            awaiting: None,
            plant_session: None,
            answer: None,
            latest: None,
            restarted: false,
            tick: 0,
            time_us: 0,
            controller: (ControllerStateCode::Unknown, ControllerFault::None),
            gait: false,
            operator: 0,
            last_command: None,
            last_read_age: None,
            last_read_publish_ns: None,
            time_offset_us: 0,
            last_stamp_us: None,
            checked_session: None,
            stats: BankStats::default(),
        })
    }
}

/// An [`ActuatorBank`] whose actuators are in the plant process.
pub struct IpcBank<'a> {
    ports: &'a FirmwarePorts,
    waiter: Waiter<'a>,
    options: BankOptions,
    next_sequence: u64,
    awaiting: Option<u64>,
    plant_session: Option<u32>,
    answer: Option<SensorFrame>,
    latest: Option<(SensorFrame, Instant)>,
    restarted: bool,
    tick: u64,
    time_us: u64,
    controller: (ControllerStateCode, ControllerFault),
    gait: bool,
    /// Operator bits ([`CommandFlags::OPERATOR`]) for the next frame.
    operator: u8,
    last_command: Option<BankCommand>,
    last_read_age: Option<Duration>,
    last_read_publish_ns: Option<u64>,
    time_offset_us: u64,
    last_stamp_us: Option<u64>,
    /// The plant session whose configuration [`IpcBank::check_plant`] accepted.
    checked_session: Option<u32>,
    stats: BankStats,
}

/// How long [`IpcBank::connect`] waits for the configuration of a plant that has a
/// configuration publisher, after its first sensor frame (it normally comes before it).
const PLANT_INFO_WAIT: Duration = Duration::from_millis(500);

impl IpcBank<'_> {
    /// Waits up to `timeout` for the plant's first sensor frame (polling `stop`), and continues
    /// the command sequence the plant has seen, so that a restarted firmware takes over.
    ///
    /// Then checks this bank's period, stroke and pacing against the plant's configuration
    /// ([`PlantInfoFrame`]) and refuses with [`IpcError::Mismatch`] where they do not fit, so
    /// that a misconfigured controller stops before its first command instead of having every
    /// command rejected. A plant without a configuration publisher (an older build, a test
    /// double) is not checked ([`IpcBank::plant_info`] is then `None`).
    pub fn connect(
        &mut self,
        timeout: Duration,
        stop: &AtomicBool,
    ) -> Result<SensorFrame, IpcError> {
        let deadline = Instant::now() + timeout;
        loop {
            self.drain()?;
            if let Some((f, _)) = self.latest {
                // drain() admits only answers up to SequenceGuard::MAX_SEQUENCE, so this never
                // saturates; saturating all the same, a damaged frame must not panic here
                self.next_sequence = self.next_sequence.max(f.answers_sequence.saturating_add(1));
                self.check_plant(stop)?;
                return Ok(f);
            }
            if stop.load(Ordering::Relaxed) {
                return Err(IpcError::Terminated);
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(IpcError::Timeout(timeout));
            }
            self.waiter
                .wait((deadline - now).min(Duration::from_millis(50)))?;
            if self.waiter.mode() == WaitMode::BusyPoll {
                std::thread::yield_now();
            }
        }
    }

    /// Takes the configuration of the plant whose frames the bank takes now (waiting up to
    /// half a second when the plant has a configuration publisher) and checks this bank's
    /// options against it: [`IpcError::Mismatch`] names the first difference. [`connect`]
    /// calls it; call it again after a plant restart ([`IpcBank::take_plant_restart`]), since
    /// a new plant may run with other settings.
    ///
    /// [`connect`]: IpcBank::connect
    pub fn check_plant(&mut self, stop: &AtomicBool) -> Result<(), IpcError> {
        let Some(session) = self.plant_session else {
            return Ok(());
        };
        // accepted already (by `command`, say): no second wait for a plant that publishes none
        if self.checked_session == Some(session) {
            return Ok(());
        }
        let result = self.check_session(session, stop);
        // checked (a plant without a configuration publisher counts as checked): `command`
        // sends to this session from now on, or keeps refusing with the same mismatch
        if result.is_ok() {
            self.checked_session = Some(session);
        }
        result
    }

    fn check_session(&mut self, session: u32, stop: &AtomicBool) -> Result<(), IpcError> {
        let until = Instant::now() + PLANT_INFO_WAIT;
        loop {
            if let Some(i) = self
                .ports
                .newest_info()?
                .filter(|i| i.header.session == session)
            {
                let o = &self.options;
                return match i.mismatch(
                    o.period_us,
                    (o.limits.min_length_m, o.limits.max_length_m),
                    o.pacing == Pacing::Lockstep,
                ) {
                    Some(m) => Err(IpcError::Mismatch(m)),
                    None => Ok(()),
                };
            }
            if self.ports.info.publishers() == 0
                || Instant::now() >= until
                || stop.load(Ordering::Relaxed)
            {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The configuration the plant published (period, stroke, actuator limits, clock), once
    /// [`IpcBank::check_plant`] has taken it; `None` for a plant that publishes none.
    pub fn plant_info(&self) -> Option<PlantInfoFrame> {
        let session = self.plant_session?;
        self.ports
            .newest_info
            .get()
            .filter(|i| i.header.session == session)
    }

    /// Stamps the next command frame with the controller's tick index and clock.
    pub fn set_stamp(&mut self, tick: u64, time_us: u64) {
        self.tick = tick;
        self.time_us = time_us;
    }

    /// Reports the controller's state in the next command frames (for observers), and whether
    /// they are computed in a gait tick ([`CommandFlags::GAIT`]).
    pub fn set_controller_state(
        &mut self,
        state: ControllerStateCode,
        fault: ControllerFault,
        gait: bool,
    ) {
        self.controller = (state, fault);
        self.gait = gait;
    }

    /// Reports in the next command frame that an operator command was applied or refused in
    /// this tick ([`CommandFlags::OPERATOR_APPLIED`],
    /// `OPERATOR_REFUSED`), so that the sender can tell; cleared once a frame carried it.
    pub fn report_operator(&mut self, applied: bool) {
        self.operator |= if applied {
            CommandFlags::OPERATOR_APPLIED
        } else {
            CommandFlags::OPERATOR_REFUSED
        };
    }

    /// Whether a plant restart was seen since the last call.
    pub fn take_plant_restart(&mut self) -> bool {
        std::mem::take(&mut self.restarted)
    }

    /// The counters.
    pub fn stats(&self) -> BankStats {
        self.stats
    }

    /// The newest valid sensor frame and how long ago it arrived.
    pub fn latest(&self) -> Option<(&SensorFrame, Duration)> {
        self.latest.as_ref().map(|(f, at)| (f, at.elapsed()))
    }

    /// How long before the last successful read its frame had arrived (0 in lockstep, where
    /// the read returns as the answer arrives).
    pub fn last_read_age(&self) -> Option<Duration> {
        self.last_read_age
    }

    /// The plant's publish stamp ([`SensorFrame::publish_monotonic_ns`], `CLOCK_MONOTONIC`
    /// nanoseconds) of the frame the last successful read returned; `None` after a failed read
    /// or when the plant did not stamp it (0).
    pub fn last_read_publish_ns(&self) -> Option<u64> {
        self.last_read_publish_ns
    }

    /// The next sequence number to be sent.
    pub fn next_sequence(&self) -> u64 {
        self.next_sequence
    }

    /// Sends a [`CommandMode::Hold`] frame repeating the last targets (if any command was
    /// sent): a firmware that shuts down asks the plant to brake now. Returns whether it sent
    /// one. See [`IpcBank::send_hold_and_wait`] before the process exits.
    pub fn send_hold(&mut self) -> Result<bool, IpcError> {
        let Some(cmd) = self.last_command else {
            return Ok(false);
        };
        let frame = self
            .frame(&cmd)
            .with_mode(CommandMode::Hold)
            .with_gait(false);
        self.ports.commands.send(&frame)?;
        self.next_sequence = self.next_sequence.saturating_add(1);
        self.operator = 0;
        Ok(true)
    }

    /// [`IpcBank::send_hold`], then waits up to `ack` for a sensor frame that answers it: a
    /// publisher that goes away takes its unread frames with it, so a firmware that exits must
    /// not leave before the plant has read the Hold. Returns whether the plant acknowledged it.
    pub fn send_hold_and_wait(&mut self, ack: Duration) -> Result<bool, IpcError> {
        let seq = self.next_sequence;
        if !self.send_hold()? {
            return Ok(false);
        }
        self.awaiting = Some(seq);
        self.answer = None;
        let start = Instant::now();
        loop {
            self.drain()?;
            if self
                .answer
                .take()
                .is_some_and(|f| f.answers_sequence >= seq)
            {
                return Ok(true);
            }
            let elapsed = start.elapsed();
            if elapsed >= ack {
                return Ok(false);
            }
            self.waiter
                .wait((ack - elapsed).min(Duration::from_millis(10)))?;
        }
    }

    fn frame(&self, cmd: &BankCommand) -> ActuatorCommandFrame {
        ActuatorCommandFrame::track(
            self.ports.session,
            self.next_sequence,
            self.tick,
            self.time_us,
            self.options.period_us,
            cmd,
        )
        .with_state(self.controller.0, self.controller.1)
        .with_gait(self.gait)
        .with_operator_outcome(self.operator)
    }

    /// Takes every pending sensor frame: tracks the plant session, the newest frame, and the
    /// answer to the command in flight.
    fn drain(&mut self) -> Result<(), IpcError> {
        while let Some(f) = self.ports.state.try_recv()? {
            // an answer to a command no sender can have sent is damaged or foreign
            if f.header.check(FrameKind::Sensor).is_err()
                || f.answers_sequence > SequenceGuard::MAX_SEQUENCE
            {
                self.stats.invalid_frames += 1;
                continue;
            }
            match self.plant_session {
                Some(s) if s == f.header.session => {}
                Some(_) => {
                    // a new plant answers none of our earlier commands: take its frames as they
                    // come, and continue the time stamps after the old plant's (its clock
                    // restarted at 0, the controller's must not go backwards)
                    self.stats.plant_restarts += 1;
                    self.restarted = true;
                    self.awaiting = None;
                    self.plant_session = Some(f.header.session);
                    if let Some(last) = self.last_stamp_us {
                        self.time_offset_us = last.saturating_add(1).saturating_sub(f.time_us);
                    }
                }
                None => self.plant_session = Some(f.header.session),
            }
            self.latest = Some((f, Instant::now()));
            match self.awaiting {
                Some(a) if f.answers_sequence < a && self.options.pacing == Pacing::Lockstep => {
                    self.stats.skipped_frames += 1
                }
                _ => self.answer = Some(f),
            }
        }
        Ok(())
    }

    /// The readings of `f`, time-stamped monotonically across plant restarts.
    fn stamped(&mut self, f: &SensorFrame) -> BankReadings {
        self.last_read_publish_ns = Some(f.publish_monotonic_ns).filter(|&ns| ns != 0);
        let mut r = f.readings();
        r.time_us = r.time_us.saturating_add(self.time_offset_us);
        self.last_stamp_us = Some(self.last_stamp_us.map_or(r.time_us, |l| l.max(r.time_us)));
        r
    }

    fn read_lockstep(&mut self) -> Result<BankReadings, BankError> {
        let start = Instant::now();
        let timeout = self.options.answer_timeout;
        loop {
            self.drain()?;
            if let Some(f) = self.answer.take() {
                let waited = start.elapsed().as_nanos() as u64;
                self.stats.max_answer_wait_ns = self.stats.max_answer_wait_ns.max(waited);
                self.last_read_age = Some(Duration::ZERO);
                return Ok(self.stamped(&f));
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Err(BankError::Timeout(timeout));
            }
            self.waiter.wait(timeout - elapsed)?;
        }
    }

    fn read_latest(&mut self) -> Result<BankReadings, BankError> {
        self.drain()?;
        self.answer = None;
        match self.latest {
            Some((f, at)) if at.elapsed() <= self.options.answer_timeout => {
                self.last_read_age = Some(at.elapsed());
                Ok(self.stamped(&f))
            }
            _ => Err(BankError::Timeout(self.options.answer_timeout)),
        }
    }
}

impl ErrorType for IpcBank<'_> {
    type Error = BankError;
}

impl ActuatorBank for IpcBank<'_> {
    fn read(&mut self) -> Result<BankReadings, BankError> {
        self.last_read_age = None;
        self.last_read_publish_ns = None;
        let r = match self.options.pacing {
            Pacing::Lockstep => self.read_lockstep(),
            Pacing::Latest => self.read_latest(),
        };
        match &r {
            Ok(_) => self.stats.readings += 1,
            Err(BankError::Timeout(_)) => self.stats.timeouts += 1,
            Err(_) => {}
        }
        r
    }

    fn command(&mut self, command: &BankCommand) -> Result<(), BankError> {
        let frame = self.frame(command);
        if let Err(r) = frame.check(&self.options.limits) {
            self.stats.refused_commands += 1;
            return Err(BankError::Invalid(r));
        }
        // nothing goes to a plant whose configuration was not checked (a restarted one)
        if self.checked_session != self.plant_session {
            self.check_plant(&AtomicBool::new(false))?;
        }
        self.ports.commands.send(&frame)?;
        self.operator = 0;
        self.awaiting = Some(self.next_sequence);
        self.next_sequence = self.next_sequence.saturating_add(1);
        self.last_command = Some(*command);
        self.stats.commands_sent += 1;
        Ok(())
    }
}
