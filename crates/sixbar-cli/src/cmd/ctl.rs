//! `sixbar ctl`: operator commands to a running instance, its status, and cleanup after a crash.
//!
//! `start|pause|resume|stop|estop|reset` publish an operator frame on
//! `sixbar/<instance>/operator` and wait for the firmware's acknowledgement of that frame on
//! `sixbar/<instance>/operator_ack`: applied (exit 0), refused in the controller's state or
//! refused as an invalid frame (exit 2), or nothing within `--timeout-ms` (exit 1, the command
//! is dropped as ctl exits). A controller that acknowledges nothing is judged by its command
//! frames, as before there were acknowledgements. `status` prints the newest command, sensor
//! and telemetry frame. `cleanup` removes the resources of dead processes (what iceoryx2 also
//! does when a process starts) and lists whatever is still on disk for the prefix.

use anyhow::bail;
use sixbar_ipc::cleanup::{cleanup_dead_nodes, leftover_files, remove_domain_if_idle};
use sixbar_ipc::{
    ActuatorCommandFrame, Endpoint, IpcConfig, OperatorAckFrame, OperatorFrame, PlantInfoFrame, Rx,
    SensorFrame, TelemetryFrame, count_nodes,
};
use sixbar_msgs::{
    CommandFlags, ControllerFault, ControllerStateCode, FrameKind, OperatorCode, OperatorOutcome,
    PlantFlags,
};
use std::time::{Duration, Instant};

/// What to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Action {
    /// Home the bars and run the gait.
    Start,
    /// Hold the bars, freeze the gait clock.
    Pause,
    /// Continue a paused gait.
    Resume,
    /// Retract the bars and end in Ready.
    Stop,
    /// Emergency stop: hold at once until reset.
    Estop,
    /// Clear a fault (re-homing on the next start).
    Reset,
    /// Print the newest frames of the instance.
    Status,
    /// Remove the resources of dead processes of this prefix; list what is left.
    Cleanup,
}

/// Arguments of `sixbar ctl`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to do.
    #[arg(value_enum)]
    action: Action,
    /// Instance name.
    #[arg(long, default_value = "default")]
    instance: String,
    /// iceoryx2 file prefix (default: $SIXBAR_IOX2_PREFIX, else iceoryx2's `iox2_`).
    #[arg(long)]
    prefix: Option<String>,
    /// How long to wait for the firmware's answer to a command (and for status frames),
    /// milliseconds.
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    timeout_ms: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn operator_code(a: Action) -> Option<OperatorCode> {
    Some(match a {
        Action::Start => OperatorCode::Start,
        Action::Pause => OperatorCode::Pause,
        Action::Resume => OperatorCode::Resume,
        Action::Stop => OperatorCode::Stop,
        Action::Estop => OperatorCode::EmergencyStop,
        Action::Reset => OperatorCode::Reset,
        Action::Status | Action::Cleanup => return None,
    })
}

/// Runs `sixbar ctl`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ipc = IpcConfig::from_args(&args.instance, args.prefix.as_deref())?;
    if args.timeout_ms == 0 && args.action != Action::Cleanup {
        bail!(
            "--timeout-ms must be > 0: a command waits for the firmware's answer (and is dropped \
             when ctl exits before the firmware took it), status for the frames it shows"
        );
    }
    let timeout = Duration::from_millis(args.timeout_ms);
    match operator_code(args.action) {
        Some(code) => send(&args, &ipc, code, timeout),
        None if args.action == Action::Status => status(&args, &ipc, timeout),
        None => cleanup(&args, &ipc),
    }
}

fn send(args: &Args, ipc: &IpcConfig, code: OperatorCode, timeout: Duration) -> anyhow::Result<()> {
    let node = Endpoint::open(ipc, "sixbar-ctl")?;
    // subscribed before the send, so that no answer to it can come before them
    let acks = node.rx::<OperatorAckFrame>()?;
    let commands = node.rx::<ActuatorCommandFrame>()?;
    let tx = node.tx::<OperatorFrame>()?;
    // only commands computed after ours arrived tell what it did: drop the ones queued so far
    commands.latest()?;
    // a session of its own: the firmware's answer names it, and no other ctl's answer does
    let sent = OperatorFrame::new(sixbar_ipc::new_session_id(), 1, code);
    let delivered = tx.send(&sent)?;
    if delivered == 0 {
        if args.json {
            println!(
                "{}",
                serde_json::json!({"sent": code.name(), "instance": args.instance,
                    "outcome": "no-firmware", "state": null, "fault": null, "applied": null,
                    "evidence": null, "tick": null})
            );
        }
        bail!(
            "no firmware is listening on instance {:?} (prefix {:?}): nothing subscribes to its \
             operator commands (a controller of your own takes none unless it subscribes; \
             `sixbar ctl status` shows what runs there)",
            args.instance,
            ipc.prefix()
        );
    }
    // the publisher, and with it the frame, lives until the answer: a frame the firmware has
    // not read yet goes away with it
    let answer = wait_for_answer(&acks, &commands, &sent, code, timeout)?;
    drop(tx);
    report(args, code, timeout, &answer)
}

/// What became of an operator command, as `sixbar ctl` learnt it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Answer {
    /// The firmware acknowledged the frame (`sixbar/<instance>/operator_ack`).
    Ack(OperatorAckFrame),
    /// A controller that acknowledges no operator frame (no publisher on the ack service: a
    /// controller of one's own, an older firmware) showed it in its command frames: the
    /// operator bits of one (`by_flags`), or the state of the second after the send.
    Frames {
        applied: bool,
        by_flags: bool,
        state: (ControllerStateCode, ControllerFault),
    },
    /// Nothing confirmed it within the timeout. `acknowledging`: the ack service had a
    /// publisher (a firmware that would have answered had it handled the frame).
    Unconfirmed { acknowledging: bool },
}

/// Waits up to `timeout` for the answer to `sent` (carrying `code`): its acknowledgement, or,
/// while nothing on the instance publishes acknowledgements, what the command frames after it
/// show.
fn wait_for_answer(
    acks: &Rx<OperatorAckFrame>,
    commands: &Rx<ActuatorCommandFrame>,
    sent: &OperatorFrame,
    code: OperatorCode,
    timeout: Duration,
) -> anyhow::Result<Answer> {
    let deadline = Instant::now() + timeout;
    let mut frames = FrameWatch::default();
    loop {
        while let Some(a) = acks.try_recv()? {
            if a.header.check(FrameKind::OperatorAck).is_ok()
                && a.acknowledges(sent.header.session, sent.header.sequence)
            {
                return Ok(Answer::Ack(a));
            }
        }
        while let Some(f) = commands.try_recv()? {
            frames.push(f);
        }
        // counted after the command frames were taken: a firmware opens its ack publisher
        // before its first command frame, so frames from one that acknowledges are never
        // taken for those of one that does not
        let acknowledging = acks.publishers() > 0;
        if !acknowledging
            && frames.decided()
            && let Some(a) = frames.answer(code)
        {
            return Ok(a);
        }
        if Instant::now() >= deadline {
            return Ok(match frames.answer(code) {
                Some(a) if !acknowledging => a,
                _ => Answer::Unconfirmed { acknowledging },
            });
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// The command frames after the send, for a controller that acknowledges nothing (the judgement
/// `sixbar ctl` made before the ack service): the firmware applies an operator command at the
/// start of its next tick and reports the state after the tick in that tick's command; the first
/// command after the send may come from a tick that began before it, the second cannot. The
/// frame of the tick that handled it says whether it applied (`CommandFlags::OPERATOR_*`); a
/// frame of a tick that began before the send but ended after it can carry another command's
/// bits, which is why an acknowledgement, when there is one, decides instead.
#[derive(Clone, Copy, Debug, Default)]
struct FrameWatch {
    seen: u32,
    /// The operator bits of the first frame that had exactly one of them.
    flags: Option<bool>,
    last: Option<(ControllerStateCode, ControllerFault)>,
}

impl FrameWatch {
    /// Frames after this many tell no more.
    const ENOUGH: u32 = 3;

    fn push(&mut self, f: ActuatorCommandFrame) {
        if self.decided() {
            return;
        }
        self.seen += 1;
        self.flags = operator_outcome(f.flags());
        self.last = Some((f.controller_state(), f.controller_fault()));
    }

    fn decided(&self) -> bool {
        self.flags.is_some() || self.seen >= Self::ENOUGH
    }

    /// The answer so far: the operator bits, else the state of the second frame or a later one
    /// (the first alone proves nothing); `None` without either.
    fn answer(&self, code: OperatorCode) -> Option<Answer> {
        let state = self.last?;
        match self.flags {
            Some(applied) => Some(Answer::Frames {
                applied,
                by_flags: true,
                state,
            }),
            // without that answer (two operators in one tick), the state after it tells: a
            // command that applied leaves one of these
            None if self.seen >= 2 => Some(Answer::Frames {
                applied: after(code).contains(&state.0),
                by_flags: false,
                state,
            }),
            None => None,
        }
    }
}

/// A command that nothing confirmed within the timeout: `sixbar ctl` exits 1 (a refusal is 2).
#[derive(Debug)]
pub struct Unconfirmed {
    command: OperatorCode,
    timeout: Duration,
    acknowledging: bool,
}

impl std::fmt::Display for Unconfirmed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: not confirmed within {:?}: the firmware may be stalled (its lockstep plant \
             stopped, say) or not ticking yet",
            self.command.name(),
            self.timeout
        )?;
        if !self.acknowledging {
            write!(
                f,
                " (nothing on the instance publishes acknowledgements yet: a firmware does from \
                 its first tick on, a controller of your own may never; and no command frame \
                 after this one showed the command)"
            )?;
        }
        write!(
            f,
            "; the command is dropped when ctl exits: send it again once the firmware runs \
             (`sixbar ctl status`), or wait longer (--timeout-ms)"
        )
    }
}

impl std::error::Error for Unconfirmed {}

/// Prints the answer (JSON with `--json`) and turns a refusal, an invalid frame or no answer
/// into the error `sixbar ctl` exits with.
fn report(
    args: &Args,
    code: OperatorCode,
    timeout: Duration,
    answer: &Answer,
) -> anyhow::Result<()> {
    // the outcome (`None`: unconfirmed), the state after it, what told
    let (outcome, state, evidence, tick) = match *answer {
        Answer::Ack(a) => (
            Some(a.outcome()),
            (a.controller_state(), a.controller_fault()),
            Some("ack"),
            Some(a.tick),
        ),
        Answer::Frames {
            applied,
            by_flags,
            state,
        } => (
            Some(Some(if applied {
                OperatorOutcome::Applied
            } else {
                OperatorOutcome::Refused
            })),
            state,
            Some(if by_flags {
                "command-flags"
            } else {
                "controller-state"
            }),
            None,
        ),
        Answer::Unconfirmed { .. } => (
            None,
            (ControllerStateCode::Unknown, ControllerFault::None),
            None,
            None,
        ),
    };
    let (s, f) = state;
    if args.json {
        let name = match outcome {
            None => "unconfirmed",
            Some(None) => "unknown",
            Some(Some(o)) => o.name(),
        };
        let applied = outcome.map(|o| o == Some(OperatorOutcome::Applied));
        // unconfirmed: nothing is known of the fault either
        let fault = outcome.map(|_| f.name());
        println!(
            "{}",
            serde_json::json!({"sent": code.name(), "instance": args.instance, "outcome": name,
                "state": s.name(), "fault": fault, "applied": applied, "evidence": evidence,
                "tick": tick})
        );
    }
    let fault = if s == ControllerStateCode::Fault {
        format!(" ({})", f.name())
    } else {
        String::new()
    };
    let name = code.name();
    match outcome {
        None => Err(Unconfirmed {
            command: code,
            timeout,
            acknowledging: matches!(
                answer,
                Answer::Unconfirmed {
                    acknowledging: true
                }
            ),
        }
        .into()),
        Some(Some(OperatorOutcome::Applied)) => {
            if !args.json {
                let how = if evidence == Some("ack") {
                    ""
                } else {
                    " (judged by its command frames: the controller acknowledges no operator \
                     command)"
                };
                println!("{name}: applied{how}; controller: {}{fault}", s.name());
            }
            Ok(())
        }
        Some(Some(OperatorOutcome::Refused)) => bail!(
            "{name}: refused by the controller, which is {}{fault} (the firmware's log says why)",
            s.name()
        ),
        Some(Some(OperatorOutcome::InvalidFrame)) => bail!(
            "{name}: the firmware refused the operator frame as invalid (another protocol version \
             than this ctl's {}, or a command it does not know; its log says which): the \
             controller, which is {}{fault}, never saw it",
            sixbar_msgs::PROTOCOL_VERSION,
            s.name()
        ),
        Some(None) => bail!(
            "{name}: the firmware answered with an outcome this ctl does not know; the controller \
             is {}{fault}",
            s.name()
        ),
    }
}

/// Whether the operator command handled in a frame's tick applied (`Some(true)`) or was
/// refused (`Some(false)`); `None` when the frame says neither or both (two commands in one
/// tick).
fn operator_outcome(flags: CommandFlags) -> Option<bool> {
    match (
        flags.has(CommandFlags::OPERATOR_APPLIED),
        flags.has(CommandFlags::OPERATOR_REFUSED),
    ) {
        (true, false) => Some(true),
        (false, true) => Some(false),
        _ => None,
    }
}

/// The states a controller can be in one tick after it applied `code` (`docs/control.md`, the
/// transition table): Start homes (from Idle; a short homing can pass Ready on its way) or runs
/// (from Ready), Resume runs (and a gait that ends at once stops), Stop retracts or, with
/// nothing to retract, is ready at once.
fn after(code: OperatorCode) -> &'static [ControllerStateCode] {
    use ControllerStateCode as S;
    match code {
        OperatorCode::Start => &[S::Homing, S::Ready, S::Running],
        OperatorCode::Pause => &[S::Paused],
        OperatorCode::Resume => &[S::Running, S::Stopping],
        OperatorCode::Stop => &[S::Stopping, S::Ready],
        OperatorCode::EmergencyStop => &[S::Fault],
        OperatorCode::Reset => &[S::Idle],
    }
}

fn status(args: &Args, ipc: &IpcConfig, timeout: Duration) -> anyhow::Result<()> {
    let node = Endpoint::open(ipc, "sixbar-ctl")?;
    let (commands, state, telemetry, info) = (
        node.rx::<ActuatorCommandFrame>()?,
        node.rx::<SensorFrame>()?,
        node.rx::<TelemetryFrame>()?,
        node.rx::<PlantInfoFrame>()?,
    );
    let deadline = Instant::now() + timeout;
    let (mut c, mut s, mut t, mut i) = (None, None, None, None);
    while Instant::now() < deadline && (c.is_none() || s.is_none() || t.is_none() || i.is_none()) {
        c = commands.latest()?.or(c);
        s = state.latest()?.or(s);
        t = telemetry.latest()?.or(t);
        i = info.latest()?.or(i);
        std::thread::sleep(Duration::from_millis(2));
    }
    let nothing = c.is_none() && s.is_none() && t.is_none();
    // counted without this command's own node
    drop((commands, state, telemetry, info, node));
    let (alive, dead) = count_nodes(ipc)?;
    if args.json {
        let j = serde_json::json!({
            "instance": args.instance,
            "nodes": {"alive": alive, "dead": dead},
            "controller": c.map(|f| serde_json::json!({
                "state": f.controller_state().name(), "fault": f.controller_fault().name(),
                "sequence": f.header.sequence, "tick": f.tick, "time_us": f.time_us,
                "target_length_m": f.target_length_m})),
            "plant": s.map(|f| serde_json::json!({
                "time_us": f.time_us, "answers_sequence": f.answers_sequence, "braked": f.flags().has(PlantFlags::BRAKED),
                "command_timeout": f.flags().has(PlantFlags::COMMAND_TIMEOUT), "rejected_commands": f.rejected_commands,
                "length_m": f.length_m})),
            "telemetry": t.map(|f| serde_json::json!({"time_us": f.time_us, "center_of_mass_m": f.center_of_mass_m, "rejections": f.rejections})),
            "plant_config": i.map(|f| serde_json::json!({
                "period_us": f.period_us, "physics_step_ns": f.physics_step_ns,
                "stroke_m": [f.retracted_length_m, f.extended_length_m],
                "command_tolerance_m": f.command_tolerance_m, "max_speed_m_per_s": f.max_speed_m_per_s,
                "max_force_n": f.max_force_n, "lockstep": f.lockstep(),
                // the digest a firmware compares its plant-model options with (null: not given)
                "model_digest": (f.model_digest != 0).then(|| format!("{:08x}", f.model_digest))})),
        });
        println!("{j}");
        return nothing_running(args, nothing, timeout);
    }
    println!(
        "instance {:?}: {alive} node(s) alive, {dead} dead (prefix {:?}, this command not counted)",
        args.instance,
        ipc.prefix()
    );
    match c {
        Some(f) => println!(
            "  firmware  {} (fault {}), command #{} tick {} t={:.3}s targets {:?}",
            f.controller_state().name(),
            f.controller_fault().name(),
            f.header.sequence,
            f.tick,
            f.time_us as f64 * 1e-6,
            f.target_length_m
        ),
        None => println!("  firmware  no command frame within {timeout:?}"),
    }
    match s {
        Some(f) => println!(
            "  plant     t={:.3}s answers #{}, {}{}, {} command(s) rejected, lengths {:?}",
            f.time_us as f64 * 1e-6,
            f.answers_sequence,
            if f.flags().has(PlantFlags::BRAKED) {
                "braked"
            } else {
                "tracking"
            },
            if f.flags().has(PlantFlags::COMMAND_TIMEOUT) {
                " (no commands)"
            } else {
                ""
            },
            f.rejected_commands,
            f.length_m
        ),
        None => println!("  plant     no sensor frame within {timeout:?}"),
    }
    if let Some(f) = i {
        println!(
            "  config    period {} us, step {} us, stroke {}-{} m (tolerance {} m), {} m/s, {} N, {} clock, model {}",
            f.period_us,
            f64::from(f.physics_step_ns) * 1e-3,
            f.retracted_length_m,
            f.extended_length_m,
            f.command_tolerance_m,
            f.max_speed_m_per_s,
            f.max_force_n,
            if f.lockstep() {
                "lockstep"
            } else {
                "real-time"
            },
            match f.model_digest {
                0 => "not given".to_string(),
                d => format!("{d:08x}"),
            }
        );
    }
    if let Some(f) = t {
        let [x, y, z] = f.center_of_mass_m;
        println!(
            "  telemetry t={:.3}s centre of mass ({x:.4}, {y:.4}, {z:.4}) m",
            f.time_us as f64 * 1e-6
        );
    }
    nothing_running(args, nothing, timeout)
}

/// `status` of an instance on which no plant or firmware publishes is an error (exit 2), after
/// the report.
fn nothing_running(args: &Args, nothing: bool, timeout: Duration) -> anyhow::Result<()> {
    if nothing {
        bail!(
            "no plant or firmware publishes on instance {:?} (no frame within {timeout:?})",
            args.instance
        );
    }
    Ok(())
}
fn cleanup(args: &Args, ipc: &IpcConfig) -> anyhow::Result<()> {
    let report = cleanup_dead_nodes(ipc)?;
    let domain_removed = remove_domain_if_idle(ipc)?;
    let left = leftover_files(ipc)?;
    if args.json {
        let files: Vec<String> = left.iter().map(|p| p.display().to_string()).collect();
        println!(
            "{}",
            serde_json::json!({"prefix": ipc.prefix(), "alive": report.alive, "removed_dead": report.removed,
                "failed": report.failed, "domain_removed": domain_removed, "leftover_files": files})
        );
        return Ok(());
    }
    println!(
        "prefix {:?}: removed {} dead node(s), {} alive, {} could not be cleaned{}",
        ipc.prefix(),
        report.removed,
        report.alive,
        report.failed,
        if domain_removed {
            "; no node left, domain segment removed"
        } else {
            ""
        }
    );
    if left.is_empty() {
        println!("no files left under /dev/shm or the iceoryx2 root for this prefix");
    } else {
        println!(
            "files still present ({} belong to live processes if any are alive):",
            left.len()
        );
        for p in left {
            println!("  {}", p.display());
        }
    }
    Ok(())
}
