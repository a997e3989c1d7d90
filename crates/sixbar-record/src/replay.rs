//! Determinism check: feed a log's recorded readings back into a fresh controller and compare
//! its commands with the recorded ones, bit for bit (`sixbar replay RUN.log`).
//!
//! The controller is rebuilt from the header ([`ControllerSetup`] and the gait table, or the
//! rolling gait's [`RollingLogSetup`]). For each recorded command, the readings it was computed
//! from are the sensor frame (or sensor fault) recorded since the previous command; failing
//! that (an observer that received the frames out of order), the sensor frame that answers the
//! previous command by sequence number.

use crate::capture::{ControllerSetup, RollingLogSetup};
use crate::run::{Record, RunLog};
use sixbar_control::{CommandDigest, Controller, ControllerConfig, Gait, RollingGait};
use sixbar_hal::{BAR_COUNT, BankCommand, BankReadings, ErrorKind};
use sixbar_model::Robot;
use sixbar_msgs::SensorFrame;
use sixbar_msgs::control::state_code;
use std::collections::BTreeMap;
use std::fmt;

/// The first place where the replay differs from the recording.
#[derive(Clone, Debug, PartialEq)]
pub enum Divergence {
    /// A command differs.
    Command {
        /// Tick index of the recorded command (`tick` field).
        tick: u64,
        /// Controller time of the tick (microseconds).
        time_us: u64,
        /// Index of the command among the recorded ones (0-based).
        index: u64,
        /// Bars (0-based) whose bits differ.
        bars: Vec<usize>,
        /// Recorded targets (m).
        recorded_m: [f32; BAR_COUNT],
        /// Replayed targets (m).
        replayed_m: [f32; BAR_COUNT],
        /// Recorded controller state (wire name).
        recorded_state: &'static str,
        /// Replayed controller state (wire name).
        replayed_state: &'static str,
    },
    /// An operator command was accepted in the run and refused in the replay, or the reverse.
    Operator {
        /// Controller time (microseconds).
        time_us: u64,
        /// The command.
        command: &'static str,
        /// Whether the run accepted it.
        recorded_accepted: bool,
    },
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Command {
                tick,
                time_us,
                index,
                bars,
                recorded_m,
                replayed_m,
                recorded_state,
                replayed_state,
            } => {
                write!(f, "tick {tick} (command #{index}, t = {time_us} us): ")?;
                let names: Vec<String> = bars.iter().map(|b| format!("L{}", b + 1)).collect();
                write!(f, "{} differ", names.join(", "))?;
                for &b in bars {
                    write!(
                        f,
                        "; L{}: recorded {:.9} m ({:#010x}), replayed {:.9} m ({:#010x})",
                        b + 1,
                        recorded_m[b],
                        recorded_m[b].to_bits(),
                        replayed_m[b],
                        replayed_m[b].to_bits()
                    )?;
                }
                write!(
                    f,
                    "; state recorded {recorded_state}, replayed {replayed_state}"
                )
            }
            Self::Operator {
                time_us,
                command,
                recorded_accepted,
            } => write!(
                f,
                "operator command `{command}` at t = {time_us} us was {} in the run but {} in the replay",
                if *recorded_accepted {
                    "accepted"
                } else {
                    "refused"
                },
                if *recorded_accepted {
                    "refused"
                } else {
                    "accepted"
                }
            ),
        }
    }
}

/// What a replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// Commands replayed and compared.
    pub commands: u64,
    /// Of these, identical to the bit.
    pub identical: u64,
    /// Operator commands replayed.
    pub operators: u64,
    /// Commands whose readings were found by sequence number rather than log order.
    pub paired_by_sequence: u64,
    /// Commands with no readings recorded before them (replayed with the last readings).
    pub without_readings: u64,
    /// The first divergence, if any.
    pub first_divergence: Option<Divergence>,
    /// Number of differing commands.
    pub divergent_commands: u64,
    /// FNV-1a digest of the recorded commands (as `sixbar_control::digest_commands`).
    pub recorded_digest: u64,
    /// Digest of the replayed commands.
    pub replayed_digest: u64,
}

impl ReplayReport {
    /// Whether every command was reproduced bit for bit (and there was at least one).
    pub fn identical(&self) -> bool {
        self.first_divergence.is_none() && self.commands > 0 && self.identical == self.commands
    }
}

enum Input {
    Readings(BankReadings),
    Failed(ErrorKind),
}

/// Replays `log` (see the [module docs](self)) with the gait its header describes: the
/// rolling gait ([`RollingLogSetup`], its face/action table derived again from the header's
/// robot and the logged strings) or a timetable ([`ControllerSetup`] and the gait table). `Err` when the controller
/// cannot be rebuilt.
pub fn replay(log: &RunLog) -> Result<ReplayReport, String> {
    if let Some(r) = RollingLogSetup::from_header(&log.header)? {
        let robot = Robot::new(log.header.robot)
            .map_err(|e| format!("the log's robot parameters are invalid: {e}"))?;
        let table = r
            .table
            .derive(&robot)
            .map_err(|e| format!("deriving the rolling gait's face/action table: {e}"))?;
        let gait = RollingGait::new(&table, r.gait, r.goal.goal()?)
            .map_err(|e| format!("the log's rolling gait is invalid: {e}"))?;
        return replay_with(log, r.controller, gait);
    }
    let (setup, gait) = ControllerSetup::from_header(&log.header)?;
    replay_with(log, setup.config, gait)
}

/// Replays with an explicit controller and gait, any [`Gait`] (a closed-loop one, or a changed
/// controller tested against an old log).
pub fn replay_with<G: Gait>(
    log: &RunLog,
    config: ControllerConfig,
    gait: G,
) -> Result<ReplayReport, String> {
    let mut ctrl = Controller::new(config, gait)
        .map_err(|e| format!("the log's controller configuration is invalid: {e}"))?;
    let mut report = ReplayReport {
        commands: 0,
        identical: 0,
        operators: 0,
        paired_by_sequence: 0,
        without_readings: 0,
        first_divergence: None,
        divergent_commands: 0,
        recorded_digest: 0,
        replayed_digest: 0,
    };
    let (mut recorded, mut replayed) = (CommandDigest::new(), CommandDigest::new());
    let mut fresh: Option<Input> = None;
    let mut last: Option<Input> = None;
    let mut by_answer: BTreeMap<u64, SensorFrame> = BTreeMap::new();
    let mut prev_seq = 0u64;
    for rec in &log.records {
        match rec {
            Record::Sensor(f) => {
                by_answer.insert(f.answers_sequence, *f);
                fresh = Some(Input::Readings(f.readings()));
            }
            Record::SensorFault { kind, .. } => fresh = Some(Input::Failed(*kind)),
            Record::Telemetry(_) => {}
            Record::CommandFailed { time_us, kind } => ctrl.command_failed(*time_us, *kind),
            Record::Operator {
                time_us,
                frame,
                accepted,
            } => {
                let Some(code) = frame.command() else {
                    continue;
                };
                report.operators += 1;
                let ok = ctrl.handle(*time_us, code.into()).is_ok();
                if ok != *accepted && report.first_divergence.is_none() {
                    report.first_divergence = Some(Divergence::Operator {
                        time_us: *time_us,
                        command: code.name(),
                        recorded_accepted: *accepted,
                    });
                }
            }
            Record::Command(c) => {
                let input = match fresh.take() {
                    Some(i) => Some(i),
                    None => by_answer.get(&prev_seq).map(|f| {
                        report.paired_by_sequence += 1;
                        Input::Readings(f.readings())
                    }),
                };
                let input = match input {
                    Some(i) => {
                        last = Some(match &i {
                            Input::Readings(r) => Input::Readings(*r),
                            Input::Failed(k) => Input::Failed(*k),
                        });
                        i
                    }
                    None => {
                        report.without_readings += 1;
                        match &last {
                            Some(Input::Readings(r)) => Input::Readings(*r),
                            Some(Input::Failed(k)) => Input::Failed(*k),
                            None => Input::Failed(ErrorKind::Timeout),
                        }
                    }
                };
                let out = match &input {
                    Input::Readings(r) => ctrl.tick(c.time_us, Ok(r)),
                    Input::Failed(k) => ctrl.tick(c.time_us, Err(*k)),
                };
                let rec_cmd = BankCommand {
                    target_length_m: c.target_length_m,
                };
                recorded.push(&rec_cmd);
                replayed.push(&out.command);
                let bars: Vec<usize> = (0..BAR_COUNT)
                    .filter(|&b| {
                        c.target_length_m[b].to_bits() != out.command.target_length_m[b].to_bits()
                    })
                    .collect();
                if bars.is_empty() {
                    report.identical += 1;
                } else {
                    report.divergent_commands += 1;
                    if report.first_divergence.is_none() {
                        report.first_divergence = Some(Divergence::Command {
                            tick: c.tick,
                            time_us: c.time_us,
                            index: report.commands,
                            bars,
                            recorded_m: c.target_length_m,
                            replayed_m: out.command.target_length_m,
                            recorded_state: c.controller_state().name(),
                            replayed_state: state_code(&out.state).name(),
                        });
                    }
                }
                report.commands += 1;
                prev_seq = c.header.sequence;
                by_answer = by_answer.split_off(&prev_seq);
            }
        }
    }
    report.recorded_digest = recorded.digest();
    report.replayed_digest = replayed.digest();
    Ok(report)
}
