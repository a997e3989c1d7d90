//! `sixbar plant`: the simulator of `sixbar-plant` behind the iceoryx2 services.
//!
//! It receives actuator command frames, checks each one ([`CommandGate`]: protocol version,
//! stale sequence, non-finite or out-of-stroke lengths are rejected, counted, never applied),
//! applies it, steps the physics and publishes a sensor frame (to the firmware) and a
//! telemetry frame (ground truth, to observers).
//!
//! * `--clock lockstep` (default): [`sixbar_plant::run_lockstep`], the loop `sixbar simulate`
//!   runs in-process, with the controller on the other side of the services: publish the
//!   readings, wait for the command that answers them, apply, advance one period. Simulated
//!   time stands still while no command comes, so the brakes are only reported
//!   (`BRAKED | COMMAND_TIMEOUT`) after `--command-timeout-ms` of silence.
//! * `--clock realtime`: one period of physics at every absolute deadline of the monotonic
//!   clock, with the newest admitted command; after `--command-timeout-ms` without one the
//!   brakes hold every bar (`Plant::set_brakes`) until commands come again.
//!
//! A `Hold` command (a firmware that shuts down) ends a lockstep run or engages the brakes in
//! real time; the plant keeps serving and a restarted firmware takes over where the sequence
//! numbers left off (with `--once` the plant ends there instead, or with an error when the
//! firmware dies without a Hold). At every Hold the CSV is flushed and `--report` written
//! (the run so far). While silent, the plant
//! removes the resources of dead nodes. SIGINT or SIGTERM end it cleanly; the report (metrics
//! of section 3.2, counters) goes to `--report` and, with `--json`, to stdout.

use super::simulate::{self, Setup};
use anyhow::{Context, bail};
use sixbar_firmware::options::PlantModelArgs;
use sixbar_hal::{BankCommand, BankReadings};
use sixbar_ipc::gate::CommandGate;
use sixbar_ipc::rt::{
    Latency, Pacer, PacerReport, Percentiles, monotonic_ns, set_realtime_priority,
    tighten_timer_slack,
};
use sixbar_ipc::{IpcConfig, IpcError, PlantPorts, WaitMode, cleanup::termination_flag};
use sixbar_msgs::{
    CommandFlags, CommandLimits, CommandMode, PlantFlags, PlantInfoFrame, RejectionCounters,
    SensorFrame, TelemetryFrame,
};
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder};
use sixbar_plant::trajectory::TrajectoryWriter;
use sixbar_plant::{Plant, Snapshot, run_lockstep};
use std::cell::RefCell;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Which clock advances the physics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlantClock {
    /// One control period per command (deterministic).
    Lockstep,
    /// One control period per deadline of the monotonic clock.
    Realtime,
}

/// `sixbar simulate`'s setup (robot, plant configuration, controller, gait) for the plant
/// model `model` (the flags `sixbar simulate` has too, so that `sixbar demo` and `sixbar
/// simulate` simulate the same plant) at a control period of `period_us`, a gait of
/// `duration_s` and CSV rows every `every_s`.
fn simulate_setup(
    model: &PlantModelArgs,
    period_us: u64,
    duration_s: f64,
    every_s: Option<f64>,
) -> anyhow::Result<Setup> {
    let args = simulate::Args {
        duration: duration_s,
        out: None,
        every: every_s,
        json: false,
        model: model.clone(),
        bench: false,
        ensemble: false,
        record: None,
        gait: Default::default(),
    };
    Setup::at_period(&args, period_us)
}

/// Checks a control period as `sixbar plant --period-us` with the default model does (for
/// `sixbar bench`, which runs the plant at its real-time periods).
pub(super) fn check_period(period_us: u64) -> anyhow::Result<()> {
    if period_us == 0 {
        bail!("--period-us must be > 0");
    }
    u32::try_from(period_us)
        .with_context(|| format!("--period-us {period_us} does not fit a command frame"))?;
    simulate_setup(&PlantModelArgs::default(), period_us, 60.0, None).map(|_| ())
}

/// Arguments of `sixbar plant`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Instance name: the services are `sixbar/<instance>/...`.
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// iceoryx2 file prefix (default: $SIXBAR_IOX2_PREFIX, else iceoryx2's `iox2_`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Lockstep (one period per command) or real time.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: PlantClock,
    /// Control period (microseconds); must equal the firmware's.
    #[arg(long, default_value_t = 1000, value_name = "US")]
    pub period_us: u64,
    /// Serve one run only: end (report, CSV, exit 0) at the first `Hold` command instead of
    /// waiting for the next firmware. For scripts that start a plant per controller run. A
    /// firmware that dies without a Hold ends it too (report, CSV, and an error).
    #[arg(long)]
    pub once: bool,
    /// The plant model.
    #[command(flatten)]
    pub plant: PlantModelArgs,
    /// Brake (and report it) after this long without a valid command (milliseconds).
    #[arg(long, default_value_t = 20, value_name = "MS")]
    pub command_timeout_ms: u64,
    /// Publish a telemetry frame every N control periods.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub telemetry_every: u64,
    /// Lockstep: wait for commands by polling for 200 us and then sleeping in a WaitSet
    /// (`hybrid`), in a WaitSet only (`event`) or by busy polling (`busy-poll`).
    #[arg(long, default_value = "hybrid")]
    pub wait: WaitMode,
    /// Real time: busy-wait the last microseconds before each deadline instead of sleeping.
    #[arg(long, default_value_t = 0, value_name = "US")]
    pub spin_us: u64,
    /// Real time: run under SCHED_FIFO at this priority (1-99) with locked memory.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: Option<i32>,
    /// Seconds of gait to record (metrics, CSV), from the first gait command on, as
    /// `sixbar simulate --duration` does; default: everything from the first gait command.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// CSV sample period (seconds, from one control period to 0.01; default 0.01 or one
    /// control period where that is longer); needs `--out`.
    #[arg(long, value_name = "SECONDS", requires = "out")]
    pub every: Option<f64>,
    /// Write the trajectory CSV (the file of `sixbar simulate --out`), from the first command
    /// flagged `GAIT` (computed in a gait tick, `docs/protocol.md`).
    #[arg(long, value_name = "PATH")]
    pub out: Option<PathBuf>,
    /// Measure the metrics' progress along and lateral drift from this heading (radians from
    /// +x towards +y), as `sixbar simulate` does for its `--heading` or rolling goal (`sixbar
    /// demo` passes simulate's value).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    pub heading_rad: Option<f64>,
    /// Write the final report (JSON) to this file.
    #[arg(long, value_name = "PATH")]
    pub report: Option<PathBuf>,
    /// Print the final report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress messages on stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Command counters of the report.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct CommandReport {
    /// Frames that passed the gate.
    pub accepted: u64,
    /// Frames the gate rejected, by reason.
    pub rejected: RejectionCounters,
    /// Admitted commands the plant model itself refused (outside its stroke tolerance).
    pub refused_by_plant: u64,
    /// Distinct firmware sessions seen (a restarted firmware is a new one).
    pub firmware_sessions: u64,
    /// Times the brakes were engaged (command timeout or Hold).
    pub brake_events: u64,
    /// Times no command came within the command timeout.
    pub command_timeouts: u64,
}

/// Real-time statistics of the report.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct RealtimeReport {
    /// Deadlines, misses, wake-up latency, jitter.
    pub pacer: PacerReport,
    /// Time from the wake-up to the sensor frame being published.
    pub step_cost: Percentiles,
}

/// What `sixbar plant` reports at exit (and `sixbar demo` reads back).
#[derive(Clone, Debug, serde::Serialize)]
pub struct PlantReport {
    /// Instance name.
    pub instance: String,
    /// The clock.
    pub clock: PlantClock,
    /// Session id of this plant run (hex).
    pub session: String,
    /// Plant time at the end (microseconds from the gait start).
    pub time_us: u64,
    /// Control periods simulated.
    pub periods: u64,
    /// Counters.
    pub commands: CommandReport,
    /// Plant time of the first gait command: where the recording window starts (us).
    pub gait_start_us: Option<u64>,
    /// Section 3.2 metrics over the recording window.
    pub metrics: LocomotionMetrics,
    /// Rows written to `--out`.
    pub trajectory_rows: u64,
    /// Real-time statistics (real-time clock only).
    pub realtime: Option<RealtimeReport>,
    /// Ended by SIGINT/SIGTERM.
    pub terminated_by_signal: bool,
    /// Plant time at which the state stopped being finite (the integration diverged): the
    /// recording stops there, and the run ends at the next Hold with an error.
    pub diverged_at_us: Option<u64>,
}

/// Why the serving loop ended early.
#[derive(Debug)]
enum Halt {
    /// SIGINT/SIGTERM.
    Terminated,
    /// `--once`: the firmware died (its node is gone) without sending a Hold.
    FirmwareGone,
    /// The transport failed.
    Ipc(IpcError),
}

impl From<IpcError> for Halt {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

/// Everything the loops share: ports, gate, counters, flags, observers.
struct Link<'a> {
    args: &'a Args,
    ports: &'a PlantPorts,
    gate: CommandGate,
    report: CommandReport,
    flags: PlantFlags,
    last_firmware: Option<u32>,
    state_seq: u64,
    telemetry_seq: u64,
    metrics: MetricsRecorder,
    trajectory: Option<TrajectoryWriter<BufWriter<File>>>,
    io_error: Option<std::io::Error>,
    observed: u64,
    last_observed_us: Option<u64>,
    last_readings: BankReadings,
    last_rejection_log: Option<Instant>,
    last_snapshot: Option<Snapshot>,
    diverged_at_us: Option<u64>,
    gait_start_us: Option<u64>,
    record_us: Option<u64>,
}

impl<'a> Link<'a> {
    /// The link of a settled `plant` behind `ports`, recording into `trajectory` (and the
    /// metrics) for `record_us` from the gait start (`None`: until the end).
    /// `period_us` is `args.period_us` as a command frame carries it.
    fn new(
        args: &'a Args,
        ports: &'a PlantPorts,
        plant: &Plant,
        period_us: u32,
        trajectory: Option<TrajectoryWriter<BufWriter<File>>>,
        record_us: Option<u64>,
    ) -> anyhow::Result<Self> {
        Ok(Link {
            args,
            ports,
            gate: CommandGate::new(limits(plant)).with_period(period_us),
            report: CommandReport::default(),
            flags: PlantFlags::default()
                .with(PlantFlags::LOCKSTEP, args.clock == PlantClock::Lockstep),
            last_firmware: None,
            state_seq: 0,
            telemetry_seq: 0,
            metrics: match args.heading_rad {
                Some(h) if h.is_finite() => {
                    MetricsRecorder::new(plant.robot().params()).with_heading(h)
                }
                Some(h) => bail!("--heading-rad must be a finite number of radians, got {h}"),
                None => MetricsRecorder::new(plant.robot().params()),
            },
            trajectory,
            io_error: None,
            observed: 0,
            last_observed_us: None,
            last_readings: plant.readings(),
            last_rejection_log: None,
            last_snapshot: None,
            diverged_at_us: None,
            gait_start_us: None,
            record_us,
        })
    }
}

impl Link<'_> {
    /// The report of the run so far, at plant time `time_us`.
    fn report(
        &self,
        time_us: u64,
        realtime: Option<RealtimeReport>,
        terminated_by_signal: bool,
    ) -> PlantReport {
        PlantReport {
            instance: self.args.instance.clone(),
            clock: self.args.clock,
            session: format!("{:08x}", self.ports.session()),
            time_us,
            periods: time_us / self.args.period_us,
            commands: self.report,
            gait_start_us: self.gait_start_us,
            metrics: self.metrics.finish(),
            trajectory_rows: self.trajectory.as_ref().map_or(0, |w| w.rows()),
            realtime,
            terminated_by_signal,
            diverged_at_us: self.diverged_at_us,
        }
    }

    /// At a Hold (a firmware finished), or when a dead firmware's node was removed: the CSV
    /// rows so far go to the file, and `--report` describes the run up to plant time `time_us`,
    /// so that a plant that dies later loses nothing of it.
    fn checkpoint(&mut self, time_us: u64) {
        if let Some(w) = self.trajectory.as_mut()
            && self.io_error.is_none()
            && let Err(e) = w.flush()
        {
            self.io_error = Some(e);
        }
        if let Some(p) = &self.args.report
            && let Err(e) = write_report(p, &self.report(time_us, None, false))
        {
            self.log(time_us, format_args!("writing the report failed: {e:#}"));
        }
    }

    fn log(&self, t_us: u64, msg: std::fmt::Arguments<'_>) {
        if !self.args.quiet {
            eprintln!(
                "sixbar-plant[{}] t={:.3}s: {msg}",
                self.args.instance,
                t_us as f64 * 1e-6
            );
        }
    }

    fn rejected_total(&self) -> u32 {
        self.gate
            .counters()
            .total()
            .saturating_add(self.report.refused_by_plant.min(u64::from(u32::MAX)) as u32)
    }

    /// Publishes the readings as a sensor frame answering the last admitted command, stamped
    /// with `CLOCK_MONOTONIC` just before it is sent.
    fn publish_state(&mut self, r: &BankReadings) -> Result<(), IpcError> {
        self.last_readings = *r;
        self.state_seq += 1;
        let mut f = SensorFrame::new(
            self.ports.session(),
            self.state_seq,
            self.gate.last_sequence(),
            r,
        );
        f.flags = self.flags.0;
        f.rejected_commands = self.rejected_total();
        // last, so that the firmware's sensor data age spans publish -> command; latency
        // metadata only, the readings (and so the lockstep trajectory) do not depend on it
        f.publish_monotonic_ns = monotonic_ns();
        // the configuration first: a controller that has the plant's state has it too
        self.ports.serve_info()?;
        self.ports.state.send(&f)?;
        Ok(())
    }

    /// Takes pending command frames: up to and including the first admitted one (`first`,
    /// lockstep: every command is one period, in order), or all of them, returning the newest
    /// admitted (real time: the latest setpoint wins).
    fn take_commands(&mut self, t_us: u64, first: bool) -> Option<(CommandMode, BankCommand)> {
        let mut newest = None;
        while !(first && newest.is_some()) {
            let f = match self.ports.commands.try_recv() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(e) => {
                    self.log(t_us, format_args!("receiving commands failed: {e}"));
                    break;
                }
            };
            match self.gate.admit(&f) {
                Ok(a) => {
                    if self.last_firmware != Some(f.header.session) {
                        self.last_firmware = Some(f.header.session);
                        self.report.firmware_sessions += 1;
                        self.log(
                            t_us,
                            format_args!(
                                "firmware session {:08x} from command #{}",
                                f.header.session, a.sequence
                            ),
                        );
                    }
                    self.report.accepted += 1;
                    self.flags = self.flags.with_rejection(None);
                    if a.mode == CommandMode::Track && f.flags().has(CommandFlags::GAIT) {
                        self.start_window(t_us);
                    }
                    newest = Some((a.mode, a.command));
                }
                Err(r) => {
                    self.flags = self.flags.with_rejection(Some(&r));
                    // one line per second at most: a flood of bad frames must not flood stderr
                    if self
                        .last_rejection_log
                        .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
                    {
                        self.last_rejection_log = Some(Instant::now());
                        self.log(
                            t_us,
                            format_args!(
                                "rejected command #{}: {r} ({} rejected so far)",
                                f.header.sequence,
                                self.gate.counters().total()
                            ),
                        );
                    }
                }
            }
        }
        self.report.rejected = self.gate.counters();
        newest
    }

    /// Engages or releases the brakes' flags (`timeout`: because commands stopped), logging why.
    fn set_braked(&mut self, t_us: u64, on: bool, timeout: bool, why: &str) {
        if on && !self.flags.has(PlantFlags::BRAKED) {
            self.report.brake_events += 1;
            if timeout {
                self.report.command_timeouts += 1;
            }
            self.log(t_us, format_args!("brakes on ({why})"));
        } else if !on && self.flags.has(PlantFlags::BRAKED) {
            self.log(t_us, format_args!("brakes off"));
        }
        self.flags = self
            .flags
            .with(PlantFlags::BRAKED, on)
            .with(PlantFlags::COMMAND_TIMEOUT, on && timeout);
    }

    /// Opens the recording window at plant time `t_us`, the time of the first gait command
    /// (as `sixbar simulate` starts recording at its first gait tick), and records the state of
    /// that instant, which was observed before the command said that the gait runs.
    fn start_window(&mut self, t_us: u64) {
        if self.gait_start_us.is_some() {
            return;
        }
        self.gait_start_us = Some(t_us);
        self.log(t_us, format_args!("the gait started: recording from here"));
        if let Some(s) = self.last_snapshot.filter(|s| s.time_us == t_us) {
            self.record(&s);
        }
    }

    /// Records a snapshot into the metrics and the CSV if it lies inside the window
    /// `[gait start, gait start + --duration]`, with the time counted from the gait start.
    fn record(&mut self, snap: &Snapshot) {
        let Some(start) = self.gait_start_us else {
            return;
        };
        if snap.time_us < start || self.record_us.is_some_and(|d| snap.time_us > start + d) {
            return;
        }
        let s = Snapshot {
            time_us: snap.time_us - start,
            ..*snap
        };
        self.metrics.record(&s);
        if let Some(w) = self.trajectory.as_mut()
            && self.io_error.is_none()
            && let Err(e) = w.record(&s)
        {
            self.io_error = Some(e);
        }
    }

    /// Publishes telemetry every `telemetry_every` observations and records the snapshot. The
    /// same instant is observed once.
    fn observe(&mut self, plant: &Plant) {
        let snap = plant.snapshot();
        if self.last_observed_us == Some(snap.time_us) {
            return;
        }
        self.last_observed_us = Some(snap.time_us);
        if self.diverged_at_us.is_none() && !plant.is_finite() {
            self.diverged_at_us = Some(snap.time_us);
            self.log(
                snap.time_us,
                format_args!(
                    "error: {}; the recording (CSV, metrics) stops here, and the run ends at \
                     the next Hold or silence",
                    simulate::diverged_text(plant.config().dt_s)
                ),
            );
        }
        // the sensor frames still go out (a firmware faults on their non-finite readings),
        // but nothing non-finite is recorded
        if self.diverged_at_us.is_none() {
            self.last_snapshot = Some(snap);
            self.record(&snap);
        }
        if self
            .observed
            .is_multiple_of(self.args.telemetry_every.max(1))
        {
            self.telemetry_seq += 1;
            let t = telemetry_frame(
                &snap,
                self.ports.session(),
                self.telemetry_seq,
                &self.gate,
                self.report.accepted,
                self.flags,
            );
            if let Err(e) = self.ports.telemetry.send(&t) {
                self.log(
                    snap.time_us,
                    format_args!("publishing telemetry failed: {e}"),
                );
            }
        }
        self.observed += 1;
    }

    /// `--once` and a firmware had connected, but nobody publishes commands any more: it died
    /// without a Hold (its node was cleaned up while the plant was silent).
    fn once_and_firmware_gone(&self) -> bool {
        self.args.once && self.last_firmware.is_some() && self.ports.commands.publishers() == 0
    }

    /// While waiting for commands: serve late subscribers, and remove dead nodes' resources.
    fn while_silent(&mut self, t_us: u64, last_cleanup: &mut Option<Instant>) {
        let _ = self.ports.serve_late_joiners();
        if last_cleanup.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            *last_cleanup = Some(Instant::now());
            let n = self.ports.endpoint().cleanup_dead_nodes();
            if n > 0 {
                self.log(
                    t_us,
                    format_args!("removed the stale resources of {n} dead node(s)"),
                );
                // a firmware that died sent no Hold: its run is put on disk now
                self.checkpoint(t_us);
            }
        }
    }
}

/// The ground-truth frame of a snapshot.
pub fn telemetry_frame(
    s: &Snapshot,
    session: u32,
    sequence: u64,
    gate: &CommandGate,
    commands_applied: u64,
    flags: PlantFlags,
) -> TelemetryFrame {
    let mut t =
        sixbar_record::capture::telemetry_from_snapshot(s, session, sequence, gate.last_sequence());
    t.commands_applied = commands_applied;
    t.rejections = gate.counters();
    t.flags = flags.0;
    t
}

/// What the plant tells every controller about itself ([`PlantInfoFrame`]): the period and
/// stroke its gate checks commands against, its step and actuator limits, its clock.
fn plant_info(plant: &Plant, period_us: u32, lockstep: bool) -> PlantInfoFrame {
    let p = plant.robot().params();
    let a = &plant.config().actuator;
    PlantInfoFrame::new(
        0,
        period_us,
        (plant.config().dt_s * 1e9).round() as u32,
        (p.bar_length_m, p.bar_max_length_m),
        a.command_tolerance_m,
        a.max_speed_m_s,
        a.max_force_n,
        lockstep,
    )
}

/// The gate's stroke: the plant's own, widened by its command tolerance.
fn limits(plant: &Plant) -> CommandLimits {
    let p = plant.robot().params();
    let tol = plant.config().actuator.command_tolerance_m;
    CommandLimits {
        min_length_m: (p.bar_length_m - tol) as f32,
        max_length_m: (p.bar_max_length_m + tol) as f32,
    }
}

/// Runs `sixbar plant`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let stop = termination_flag()?;
    if args.period_us == 0 {
        bail!("--period-us must be > 0");
    }
    if args.command_timeout_ms == 0 {
        bail!(
            "--command-timeout-ms must be > 0 (the plant would brake between every two commands)"
        );
    }
    sixbar_firmware::options::check_spin_us(args.spin_us, args.period_us, "plant")?;
    if args.telemetry_every == 0 {
        bail!("--telemetry-every must be at least 1 (a telemetry frame every N control periods)");
    }
    let period_u32 = u32::try_from(args.period_us).with_context(|| {
        format!(
            "--period-us {} does not fit a command frame",
            args.period_us
        )
    })?;
    // simulate's setup validates the options and the recording window the same way, with the
    // plant model at this period (the step: `--dt`, or the default one that divides it)
    let setup = simulate_setup(
        &args.plant,
        args.period_us,
        args.duration.unwrap_or(60.0),
        args.every,
    )?;
    let record_us = args.duration.map(|_| setup.duration_us);
    if let Some(p) = &args.report {
        // checked now, not after the run: the report is written where write_report writes it
        let tmp = p.with_extension("partial");
        File::create(&tmp).with_context(|| format!("creating {} (for --report)", tmp.display()))?;
        let _ = std::fs::remove_file(&tmp);
    }
    let mut plant = Plant::new(setup.robot.clone(), setup.plant)?;
    let ipc = IpcConfig::from_args(&args.instance, args.prefix.as_deref())?;
    let ports = PlantPorts::open(&ipc).context("opening the plant's iceoryx2 ports")?;
    let trajectory = match &args.out {
        None => None,
        Some(p) => {
            let f = File::create(p).with_context(|| format!("creating {}", p.display()))?;
            Some(
                TrajectoryWriter::new(BufWriter::new(f), setup.every_us)
                    .with_context(|| format!("writing {}", p.display()))?,
            )
        }
    };
    let settle = plant.settle();
    simulate::check_settled(&plant, setup.plant.dt_s)?;
    // the digest of the model as the options gave it, which a firmware given the same options
    // computes alike (its recording's header describes them)
    let model_digest = sixbar_firmware::options::model_digest(setup.robot.params(), &setup.plant);
    ports
        .publish_info(
            &plant_info(&plant, period_u32, args.clock == PlantClock::Lockstep)
                .with_model_digest(model_digest),
        )
        .context("publishing the plant's configuration")?;
    let mut link = Link::new(&args, &ports, &plant, period_u32, trajectory, record_us)?;
    link.log(
        0,
        format_args!(
            "session {:08x}, settled on {} ({}), {} clock, period {} us",
            ports.session(),
            sixbar_plant::face_name(&settle.rest_face),
            if settle.converged {
                "converged"
            } else {
                "NOT converged"
            },
            match args.clock {
                PlantClock::Lockstep => "lockstep",
                PlantClock::Realtime => "real-time",
            },
            args.period_us
        ),
    );

    if args.clock == PlantClock::Realtime
        && let Some(p) = args.rt_priority
    {
        set_realtime_priority(p).with_context(|| format!("SCHED_FIFO priority {p}"))?;
    }
    let (halt, realtime) = match args.clock {
        PlantClock::Lockstep => (
            serve_lockstep(&mut plant, &RefCell::new(&mut link), &stop),
            None,
        ),
        PlantClock::Realtime => {
            let (h, rt) = serve_realtime(&mut plant, &mut link, &stop);
            (h, Some(rt))
        }
    };
    if let Some(Halt::Ipc(e)) = &halt {
        link.log(plant.time_us(), format_args!("transport failed: {e}"));
    }
    let csv_context = || {
        let path = args.out.as_deref().unwrap_or(Path::new("--out"));
        format!("writing the trajectory CSV {}", path.display())
    };
    let report = link.report(
        plant.time_us(),
        realtime,
        matches!(halt, Some(Halt::Terminated)),
    );
    if let Some(w) = link.trajectory.take() {
        w.finish().with_context(csv_context)?;
    }
    if let Some(e) = link.io_error.take() {
        return Err(e).with_context(csv_context);
    }
    if let Some(p) = &args.report {
        write_report(p, &report)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    if report.gait_start_us.is_none() && report.commands.accepted > 0 {
        link.log(
            report.time_us,
            format_args!(
                "warning: no accepted command carried the GAIT flag, so nothing was recorded \
                 (metrics{}): the recording starts at the first command computed in a gait tick \
                 (`CommandFlags::GAIT`, docs/protocol.md); a controller of your own sets it on \
                 the commands of its run",
                if args.out.is_some() { ", CSV rows" } else { "" }
            ),
        );
    }
    link.log(
        report.time_us,
        format_args!(
            "done: {} periods, {} commands accepted, {} rejected, {} firmware session(s)",
            report.periods,
            report.commands.accepted,
            report.commands.rejected.total(),
            report.commands.firmware_sessions
        ),
    );
    match (halt, report.diverged_at_us) {
        (Some(Halt::Ipc(e)), _) => Err(e.into()),
        (Some(Halt::FirmwareGone), _) => bail!(
            "--once: the firmware died without a Hold (its node is gone) at t = {:.3} s; the \
             report and the CSV hold the run up to there",
            report.time_us as f64 * 1e-6
        ),
        (_, Some(t)) => bail!(
            "{} (at t = {:.3} s); the report and the CSV hold the run up to there",
            simulate::diverged_text(plant.config().dt_s),
            t as f64 * 1e-6
        ),
        _ => Ok(()),
    }
}

fn write_report(path: &Path, report: &PlantReport) -> anyhow::Result<()> {
    let tmp = path.with_extension("partial");
    let mut f =
        BufWriter::new(File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?);
    serde_json::to_writer_pretty(&mut f, report)?;
    writeln!(f)?;
    f.flush()?;
    drop(f);
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Lockstep: runs of [`run_lockstep`] until SIGINT/SIGTERM; each run ends with a Hold command
/// (the firmware finished), and the next one continues from the same plant state.
fn serve_lockstep(
    plant: &mut Plant,
    link: &RefCell<&mut Link<'_>>,
    stop: &AtomicBool,
) -> Option<Halt> {
    let args = link.borrow().args;
    let waiter = match link.borrow().ports.command_waiter(args.wait) {
        Ok(w) => w,
        Err(e) => return Some(Halt::Ipc(e)),
    };
    let command_timeout = Duration::from_millis(args.command_timeout_ms);
    loop {
        let result = run_lockstep(
            plant,
            u64::MAX,
            |t_us, r| -> Result<Option<BankCommand>, Halt> {
                let mut l = link.borrow_mut();
                l.publish_state(r)?;
                let since = Instant::now();
                let mut last_beat = since;
                let mut last_cleanup = None;
                loop {
                    match l.take_commands(t_us, true) {
                        Some((CommandMode::Track, cmd)) => {
                            l.set_braked(t_us, false, false, "");
                            return Ok(Some(cmd));
                        }
                        Some((CommandMode::Hold, _)) => {
                            l.set_braked(t_us, true, false, "Hold command: the firmware finished");
                            l.publish_state(r)?;
                            return Ok(None);
                        }
                        None => {}
                    }
                    if stop.load(Ordering::Relaxed) {
                        return Err(Halt::Terminated);
                    }
                    let silent = since.elapsed();
                    if silent >= command_timeout && l.diverged_at_us.is_some() {
                        // the firmware has stopped (or died) on the diverged state
                        return Ok(None);
                    }
                    if silent >= command_timeout {
                        if !l.flags.has(PlantFlags::COMMAND_TIMEOUT) {
                            l.set_braked(t_us, true, true, "no commands: simulated time waits");
                            l.publish_state(r)?;
                            last_beat = Instant::now();
                        } else if last_beat.elapsed() >= Duration::from_millis(100) {
                            // heartbeat: observers see the flags, a new firmware sees the state
                            l.publish_state(r)?;
                            last_beat = Instant::now();
                        }
                        l.while_silent(t_us, &mut last_cleanup);
                        if l.once_and_firmware_gone() {
                            return Err(Halt::FirmwareGone);
                        }
                    } else {
                        let _ = l.ports.serve_late_joiners();
                    }
                    let budget = if silent >= command_timeout {
                        Duration::from_millis(10)
                    } else {
                        command_timeout - silent
                    };
                    waiter.wait(budget.min(Duration::from_millis(10)))?;
                }
            },
            |p| link.borrow_mut().observe(p),
        );
        match result {
            // a run ended with a Hold (or silence after a divergence): put it on disk; the
            // other endings write the final report at once
            Ok(_) => {
                link.borrow_mut().checkpoint(plant.time_us());
                if args.once || link.borrow().diverged_at_us.is_some() {
                    return None;
                }
            }
            Err(h) => return Some(h),
        }
    }
}

/// Real time: one period of physics per deadline with the newest admitted command.
fn serve_realtime(
    plant: &mut Plant,
    link: &mut Link<'_>,
    stop: &AtomicBool,
) -> (Option<Halt>, RealtimeReport) {
    tighten_timer_slack();
    let args = link.args;

    let period = args.period_us;
    let command_timeout = Duration::from_millis(args.command_timeout_ms);
    let mut pacer = Pacer::new(
        Duration::from_micros(period),
        Duration::from_micros(args.spin_us),
    );
    let mut step_cost = Latency::default();
    // no firmware yet: the bars are held until the first command
    plant.set_brakes(true);
    link.set_braked(0, true, false, "no firmware yet");
    link.observe(plant);
    let mut last_command: Option<Instant> = None;
    let mut last_cleanup = None;
    // `--once`: the Hold came; this period is published, then the run ends
    let mut held = false;
    let halt = loop {
        if stop.load(Ordering::Relaxed) {
            break Some(Halt::Terminated);
        }
        if held {
            break None;
        }
        pacer.wait();
        let woke = Instant::now();
        let t = plant.time_us();
        match link.take_commands(t, false) {
            Some((CommandMode::Track, cmd)) => {
                last_command = Some(woke);
                last_cleanup = None; // the next silence cleans up at once
                if link.flags.has(PlantFlags::BRAKED) {
                    plant.set_brakes(false);
                    link.set_braked(t, false, false, "");
                }
                if plant.apply_command(&cmd).is_err() {
                    link.report.refused_by_plant += 1;
                }
            }
            Some((CommandMode::Hold, _)) => {
                last_command = Some(woke);
                plant.set_brakes(true);
                link.set_braked(t, true, false, "Hold command");
                link.checkpoint(plant.time_us());
                held = args.once || link.diverged_at_us.is_some();
            }
            None => {
                let silent =
                    last_command.is_none_or(|at| woke.duration_since(at) >= command_timeout);
                if silent && link.diverged_at_us.is_some() {
                    break None;
                }
                if silent {
                    if last_command.is_some() && !link.flags.has(PlantFlags::COMMAND_TIMEOUT) {
                        plant.set_brakes(true);
                        link.set_braked(t, true, true, "no commands within the command timeout");
                    }
                    link.while_silent(t, &mut last_cleanup);
                    if link.once_and_firmware_gone() {
                        break Some(Halt::FirmwareGone);
                    }
                }
            }
        }
        plant.advance(period);
        let r = plant.readings();
        if let Err(e) = link.publish_state(&r) {
            break Some(Halt::Ipc(e));
        }
        step_cost.record(woke.elapsed());
        link.observe(plant);
    };
    (
        halt,
        RealtimeReport {
            pacer: pacer.report(),
            step_cost: step_cost.percentiles(),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use sixbar_firmware::options::FrictionDirection;
    use sixbar_plant::{PreloadPose, StringLaw};

    /// Parses `sixbar plant ARGS` the way the CLI does.
    fn try_parse(args: &[String]) -> Result<Args, clap::Error> {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            a: Args,
        }
        <Cli as clap::Parser>::try_parse_from(
            std::iter::once("plant".to_string()).chain(args.iter().cloned()),
        )
        .map(|c| c.a)
    }

    fn parse(args: &[String]) -> Args {
        try_parse(args).unwrap()
    }

    /// A plant whose state stops being finite records nothing from there on (no NaN rows, the
    /// metrics of the finite part) and says when it happened; the run then ends with an error.
    #[test]
    fn a_diverged_state_stops_the_recording() {
        let prefix = format!("sxdiv{}_", std::process::id());
        let args = parse(&[
            "--instance".into(),
            "unit-diverge".into(),
            "--prefix".into(),
            prefix,
            "-q".into(),
        ]);
        let ipc = IpcConfig::from_args(&args.instance, args.prefix.as_deref()).unwrap();
        let ports = PlantPorts::open(&ipc).unwrap();
        let mut plant = Plant::paper();
        plant.settle();
        let mut link = Link::new(&args, &ports, &plant, 1000, None, None).unwrap();
        link.observe(&plant);
        link.start_window(plant.time_us());
        for _ in 0..20 {
            plant.advance(1000);
            link.observe(&plant);
        }
        let before = link.metrics.finish();
        assert!(link.diverged_at_us.is_none() && before.duration_s > 0.0);
        // a state no integration survives
        let s = plant.snapshot();
        plant.set_state(&s.nodes_m, &[[1e300; 3]; 12]).unwrap();
        plant.advance(1000);
        plant.advance(1000);
        assert!(!plant.is_finite());
        link.observe(&plant);
        assert_eq!(link.diverged_at_us, Some(plant.time_us()));
        let after = link.metrics.finish();
        assert_eq!(
            after.duration_s, before.duration_s,
            "nothing recorded after it"
        );
        assert!(after.distance_m.is_finite());
        assert!(
            link.last_snapshot
                .is_some_and(|s| s.nodes_m.iter().flatten().all(|c| c.is_finite()))
        );
    }

    #[test]
    fn a_step_is_checked_against_the_plants_own_control_period() {
        let model = PlantModelArgs {
            dt: Some(3e-4),
            ..Default::default()
        };
        // 0.3 ms divides a 300 us period but not simulate's 1 ms one
        let setup = simulate_setup(&model, 300, 1.0, Some(0.01)).expect("0.3 ms divides 300 us");
        assert_eq!(setup.plant.control_period_us, 300);
        assert_eq!(setup.plant.dt_s, 3e-4);
        let Err(err) = simulate_setup(&model, 1000, 1.0, None) else {
            panic!("0.3 ms does not divide 1 ms");
        };
        assert!(format!("{err:#}").contains("dt_s"), "{err:#}");
        // without --dt: the default step, or the largest below it that divides the period
        let setup = simulate_setup(&PlantModelArgs::default(), 200, 1.0, None).unwrap();
        assert_eq!(setup.plant.dt_s, 1e-4);
        assert_eq!(setup.every_us, 10_000, "10 ms rows by default");
    }

    #[test]
    fn without_every_a_long_period_gives_a_row_per_period() {
        let model = PlantModelArgs::default();
        let setup = simulate_setup(&model, 20_000, 1.0, None).unwrap();
        assert_eq!(setup.every_us, 20_000);
        // a shorter period asked for explicitly is still refused, a multiple accepted
        let Err(err) = simulate_setup(&model, 20_000, 1.0, Some(0.01)) else {
            panic!("--every 0.01 with a 20 ms period");
        };
        assert!(format!("{err:#}").contains("--every 0.02"), "{err:#}");
        assert_eq!(
            simulate_setup(&model, 20_000, 1.0, Some(0.02))
                .unwrap()
                .every_us,
            20_000
        );
    }

    #[test]
    fn options_round_trip_through_arguments() {
        let o = PlantModelArgs {
            robot: Some("r.toml".into()),
            dt: Some(2.5e-4),
            string_law: StringLaw::TensionOnly,
            preload_pose: Some(PreloadPose::Table2),
            rest_face: Some([4, 10, 11]),
            friction_direction: FrictionDirection::Explicit,
        };
        let a = o.to_args();
        assert_eq!(
            a,
            [
                "--string-law",
                "tension-only",
                "--robot",
                "r.toml",
                "--dt",
                "0.00025",
                "--preload-pose",
                "table2",
                "--rest-face",
                "5,11,12",
                "--friction-direction",
                "explicit"
            ]
        );
        assert_eq!(parse(&a).plant, o);
        assert!(!o.config(1000).friction.implicit_direction);
        let d = parse(&[]);
        assert_eq!(
            (d.plant.string_law, d.plant.rest_face, d.clock, d.period_us),
            (StringLaw::Bidirectional, None, PlantClock::Lockstep, 1000)
        );
        // the default friction direction is implicit, and a child gets no flag for it
        assert!(d.plant.config(1000).friction.implicit_direction);
        assert!(
            !d.plant
                .to_args()
                .iter()
                .any(|a| a == "--friction-direction")
        );
        let bad = ["--friction-direction".to_string(), "sideways".to_string()];
        assert!(try_parse(&bad).is_err());
    }

    #[test]
    fn telemetry_carries_the_snapshot_exactly() {
        let mut plant = Plant::paper();
        plant.settle();
        plant.advance(3000);
        let s = plant.snapshot();
        let gate = CommandGate::new(limits(&plant));
        let t = telemetry_frame(&s, 7, 3, &gate, 2, PlantFlags(PlantFlags::LOCKSTEP));
        assert_eq!(t.node_position_m, s.nodes_m);
        assert_eq!(t.string_tension_n, s.string_tensions_n);
        assert_eq!(t.center_of_mass_m, s.com_m);
        assert_eq!(
            (
                t.time_us,
                t.header.session,
                t.header.sequence,
                t.commands_applied
            ),
            (3000, 7, 3, 2)
        );
        assert!(t.flags().has(PlantFlags::LOCKSTEP));
        let l = limits(&plant);
        assert!(l.min_length_m <= 0.18 && l.max_length_m >= 0.26);
    }
}
