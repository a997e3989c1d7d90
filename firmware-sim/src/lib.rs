//! `sixbar-firmware` (also `sixbar firmware`): the `no_std` gait controller of `sixbar-control`
//! in a fixed-rate loop on the shared-memory HAL, as a firmware would run it on hardware.
//!
//! The controller sees only the HAL's `ActuatorBank`; here it is `sixbar_ipc::bank::IpcBank`
//! (command frames out, sensor frames in over iceoryx2), driven as `sixbar_control::drive` does
//! (read, tick, command), with each tick's state and gait flag written into its command frame.
//! A run ends after `--ticks`, after `--duration` seconds of gait from the first gait tick (the
//! window of `sixbar simulate --duration`), or, without either, in lockstep when the gait is
//! over and the bars are retracted, in real time on SIGINT/SIGTERM. Two clocks:
//! * `--clock lockstep` (default): controller time is the plant's simulated time; each tick
//!   waits for the plant's answer to the previous command (the plant advances one period per
//!   command), so the run is deterministic and as fast as the machine goes;
//! * `--clock realtime`: ticks at absolute deadlines `k * period` of the monotonic clock
//!   (`clock_nanosleep(TIMER_ABSTIME)`); each tick takes the plant's newest sensor frame.
//!   Deadline misses, wake-up latency, period jitter, the age of the sensor data (the plant's
//!   `CLOCK_MONOTONIC` publish stamp of the frame a command was computed from, to this
//!   process's `CLOCK_MONOTONIC` when the command is sent) and the tick cost are measured and
//!   reported.
//!
//! The gait is any of `sixbar simulate`'s ([`options`], the same options and validation): a
//! timetable (Table 4 by default, `--gait FILE`) or the closed-loop rolling gait (`--gait
//! rolling` with `--heading`/`--goto`, `--window`, `--full-stroke`, `--overlap`), whose
//! face/action table is derived from the robot (`--robot`) at start-up. Both run through the
//! same generic loop.
//!
//! Faults: no sensor frame for `--sensor-timeout-ms` (default 10 ms) is a `Timeout` from the
//! bank; the controller then enters `Fault(sensor timeout)` and holds the bars. When a new
//! plant session appears (the plant restarted) the firmware re-homes: emergency stop (if not
//! faulted), reset, start (unless `--no-recover`). Operator commands arrive on the operator
//! service (`sixbar ctl`); each frame is answered on the operator_ack service as soon as it is
//! handled, with its outcome and the controller state after it. SIGINT/SIGTERM end the loop
//! cleanly: a last `Hold` command asks the plant to brake, the summary is printed, the shared
//! memory is released.
//!
//! Recording (`--record PATH`, `docs/recording.md`): the run log of `sixbar simulate --record`,
//! written by the recorder thread of `sixbar-record` (the loop never waits for the disk): every
//! operator command, the readings each tick got and the command it computed, and the plant's
//! telemetry (subscribed to, decimated to every 10th period). The header describes the
//! controller and gait for `sixbar replay`, and the plant as given by `--robot`, `--dt`,
//! `--string-law`, `--rest-face` (the plant process's own options: `sixbar demo` passes the
//! same to both). The log is closed on every way out of the loop (end of run, error, signal);
//! a plant that dies mid-run leaves a log that ends in sensor faults.

#![warn(missing_docs)]

pub mod options;
pub mod rolling_report;

use anyhow::{Context, bail};
pub use clap::Parser;
use clap::ValueEnum;
pub use options::PlantModelArgs;
use options::{
    GaitChoice, GaitOptions, Stroke, TableInputs, controller_config, new_controller, rolling_table,
};
use rolling_report::{RollingLog, RollingReport};
use sixbar_control::{
    CommandDigest, Controller, ControllerConfig, Gait, OperatorCommand, RollingGait, State,
    StateKind, TickOutput,
};
use sixbar_hal::{ActuatorBank, Error as _};
use sixbar_ipc::bank::{BankOptions, BankStats, FirmwarePorts, IpcBank, Pacing};
use sixbar_ipc::cleanup::termination_flag;
use sixbar_ipc::rt::{
    Latency, Pacer, PacerReport, Percentiles, monotonic_ns, set_realtime_priority,
    tighten_timer_slack,
};
use sixbar_ipc::{IpcConfig, IpcError, Rx, TelemetryFrame, WaitMode};
use sixbar_msgs::{
    CommandLimits, Frame, FrameKind, OperatorOutcome, PlantFlags, PlantMismatch, SensorFrame,
};
use sixbar_record::capture::{RunCapture, rolling_header, run_header};
use sixbar_record::{Header, RecordStats};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Which clock paces the control loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// Simulated time: one period per plant answer (deterministic).
    Lockstep,
    /// Wall-clock deadlines on the monotonic clock.
    Realtime,
}

/// The sixbar firmware: the gait controller over the shared-memory HAL.
#[derive(Parser, Debug)]
#[command(name = "sixbar-firmware", version, about)]
pub struct Args {
    /// Instance name: the services are `sixbar/<instance>/...`.
    #[arg(long, default_value = "default")]
    instance: String,
    /// iceoryx2 file prefix (default: $SIXBAR_IOX2_PREFIX, else iceoryx2's `iox2_`).
    #[arg(long)]
    prefix: Option<String>,
    /// Lockstep (simulated time) or real time.
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: Clock,
    /// Control period (microseconds); must equal the plant's.
    #[arg(long, default_value_t = 1000, value_name = "US")]
    period_us: u32,
    /// Run this many control ticks, then stop (overrides `--duration`).
    #[arg(long, conflicts_with = "duration")]
    ticks: Option<u64>,
    /// Seconds of gait to run, counted from the first gait tick (as `sixbar simulate
    /// --duration`), then stop; if the gait never starts, stop `--duration` + 10 s after the
    /// start. Default: until the gait is over and the bars are retracted.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Retracted end of the stroke, also the homing length and the gait's `-` length (m);
    /// default: the robot's bar length (0.18).
    #[arg(long, value_name = "M", value_parser = options::parse_length_m)]
    min_length_m: Option<f32>,
    /// Extended end of the stroke, the gait's `+` length (m); default: the robot's longest
    /// extension (0.26).
    #[arg(long, value_name = "M", value_parser = options::parse_length_m)]
    max_length_m: Option<f32>,
    /// Silence of the plant after which the controller faults (milliseconds). In real time
    /// this is also how old the newest sensor frame may be.
    #[arg(long, default_value_t = 10, value_name = "MS")]
    sensor_timeout_ms: u64,
    /// Lockstep only: how long to wait for the plant's answer before a tick gets a Timeout
    /// (milliseconds of wall time; generous because simulated time does not pass meanwhile).
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    lockstep_timeout_ms: u64,
    /// Lockstep only: end with an error when no command was answered for this long (seconds of
    /// wall time): the plant died or hangs, refuses every command (a different stroke or
    /// control period), or the controller has no command to send (it faulted at once).
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    lockstep_give_up_s: f64,
    /// How long to wait for the plant at start-up (milliseconds).
    #[arg(long, default_value_t = 10_000, value_name = "MS")]
    connect_timeout_ms: u64,
    /// Wait for answers by polling for 200 us and then sleeping in a WaitSet (`hybrid`), in a
    /// WaitSet only (`event`) or by busy polling (`busy-poll`).
    #[arg(long, default_value = "hybrid")]
    wait: WaitMode,
    /// Real time: busy-wait the last microseconds before each deadline instead of sleeping.
    #[arg(long, default_value_t = 0, value_name = "US")]
    spin_us: u64,
    /// Real time: run under SCHED_FIFO at this priority (1-99) with locked memory.
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(i32).range(1..=99))]
    rt_priority: Option<i32>,
    /// Do not send Start after connecting (wait for `sixbar ctl start`).
    #[arg(long)]
    no_autostart: bool,
    /// Do not re-home automatically when the plant restarts (wait for `sixbar ctl reset`).
    #[arg(long)]
    no_recover: bool,
    /// The gait (the options of `sixbar simulate`).
    #[command(flatten)]
    gait: GaitOptions,
    /// The plant model.
    #[command(flatten)]
    model: PlantModelArgs,
    /// Record the run to a log for `sixbar replay`, `export` and `report` (docs/recording.md).
    #[arg(long, value_name = "PATH")]
    record: Option<PathBuf>,
    /// The `source` written into the log header (`sixbar demo` says `demo`).
    #[arg(long, default_value = "firmware", hide = true)]
    record_source: String,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// No progress messages on stderr.
    #[arg(long, short)]
    quiet: bool,
}

/// The exit status of a firmware whose run ended with its controller in `Fault` (an emergency
/// stop, a sensor timeout, an actuator fault that no operator reset): the run happened and its
/// summary and log are complete, but a software-in-the-loop script should not count it a pass.
/// Errors (the run could not happen or broke off) exit with 1.
pub const EXIT_FAULTED: u8 = 3;

/// A controller fault as the firmware's summary and `sixbar simulate` report it (`fault`):
/// when, on the controller clock (microseconds), and why. One wording, so that the demo and
/// simulate report the same fault the same way.
pub fn fault_text(time_us: u64, reason: &sixbar_control::FaultReason) -> String {
    format!(
        "controller fault at {:.3} s: {reason}",
        time_us as f64 * 1e-6
    )
}

/// How a run that did not fail ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RunEnd {
    /// The controller was not in `Fault` at the end (or the plant never came).
    Clean,
    /// The controller was in `Fault` at the end; `state` as the summary's `final_state_debug`.
    Faulted {
        /// The final state, e.g. `Fault(SensorTimeout)`.
        state: String,
    },
}

/// How a run that ended in `Fault` is told: the final `state` (`Debug`, e.g.
/// `Fault(EmergencyStop)`) after the fault it ended in (`last`), and the run's `first` fault
/// where an operator or a recovery reset that one since.
pub fn ended_in_fault(state: &str, first: Option<&str>, last: Option<&str>) -> String {
    match (last.or(first), first) {
        (Some(l), Some(f)) if f != l => {
            format!("{state} after the {l} (its first fault, reset since: the {f})")
        }
        (Some(l), _) => format!("{state} after the {l}"),
        (None, _) => state.to_string(),
    }
}

/// Runs the firmware and maps the result to an exit code (errors are printed; a run that ended
/// faulted exits with [`EXIT_FAULTED`]).
pub fn main_with(args: Args) -> ExitCode {
    let quiet = args.quiet;
    match run(args) {
        Ok(RunEnd::Clean) => ExitCode::SUCCESS,
        Ok(RunEnd::Faulted { state }) => {
            if !quiet {
                eprintln!("sixbar-firmware: the run ended with the controller in {state}");
            }
            ExitCode::from(EXIT_FAULTED)
        }
        Err(e) => {
            eprintln!("sixbar-firmware: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs a binary's `main` body so that a failed write to stdout ends it cleanly instead of
/// with a panic: `print!` panics when stdout is gone (`sixbar model | head -1`) or full
/// (`> /dev/full`). The panic unwinds as usual, so files being written (a recording, a CSV) are
/// flushed and closed by their destructors, and then, instead of the panic message and exit
/// code 101: a closed pipe exits quietly with 141 (128 + SIGPIPE, as a shell reports `cat` in
/// the same place), any other write error prints `error: ...` and exits with `error_code`.
/// Every other panic is reported and propagated as before.
pub fn exit_cleanly_on_stdout_failure(
    error_code: u8,
    main: impl FnOnce() -> ExitCode + std::panic::UnwindSafe,
) -> ExitCode {
    fn stdout_failure(payload: &(dyn std::any::Any + Send)) -> Option<&str> {
        let msg = payload
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| payload.downcast_ref::<&str>().copied())?;
        msg.starts_with("failed printing to stdout").then_some(msg)
    }
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if stdout_failure(info.payload()).is_none() {
            default_hook(info);
        }
    }));
    match std::panic::catch_unwind(main) {
        Ok(code) => code,
        Err(payload) => match stdout_failure(&*payload) {
            Some(msg) if msg.contains("Broken pipe") => ExitCode::from(141),
            Some(msg) => {
                eprintln!("error: {msg}");
                ExitCode::from(error_code)
            }
            None => std::panic::resume_unwind(payload),
        },
    }
}

#[derive(Debug, Default, serde::Serialize)]
struct OperatorStats {
    applied: u64,
    refused: u64,
    invalid: u64,
    /// Operator frames whose acknowledgement could not be published.
    unacknowledged: u64,
}

#[derive(Debug, serde::Serialize)]
struct RealtimeReport {
    pacer: PacerReport,
    /// Age of the sensor data each tick's command was computed from: the plant's publish stamp
    /// of the frame to this process's `CLOCK_MONOTONIC` when the command was sent
    /// ([`sensor_data_age`]). Frames without a stamp are not counted.
    data_age: Percentiles,
    /// Time from the wake-up to the command being sent.
    tick_cost: Percentiles,
}

/// What `--record` wrote.
#[derive(Debug, serde::Serialize)]
struct RecordReport {
    path: PathBuf,
    /// Records written to the log.
    records: u64,
    /// Records lost because the recorder's channel was full (counted and marked in the log).
    lost: u64,
    /// Telemetry frames recorded (of those received).
    telemetry: u64,
    /// Size of the log (bytes).
    bytes: u64,
    /// Largest number of records waiting in the channel, and its capacity.
    peak_queue: usize,
    capacity: usize,
    /// The recorder's own account, one line.
    text: String,
}

impl RecordReport {
    fn new(stats: &RecordStats, telemetry: u64) -> Self {
        Self {
            path: stats.path.clone(),
            records: stats.written,
            lost: stats.lost,
            telemetry,
            bytes: stats.bytes,
            peak_queue: stats.peak_queue,
            capacity: stats.capacity,
            text: stats.to_string(),
        }
    }
}

#[derive(Debug, serde::Serialize)]
struct Summary {
    instance: String,
    clock: Clock,
    period_us: u32,
    /// `Table 4`, the table's file or `rolling`.
    gait: String,
    /// STEP or STEP5.
    profile: &'static str,
    ticks: u64,
    end_time_us: u64,
    final_state: String,
    /// The state as `sixbar simulate` prints it (`Debug`).
    final_state_debug: String,
    /// The state's kind, written by name; it decides the exit status ([`RunEnd`]).
    #[serde(serialize_with = "kind_name")]
    final_state_kind: StateKind,
    gait_ticks: u64,
    gait_digest: String,
    plant_restarts: u64,
    /// Whether the plant's model settings are those of this firmware's plant-model options
    /// (`PlantInfoFrame::model_digest`; `None`: the plant does not say).
    plant_model_matches: Option<bool>,
    recoveries: u64,
    faults: u64,
    /// The first fault, when (controller time) and why, as `sixbar simulate` reports it.
    fault: Option<String>,
    /// The last fault, in the same form: the one a run that ends in `Fault` ended in (the first
    /// may have been reset since, by an operator or a plant-restart recovery).
    last_fault: Option<String>,
    operator: OperatorStats,
    bank: BankStats,
    terminated_by_signal: bool,
    realtime: Option<RealtimeReport>,
    /// The rolling gait's account (`--gait rolling`), as `sixbar simulate` reports it.
    #[serde(skip_serializing_if = "Option::is_none")]
    rolling: Option<RollingReport>,
    /// The log (`--record`).
    #[serde(skip_serializing_if = "Option::is_none")]
    record: Option<RecordReport>,
}

/// A state kind as its name (`"fault"`), as the summary has always written it.
fn kind_name<S: serde::Serializer>(kind: &StateKind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(kind.name())
}

/// When a run ends.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Limit {
    /// After this many ticks.
    Ticks(u64),
    /// This long after the first gait tick (microseconds).
    GaitUs(u64),
    /// When the gait is over and the bars are retracted.
    GaitEnd,
    /// Only on SIGINT/SIGTERM.
    Signal,
}

/// The log being written (`--record`) and the plant's telemetry that goes into it.
struct Recording {
    capture: RunCapture,
    telemetry: Rx<TelemetryFrame>,
    /// Telemetry frames recorded.
    telemetry_kept: u64,
}

impl Recording {
    /// Records the telemetry that arrived since the last call (decimated by plant time).
    fn drain_telemetry(&mut self) {
        // a transport error ends the drain: telemetry is for the figures, never for control
        while let Ok(Some(f)) = self.telemetry.try_recv() {
            if f.header().check(FrameKind::Telemetry).is_ok() && self.capture.telemetry(f) {
                self.telemetry_kept += 1;
            }
        }
    }
}

/// The loop's state besides the controller.
struct Firmware<'a, G: Gait> {
    args: &'a Args,
    ctrl: Controller<G>,
    /// Sees the gait after every tick (the rolling gait's account).
    inspect: &'a mut dyn FnMut(&G),
    recording: Option<Recording>,
    digest: CommandDigest,
    operator: OperatorStats,
    recoveries: u64,
    plant_restarts: u64,
    /// The digest of this firmware's plant-model options ([`options::model_digest`]).
    own_model: u32,
    plant_model_matches: Option<bool>,
    /// A recovery reset the controller: send Start once a fresh reading of the new plant has
    /// been taken in Idle, so that homing starts from the lengths the new plant measures.
    start_when_fresh: bool,
    faults: u64,
    first_fault: Option<String>,
    last_fault: Option<String>,
    last_state: State,
    ticks: u64,
    gait_start_us: Option<u64>,
    /// Sensor data age of the last step's command ([`sensor_data_age`]); `None` when it sent
    /// none, its read failed or the frame carried no publish stamp.
    data_age: Option<Duration>,
}

impl<G: Gait> Firmware<'_, G> {
    fn log(&self, now_us: u64, msg: std::fmt::Arguments<'_>) {
        if !self.args.quiet {
            eprintln!(
                "sixbar-firmware[{}] t={:.3}s: {msg}",
                self.args.instance,
                now_us as f64 * 1e-6
            );
        }
    }

    /// Applies `cmd` (from `why`) if the controller's state allows it; returns whether it did.
    fn handle(&mut self, now_us: u64, cmd: OperatorCommand, why: &str) -> bool {
        let result = self.ctrl.handle(now_us, cmd);
        if let Some(r) = &self.recording {
            r.capture.operator(now_us, cmd, result.is_ok());
        }
        match result {
            Ok(()) => {
                self.operator.applied += 1;
                self.log(
                    now_us,
                    format_args!("{cmd} ({why}) -> {}", self.ctrl.state()),
                );
                true
            }
            Err(refusal) => {
                self.operator.refused += 1;
                self.log(now_us, format_args!("{refusal} ({why})"));
                false
            }
        }
    }

    /// One control period at controller time `now_us`: operator commands, then read, tick,
    /// command; then the reaction to a plant restart.
    fn step(
        &mut self,
        ports: &FirmwarePorts,
        bank: &mut IpcBank<'_>,
        now_us: u64,
    ) -> Result<TickOutput, IpcError> {
        for request in ports.operator_commands()? {
            let outcome = match request.command {
                Ok(code) => {
                    let applied = self.handle(now_us, code.into(), "operator");
                    bank.report_operator(applied);
                    if applied {
                        OperatorOutcome::Applied
                    } else {
                        OperatorOutcome::Refused
                    }
                }
                Err(r) => {
                    self.operator.invalid += 1;
                    self.log(now_us, format_args!("operator frame refused: {r}"));
                    OperatorOutcome::InvalidFrame
                }
            };
            // a fault the command ends (a reset) is noted before the tick can fault again
            self.note_state(now_us);
            // the sender's answer, at once: it must not wait for this tick's plant round trip
            let state = self.ctrl.state();
            let after = (
                sixbar_msgs::control::state_code(&state),
                sixbar_msgs::control::fault_code(&state),
            );
            if let Err(e) = ports.acknowledge(&request, outcome, after, self.ticks) {
                // the operator's answer is not worth the control loop: `sixbar ctl` reports
                // the command as unconfirmed
                self.operator.unacknowledged += 1;
                self.log(
                    now_us,
                    format_args!("acknowledging an operator frame failed: {e}"),
                );
            }
        }
        bank.set_stamp(self.ticks, now_us);
        // `sixbar_control::drive`, with this tick's state and gait flag put into its frame
        let readings = bank.read().map_err(|e| e.kind());
        // the plant published the telemetry of this instant before these readings
        if let Some(r) = &mut self.recording {
            r.drain_telemetry();
        }
        let readings = readings.as_ref().map_err(|k| *k);
        let mut out = self.ctrl.tick(now_us, readings);
        (self.inspect)(self.ctrl.gait());
        if let Some(r) = &self.recording {
            r.capture.tick(now_us, readings, &out);
        }
        bank.set_controller_state(
            sixbar_msgs::control::state_code(&out.state),
            sixbar_msgs::control::fault_code(&out.state),
            out.gait_time_us.is_some(),
        );
        self.data_age = None;
        if out.command_valid {
            match bank.command(&out.command) {
                Ok(()) => {
                    self.data_age = bank
                        .last_read_publish_ns()
                        .and_then(|published| sensor_data_age(published, monotonic_ns()));
                }
                Err(e) => {
                    self.ctrl.command_failed(now_us, e.kind());
                    if let Some(r) = &self.recording {
                        r.capture.command_failed(now_us, e.kind());
                    }
                    out.state = self.ctrl.state();
                }
            }
        }
        self.ticks += 1;
        if out.gait_time_us.is_some() {
            self.digest.push(&out.command);
            self.gait_start_us.get_or_insert(now_us);
        }
        if self.start_when_fresh {
            // waits in Idle for a fresh reading; leaving Idle (an operator command) cancels it
            let idle = self.ctrl.state().kind() == StateKind::Idle;
            self.start_when_fresh = idle && !out.fresh_readings;
            if idle && out.fresh_readings {
                self.handle(now_us, OperatorCommand::Start, "recover");
            }
        }
        if bank.take_plant_restart() {
            // this tick's own transition first (the first reading of a new plant can fault the
            // controller, which the recovery below then resets)
            self.note_state(now_us);
            self.plant_restarts += 1;
            self.log(now_us, format_args!("the plant restarted (new session)"));
            // a new plant may run with other settings: the same check as at connect
            let checked = bank
                .check_plant(&AtomicBool::new(false))
                .and_then(|()| self.check_model(bank).map_err(IpcError::Mismatch));
            if let Err(e) = checked {
                if matches!(e, IpcError::Mismatch(_)) {
                    self.log(
                        now_us,
                        format_args!("the restarted plant does not fit: {e}"),
                    );
                }
                return Err(e);
            }
            if self.plant_model_matches == Some(false) {
                self.warn_model(now_us);
            }
            if !self.args.no_recover {
                self.recover(now_us);
            }
        }
        self.note_state(now_us);
        Ok(out)
    }

    /// Compares the plant's model digest ([`PlantInfoFrame::model_digest`]) with this
    /// firmware's options and notes whether they match; a mismatch is an error when this
    /// firmware records (its log header would describe another plant).
    ///
    /// [`PlantInfoFrame::model_digest`]: sixbar_msgs::PlantInfoFrame::model_digest
    fn check_model(&mut self, bank: &IpcBank<'_>) -> Result<(), PlantMismatch> {
        let plant = bank.plant_info().map_or(0, |i| i.model_digest);
        self.plant_model_matches = (plant != 0).then_some(plant == self.own_model);
        if self.plant_model_matches == Some(false) && self.recording.is_some() {
            return Err(PlantMismatch::Model {
                plant_digest: plant,
                controller_digest: self.own_model,
            });
        }
        Ok(())
    }

    /// The warning of a firmware that drives a plant of another model (without a recording).
    fn warn_model(&self, now_us: u64) {
        self.log(
            now_us,
            format_args!(
                "warning: the plant runs another model than this firmware's plant-model options \
                 (--robot, --dt, --string-law, --preload-pose, --rest-face, \
                 --friction-direction): what this firmware assumes of the robot (the rolling \
                 gait's table) is not what it drives"
            ),
        );
    }

    /// Logs a change of the controller's state since the last call, and counts a fault (the
    /// first one is kept for the summary).
    fn note_state(&mut self, now_us: u64) {
        let state = self.ctrl.state();
        // another kind of state, or another fault (a reset and a new fault between two calls)
        let changed = state.kind() != self.last_state.kind()
            || (state.kind() == StateKind::Fault && state != self.last_state);
        if changed {
            if let State::Fault(reason) = state {
                self.faults += 1;
                let text = fault_text(now_us, &reason);
                if self.first_fault.is_none() {
                    self.first_fault = Some(text.clone());
                }
                self.last_fault = Some(text);
            }
            self.log(
                now_us,
                format_args!("{} -> {state}", self.last_state.kind()),
            );
            self.last_state = state;
        }
    }

    /// Re-homes on a new plant: whatever the controller was doing refers to the old one.
    /// Idle (it follows the measured lengths, and this tick's reading came from the new plant):
    /// Start now. Otherwise emergency stop (if not faulted) and reset, and Start at the next
    /// tick with a fresh reading: the bars of the new plant are not where the old one's were,
    /// and a homing ramp from the last command would fault on the tracking error.
    fn recover(&mut self, now_us: u64) {
        if self.ctrl.state().kind() == StateKind::Idle {
            self.handle(now_us, OperatorCommand::Start, "recover");
            return;
        }
        if self.ctrl.state().kind() != StateKind::Fault {
            self.handle(now_us, OperatorCommand::EmergencyStop, "recover");
        }
        self.handle(now_us, OperatorCommand::Reset, "recover");
        self.start_when_fresh = true;
        self.recoveries += 1;
    }

    /// Whether the run is over before a tick at controller time `now_us` (started at
    /// `t0_us`): the tick limit, `--duration` of gait since the first gait tick (as `sixbar
    /// simulate`; `+ 10 s` from the start if the gait never starts), or without either the end
    /// of the gait with the bars retracted again.
    fn done(&self, now_us: u64, t0_us: u64, limit: &Limit) -> bool {
        match *limit {
            Limit::Ticks(n) => self.ticks >= n,
            Limit::GaitUs(d) => match self.gait_start_us {
                Some(g) => now_us >= g.saturating_add(d),
                None => now_us >= t0_us.saturating_add(d).saturating_add(10_000_000),
            },
            Limit::GaitEnd => {
                self.digest.count() > 0 && self.ctrl.state().kind() == StateKind::Ready
            }
            Limit::Signal => false,
        }
    }
}

/// Runs the firmware until its tick limit, the end of the gait (lockstep without a limit), or
/// SIGINT/SIGTERM.
pub fn run(args: Args) -> anyhow::Result<RunEnd> {
    let stop = termination_flag()?;
    if args.period_us == 0 {
        bail!("--period-us must be > 0");
    }
    options::check_spin_us(args.spin_us, u64::from(args.period_us), "firmware")?;
    if args.lockstep_timeout_ms == 0 {
        bail!("--lockstep-timeout-ms must be > 0 (how long a tick waits for the plant's answer)");
    }
    lockstep_give_up(&args)?;
    let limit = match (args.ticks, args.duration) {
        (Some(0), _) => bail!("--ticks must be at least 1"),
        (Some(n), _) => Limit::Ticks(n),
        (None, Some(s)) => Limit::GaitUs(options::micros("duration", s)?),
        (None, None) if args.clock == Clock::Lockstep => Limit::GaitEnd,
        (None, None) => Limit::Signal,
    };
    // everything is checked before the firmware connects: the options as `sixbar simulate`
    // checks them, then the controller, then the log file
    let robot = args.model.load_robot()?;
    let robot_stroke = Stroke::of(robot.params());
    let stroke = Stroke {
        retracted_m: args.min_length_m.unwrap_or(robot_stroke.retracted_m),
        extended_m: args.max_length_m.unwrap_or(robot_stroke.extended_m),
    };
    let gait = args.gait.build(stroke)?;
    let period_us = u64::from(args.period_us);
    // the plant as the log header describes it and the rolling gait's table assumes: checked
    // like the plant process checks it (a robot built on the rest face), so that an option
    // this process takes is never silently ignored
    const MODEL: &str =
        "the plant model (--robot, --dt, --string-law, --preload-pose, --rest-face)";
    let plant = args.model.plant_config(period_us).context(MODEL)?;
    sixbar_plant::Plant::new(robot.clone(), plant).map_err(|e| anyhow::anyhow!("{MODEL}: {e}"))?;
    // what the plant-model options describe, for the check against the plant's
    let model_digest = options::model_digest(robot.params(), &plant);
    let config = ControllerConfig {
        sensor_timeout_us: args.sensor_timeout_ms.saturating_mul(1000),
        ..controller_config(stroke, period_us, gait.max_rate_m_per_s)
    };
    let source = args.record_source.as_str();
    let summary = match gait.choice {
        GaitChoice::Timetable(g) => {
            let mut header = run_header(source, robot.params(), &plant, &config, &g);
            // the reference of the metrics, so that `sixbar report` measures as the run did
            header.metrics_heading_rad = gait.heading_rad;
            serve(
                &args,
                &gait.name,
                new_controller(config, g)?,
                Described {
                    header,
                    model_digest,
                },
                limit,
                &stop,
                &mut |_| {},
            )?
        }
        GaitChoice::Rolling(rs) => {
            let inputs = TableInputs::of(&robot, &plant);
            let table = rolling_table(&robot, &inputs)?;
            let g = RollingGait::new(&table, rs.config, rs.goal).map_err(|e| {
                anyhow::anyhow!(
                    "{e}: the gait runs {}-{} m, the robot's table {}-{} m (the robot's stroke; \
                     --min-length-m/--max-length-m must keep to it)",
                    rs.config.retracted_m,
                    rs.config.extended_m,
                    robot_stroke.retracted_m,
                    robot_stroke.extended_m
                )
            })?;
            let mut header = rolling_header(
                source,
                robot.params(),
                &plant,
                &config,
                &rs.config,
                rs.goal,
                inputs,
            );
            header.metrics_heading_rad = gait.heading_rad;
            let mut log = RollingLog::new(&table);
            let summary = serve(
                &args,
                &gait.name,
                new_controller(config, g)?,
                Described {
                    header,
                    model_digest,
                },
                limit,
                &stop,
                &mut |g: &RollingGait<'_>| log.observe(g),
            )?;
            summary.map(|mut s| {
                s.rolling = Some(log.report(
                    &rs,
                    plant.actuator.max_speed_m_s,
                    f64::from(config.max_rate_m_per_s),
                ));
                s
            })
        }
    };
    let Some(summary) = summary else {
        return Ok(RunEnd::Clean); // stopped before the plant came
    };
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else if !args.quiet {
        eprintln!(
            "sixbar-firmware[{}]: {} ticks, final state {}, gait digest fnv1a64={} ({} gait ticks), {} timeouts, {} plant restarts",
            summary.instance,
            summary.ticks,
            summary.final_state,
            summary.gait_digest,
            summary.gait_ticks,
            summary.bank.timeouts,
            summary.plant_restarts
        );
    }
    if let Some(r) = &summary.record
        && !args.quiet
    {
        eprintln!("sixbar-firmware[{}]: {}", summary.instance, r.text);
    }
    Ok(if summary.final_state_kind == StateKind::Fault {
        RunEnd::Faulted {
            state: ended_in_fault(
                &summary.final_state_debug,
                summary.fault.as_deref(),
                summary.last_fault.as_deref(),
            ),
        }
    } else {
        RunEnd::Clean
    })
}

/// What a firmware's options say of the plant it drives: its log header, and the digest of the
/// plant-model options that the plant's own is checked against ([`options::model_digest`]).
struct Described {
    header: Header,
    model_digest: u32,
}

/// Connects and runs the loop with controller `ctrl` (of the gait called `gait_name`); with
/// `--record`, records it to a log that starts with `described.header` and is closed on every
/// way out. `None` when a signal came before the plant did.
fn serve<G: Gait>(
    args: &Args,
    gait_name: &str,
    ctrl: Controller<G>,
    described: Described,
    limit: Limit,
    stop: &AtomicBool,
    inspect: &mut dyn FnMut(&G),
) -> anyhow::Result<Option<Summary>> {
    // the log first: a path that cannot be written fails before anything connects
    let capture = match &args.record {
        None => None,
        Some(path) => Some(
            RunCapture::start(path, &described.header)
                .with_context(|| format!("starting the recorder at {}", path.display()))?,
        ),
    };
    let ipc = IpcConfig::from_args(&args.instance, args.prefix.as_deref())?;
    let ports = FirmwarePorts::open(&ipc).context("opening the firmware's iceoryx2 ports")?;
    let recording = match capture {
        None => None,
        Some(capture) => Some(Recording {
            telemetry: ports
                .endpoint()
                .rx::<TelemetryFrame>()
                .context("subscribing to the plant's telemetry")?,
            capture,
            telemetry_kept: 0,
        }),
    };
    let mut fw = Firmware {
        args,
        own_model: described.model_digest,
        last_state: ctrl.state(),
        ctrl,
        inspect,
        recording,
        digest: CommandDigest::new(),
        operator: OperatorStats::default(),
        recoveries: 0,
        start_when_fresh: false,
        plant_restarts: 0,
        plant_model_matches: None,
        faults: 0,
        first_fault: None,
        last_fault: None,
        ticks: 0,
        data_age: None,
        gait_start_us: None,
    };
    let result = run_connected(&mut fw, &ports, gait_name, limit, stop);
    // close the log whatever happened: what was recorded stays readable
    let record = match fw.recording.take() {
        None => None,
        Some(r) => {
            let kept = r.telemetry_kept;
            let path = fw.args.record.as_deref().unwrap_or(Path::new("--record"));
            let stats = r
                .capture
                .finish()
                .with_context(|| format!("finishing the recording {}", path.display()));
            match (&result, stats) {
                (_, Ok(stats)) => Some(RecordReport::new(&stats, kept)),
                (Ok(_), Err(e)) => return Err(e),
                (Err(_), Err(e)) => {
                    fw.log(0, format_args!("{e:#}"));
                    None
                }
            }
        }
    };
    let summary = result?;
    Ok(summary.map(|mut s| {
        s.record = record;
        s
    }))
}

/// The part of [`serve`] after the ports are open: connect, loop, Hold, summary.
fn run_connected<G: Gait>(
    fw: &mut Firmware<'_, G>,
    ports: &FirmwarePorts,
    gait_name: &str,
    limit: Limit,
    stop: &AtomicBool,
) -> anyhow::Result<Option<Summary>> {
    let args = fw.args;
    let cfg = *fw.ctrl.config();
    let options = BankOptions {
        answer_timeout: Duration::from_millis(match args.clock {
            Clock::Lockstep => args.lockstep_timeout_ms,
            Clock::Realtime => args.sensor_timeout_ms,
        }),
        wait: args.wait,
        pacing: match args.clock {
            Clock::Lockstep => Pacing::Lockstep,
            Clock::Realtime => Pacing::Latest,
        },
        period_us: args.period_us,
        limits: CommandLimits {
            min_length_m: cfg.min_length_m,
            max_length_m: cfg.max_length_m,
        },
    };
    let mut bank = ports.bank(options)?;

    // the bank checks period, stroke and pacing; then the plant's model against this
    // firmware's plant-model options, which the recording's header and the rolling gait's
    // table describe
    let connected = bank
        .connect(Duration::from_millis(args.connect_timeout_ms), stop)
        .and_then(|f| {
            fw.check_model(&bank)
                .map(|()| f)
                .map_err(IpcError::Mismatch)
        });
    let first = match connected {
        Ok(f) => f,
        Err(IpcError::Terminated) => return Ok(None),
        Err(IpcError::Timeout(t)) => bail!("no plant on instance {:?} within {t:?}", args.instance),
        Err(IpcError::Mismatch(m)) => bail!(
            "the plant on instance {:?} does not fit this firmware (no command sent): {m}",
            args.instance
        ),
        Err(e) => return Err(e.into()),
    };
    fw.log(
        if args.clock == Clock::Lockstep {
            first.time_us
        } else {
            0
        },
        format_args!(
            "connected to plant session {:08x} (this firmware: {} clock, period {} us{}, first command #{}), gait {gait_name}{}",
            first.header.session,
            match args.clock {
                Clock::Lockstep => "lockstep",
                Clock::Realtime => "real-time",
            },
            args.period_us,
            match bank.plant_info() {
                Some(i) => format!(
                    "; the plant: {} clock, step {} us, stroke {}-{} m",
                    if i.lockstep() { "lockstep" } else { "real-time" },
                    f64::from(i.physics_step_ns) * 1e-3,
                    i.retracted_length_m,
                    i.extended_length_m
                ),
                None => "; the plant publishes no configuration, not checked".to_string(),
            },
            bank.next_sequence(),
            match &args.record {
                Some(p) => format!(", recording to {}", p.display()),
                None => String::new(),
            }
        ),
    );

    if fw.plant_model_matches == Some(false) {
        fw.warn_model(0);
    }
    let (end_us, realtime) = match args.clock {
        Clock::Lockstep => (
            run_lockstep(fw, ports, &mut bank, first.time_us, limit, stop)?,
            None,
        ),
        Clock::Realtime => {
            let (end, rt) = run_realtime(fw, ports, &mut bank, limit, stop)?;
            (end, Some(rt))
        }
    };
    let terminated = stop.load(Ordering::Relaxed);
    match bank.send_hold_and_wait(Duration::from_millis(200)) {
        Ok(true) => fw.log(end_us, format_args!("sent Hold: the plant brakes")),
        Ok(false) => fw.log(
            end_us,
            format_args!("sent Hold; the plant did not acknowledge it within 200 ms"),
        ),
        Err(e) => fw.log(end_us, format_args!("sending Hold failed: {e}")),
    }
    // the plant's state after the last command (published before its answer to the Hold)
    if let Some(r) = &mut fw.recording {
        r.drain_telemetry();
    }
    let state = fw.ctrl.state();
    Ok(Some(Summary {
        instance: args.instance.clone(),
        clock: args.clock,
        period_us: args.period_us,
        gait: gait_name.to_string(),
        profile: args.gait.base.profile.name(),
        ticks: fw.ticks,
        end_time_us: end_us,
        final_state: state.to_string(),
        final_state_debug: format!("{state:?}"),
        final_state_kind: state.kind(),
        gait_ticks: fw.digest.count(),
        gait_digest: format!("{:#018x}", fw.digest.digest()),
        plant_restarts: fw.plant_restarts,
        plant_model_matches: fw.plant_model_matches,
        recoveries: fw.recoveries,
        faults: fw.faults,
        fault: fw.first_fault.clone(),
        last_fault: fw.last_fault.clone(),
        operator: std::mem::take(&mut fw.operator),
        bank: bank.stats(),
        terminated_by_signal: terminated,
        realtime,
        rolling: None,
        record: None,
    }))
}

/// `--lockstep-give-up-s` as a duration (> 0).
fn lockstep_give_up(args: &Args) -> anyhow::Result<Duration> {
    let s = args.lockstep_give_up_s;
    Duration::try_from_secs_f64(s)
        .ok()
        .filter(|d| !d.is_zero())
        .with_context(|| {
            format!(
                "--lockstep-give-up-s must be a positive number of seconds (at most {:e}), got {}",
                u64::MAX as f64,
                sixbar_model::MessageNumber(s)
            )
        })
}

/// Why a lockstep plant answers no command, from its newest sensor frame (`latest`: the frame
/// and how long ago it arrived; the plant publishes heartbeats while it waits for commands).
fn why_unanswered(latest: Option<(&SensorFrame, Duration)>, give_up: Duration) -> String {
    match latest {
        Some((f, age))
            if age < give_up && PlantFlags(f.flags).has(PlantFlags::LAST_COMMAND_REJECTED) =>
        {
            let last = match PlantFlags(f.flags).rejection() {
                Some((reason, Some(bar))) => {
                    format!(", the last for {} (L{})", reason.describe(), bar + 1)
                }
                Some((reason, None)) => format!(", the last for {}", reason.describe()),
                None => String::new(),
            };
            format!(
                "the plant is running (its last frame came {:.1} s ago) and rejects the commands \
                 ({} rejected since it started{last}): do both sides have the same --period-us \
                 and stroke (--min-length-m, --max-length-m, --robot)? The plant's log names \
                 each refusal",
                age.as_secs_f64(),
                f.rejected_commands
            )
        }
        Some((_, age)) if age < give_up => format!(
            "the plant is running (its last frame came {:.1} s ago) but answers none of the \
             commands (is it on this instance? its log says more)",
            age.as_secs_f64()
        ),
        Some((_, age)) => format!(
            "its last sensor frame came {:.1} s ago: it died or hangs",
            age.as_secs_f64()
        ),
        None => "no sensor frame came: it died or hangs".to_string(),
    }
}

/// Lockstep: controller time `t0 + k * period`, one plant answer per tick.
fn run_lockstep<G: Gait>(
    fw: &mut Firmware<'_, G>,
    ports: &FirmwarePorts,
    bank: &mut IpcBank<'_>,
    t0_us: u64,
    limit: Limit,
    stop: &AtomicBool,
) -> anyhow::Result<u64> {
    let period = u64::from(fw.args.period_us);
    if !fw.args.no_autostart {
        fw.handle(t0_us, OperatorCommand::Start, "autostart");
    }
    let give_up = lockstep_give_up(fw.args)?;
    let mut last_answer = Instant::now();
    let mut now = t0_us;
    for k in 0u64.. {
        let Some(t) = k.checked_mul(period).and_then(|d| t0_us.checked_add(d)) else {
            bail!(
                "the lockstep clock overflows after {k} ticks: the plant's first sensor frame \
                 was stamped {t0_us} us"
            );
        };
        if stop.load(Ordering::Relaxed) || fw.done(t, t0_us, &limit) {
            break;
        }
        now = t;
        if fw.step(ports, bank, now)?.fresh_readings {
            last_answer = Instant::now();
        } else if last_answer.elapsed() >= give_up {
            let stats = bank.stats();
            bail!(
                "the plant answered no command for {:.1} s (lockstep, at t = {:.3} s): {}; \
                 controller state: {}; {} commands sent, {} timeouts",
                give_up.as_secs_f64(),
                now as f64 * 1e-6,
                why_unanswered(bank.latest(), give_up),
                fw.ctrl.state(),
                stats.commands_sent,
                stats.timeouts
            );
        }
        if limit == Limit::GaitEnd && fw.done(now, t0_us, &limit) {
            break;
        }
    }
    Ok(now)
}

/// The age of sensor data published at `published_ns` when a command computed from it is sent
/// at `sent_ns`, both `CLOCK_MONOTONIC` nanoseconds of the same machine (the plant stamps
/// [`SensorFrame::publish_monotonic_ns`](sixbar_msgs::SensorFrame::publish_monotonic_ns) just
/// before publishing). `None` for an unknown stamp (0) or one later than `sent_ns` (not the
/// same clock).
fn sensor_data_age(published_ns: u64, sent_ns: u64) -> Option<Duration> {
    if published_ns == 0 {
        return None;
    }
    sent_ns.checked_sub(published_ns).map(Duration::from_nanos)
}

/// Real time: ticks at absolute deadlines; controller time is the deadline.
fn run_realtime<G: Gait>(
    fw: &mut Firmware<'_, G>,
    ports: &FirmwarePorts,
    bank: &mut IpcBank<'_>,
    limit: Limit,
    stop: &AtomicBool,
) -> anyhow::Result<(u64, RealtimeReport)> {
    tighten_timer_slack();
    if let Some(p) = fw.args.rt_priority {
        set_realtime_priority(p).with_context(|| format!("SCHED_FIFO priority {p}"))?;
    }
    let mut pacer = Pacer::new(
        Duration::from_micros(u64::from(fw.args.period_us)),
        Duration::from_micros(fw.args.spin_us),
    );
    if !fw.args.no_autostart {
        fw.handle(0, OperatorCommand::Start, "autostart");
    }
    let (mut data_age, mut tick_cost) = (Latency::default(), Latency::default());
    let mut now = 0;
    while !stop.load(Ordering::Relaxed) && !fw.done(pacer.deadline_us(), 0, &limit) {
        now = pacer.wait();
        let woke = Instant::now();
        fw.step(ports, bank, now)?;
        tick_cost.record(woke.elapsed());
        if let Some(age) = fw.data_age {
            data_age.record(age);
        }
    }
    Ok((
        now,
        RealtimeReport {
            pacer: pacer.report(),
            data_age: data_age.percentiles(),
            tick_cost: tick_cost.percentiles(),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_data_age_is_publish_to_send_on_one_clock() {
        assert_eq!(
            sensor_data_age(5_000_000_000, 5_000_042_500),
            Some(Duration::from_nanos(42_500))
        );
        assert_eq!(sensor_data_age(7, 7), Some(Duration::ZERO));
    }

    #[test]
    fn unstamped_or_future_frames_are_not_counted() {
        assert_eq!(sensor_data_age(0, 5_000_000_000), None);
        assert_eq!(sensor_data_age(5_000_000_001, 5_000_000_000), None);
    }

    #[test]
    fn a_rolling_gait_beyond_the_robots_stroke_is_refused_before_connecting() {
        let args = Args::try_parse_from([
            "sixbar-firmware",
            "--gait",
            "rolling",
            "--max-length-m",
            "0.3",
            "--instance",
            "unit-wider-stroke",
        ])
        .unwrap();
        let e = format!("{:#}", run(args).unwrap_err());
        assert!(
            e.contains("the gait runs 0.18-0.3 m, the robot's table 0.18-0.26 m"),
            "{e}"
        );
    }

    /// A plant that publishes no configuration (an older build) is not checked at connect; its
    /// rejections are explained from the sensor frame's reason bits at the give-up.
    #[test]
    fn a_refusing_plant_is_explained_from_its_frames() {
        use sixbar_msgs::{Rejection, RejectionReason};
        let mut f = SensorFrame::new(1, 2, 0, &sixbar_hal::BankReadings::default());
        let stale = Rejection::StaleSequence {
            sequence: 3,
            last: 5,
        };
        assert_eq!(stale.reason(), RejectionReason::StaleSequence);
        f.flags = PlantFlags::default().with_rejection(Some(&stale)).0;
        f.rejected_commands = 12;
        let give_up = Duration::from_secs(10);
        let why = why_unanswered(Some((&f, Duration::from_millis(300))), give_up);
        assert!(
            why.contains("rejects the commands (12 rejected since it started, the last for")
                && why.contains(stale.reason().describe()),
            "{why}"
        );
        let quiet = SensorFrame::new(1, 2, 0, &sixbar_hal::BankReadings::default());
        let why = why_unanswered(Some((&quiet, Duration::from_millis(300))), give_up);
        assert!(why.contains("but answers none of the commands"), "{why}");
        let why = why_unanswered(Some((&quiet, Duration::from_secs(11))), give_up);
        assert!(why.contains("it died or hangs"), "{why}");
        assert!(why_unanswered(None, give_up).contains("no sensor frame came"));
    }

    /// The plant-model options are checked whether or not there is a log to describe them in.
    #[test]
    fn plant_model_options_are_checked_without_a_log() {
        for (flag, value, expect) in [
            ("--dt", "3e-4", "dt_s"),
            ("--rest-face", "1,2,3", "is not a face"),
        ] {
            let args = Args::try_parse_from([
                "sixbar-firmware",
                flag,
                value,
                "--instance",
                "unit-model-options",
            ])
            .unwrap();
            let e = format!("{:#}", run(args).unwrap_err());
            assert!(e.contains("the plant model") && e.contains(expect), "{e}");
        }
    }

    #[test]
    fn a_real_stamp_ages_forward() {
        let published = monotonic_ns();
        std::thread::sleep(Duration::from_millis(1));
        let age = sensor_data_age(published, monotonic_ns()).expect("same clock");
        assert!(age >= Duration::from_millis(1), "{age:?}");
    }
}
