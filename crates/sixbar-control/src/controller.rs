//! The gait controller: a pure, deterministic `tick(now, readings) -> command` over the HAL.

use crate::config::{ConfigError, ControllerConfig};
use crate::gait::{Gait, GaitFault, GaitInput, GaitStep};
use crate::profile::step;
use crate::state::{Channel, FaultReason, OperatorCommand, Refusal, RefusalReason, State};
use sixbar_hal::{ActuatorBank, BAR_COUNT, BankCommand, BankReadings, Error as _, ErrorKind};

/// What one tick decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOutput {
    /// Target lengths to send to the bank: always finite, inside
    /// `[min_length_m, max_length_m]` and within the rate limit of the previous command.
    pub command: BankCommand,
    /// False only while the bar lengths have never been read (power-up with failing reads):
    /// the command is then the retracted length as a placeholder and should not be sent.
    /// [`drive`] does not send it.
    pub command_valid: bool,
    /// The state after this tick.
    pub state: State,
    /// The gait clock (microseconds since the gait started, pauses excluded) while `Running` or
    /// `Paused`, and on the tick where the gait finishes; `None` otherwise.
    pub gait_time_us: Option<u64>,
    /// Whether this tick's readings were new (time stamp later than the previous ones).
    pub fresh_readings: bool,
    /// Bars (bit `i` = `L{i+1}`) whose target was cut by the rate limit in this tick.
    pub rate_limited: u8,
    /// Bars whose target was outside the stroke and clamped in this tick.
    pub stroke_limited: u8,
}

/// A smooth move of every bar to one length with the STEP profile (eq. 24), timed so that the
/// peak speed is at most the configured ramp rate.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ramp {
    start_us: u64,
    end_us: u64,
    from_m: [f32; BAR_COUNT],
    to_m: f32,
}

impl Ramp {
    fn new(now_us: u64, from_m: [f32; BAR_COUNT], to_m: f32, rate_m_per_s: f32) -> Self {
        let max_delta = from_m.iter().fold(0.0f32, |m, &f| m.max((f - to_m).abs()));
        // STEP peaks at 1.5 x (mean speed): duration = 1.5 d / v, rounded up to whole us.
        let us = 1.5 * f64::from(max_delta) / f64::from(rate_m_per_s) * 1.0e6;
        let whole = us as u64;
        let duration_us = if (whole as f64) < us {
            whole.saturating_add(1)
        } else {
            whole
        };
        Self {
            start_us: now_us,
            end_us: now_us.saturating_add(duration_us),
            from_m,
            to_m,
        }
    }

    fn at(&self, now_us: u64) -> [f32; BAR_COUNT] {
        if now_us >= self.end_us {
            return [self.to_m; BAR_COUNT];
        }
        let (x0, x1, to) = (
            self.start_us as f64,
            self.end_us as f64,
            f64::from(self.to_m),
        );
        self.from_m
            .map(|f| step(now_us as f64, x0, f64::from(f), x1, to).map_or(self.to_m, |v| v as f32))
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    Idle,
    Homing {
        ramp: Option<Ramp>,
    },
    Ready,
    /// `first_tick`: the next tick does not advance the gait clock (start or resume).
    Running {
        first_tick: bool,
    },
    Paused,
    Stopping {
        ramp: Option<Ramp>,
    },
    Fault(FaultReason),
}

/// The gait controller (see `docs/control.md`): state machine, gait, limits.
///
/// Pure and deterministic: the outputs depend only on the configuration, the gait and the
/// sequence of `tick`/`handle` calls with their arguments. No clock is read, nothing is
/// allocated, nothing panics.
#[derive(Clone, Debug)]
pub struct Controller<G: Gait> {
    config: ControllerConfig,
    gait: G,
    mode: Mode,
    window: u32,
    time_in_window_us: u64,
    gait_time_us: u64,
    last_command_m: [f32; BAR_COUNT],
    command_known: bool,
    last_tick_us: Option<u64>,
    readings: Option<BankReadings>,
    /// The last fresh reading's own time stamp and the controller time it came in at: a
    /// reading is fresh when stamped later, and plausible when its clock has not run further
    /// ahead of the controller's than [`READING_CLOCK_LEAD_US`]. `None` after `Reset`.
    reading_clock: Option<(u64, u64)>,
    last_fresh_at_us: Option<u64>,
    /// Since when the bank has failed every command with a transient error (`None`: the last
    /// one went out), and whether this tick's failed ([`Controller::command_failed`]).
    commands_failing_since_us: Option<u64>,
    command_failed_this_tick: bool,
    state_since_us: u64,
}

/// How far the readings' clock may run ahead of the controller's, beyond the sensor timeout
/// (1 s). Both clocks advance one period per period (lockstep: simulated time, real time: the
/// monotonic clocks of the two processes), so a reading that jumps further is damaged or comes
/// from a foreign clock; taking it would make every later reading look stale.
pub const READING_CLOCK_LEAD_US: u64 = 1_000_000;

/// How far outside the stroke a measured length may be before it is implausible
/// ([`FaultReason::ImplausibleReading`]): 10 mm, ten times the homing tolerance; the end stops
/// hold a bar within the stroke, so a reading beyond it is an encoder or unit error.
pub const READING_STROKE_MARGIN_M: f32 = 0.010;

const fn transient(kind: ErrorKind) -> bool {
    matches!(kind, ErrorKind::Timeout | ErrorKind::Communication)
}

fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

fn non_finite(r: &BankReadings) -> Option<Channel> {
    for (i, a) in r.actuators.iter().enumerate() {
        if !a.length_m.is_finite() {
            return Some(Channel::Length(i as u8));
        }
        if !a.force_n.is_finite() {
            return Some(Channel::Force(i as u8));
        }
    }
    let imu = &r.imu;
    let all = imu
        .orientation_wxyz
        .iter()
        .chain(&imu.angular_rate_rad_s)
        .chain(&imu.specific_force_m_s2);
    if all.into_iter().any(|v| !v.is_finite()) {
        Some(Channel::Imu)
    } else {
        None
    }
}

impl<G: Gait> Controller<G> {
    /// A controller in `Idle`. Refuses an invalid configuration and a gait that leaves the
    /// stroke or is faster than the rate limit (as far as the gait tells in advance).
    pub fn new(config: ControllerConfig, gait: G) -> Result<Self, ConfigError> {
        config.validate()?;
        if let Some((lo, hi)) = gait.length_range_m()
            && !(lo >= config.min_length_m && hi <= config.max_length_m && lo <= hi)
        {
            return Err(ConfigError::GaitOutsideStroke {
                gait_min_m: lo,
                gait_max_m: hi,
            });
        }
        if let Some(peak) = gait.peak_rate_m_per_s()
            && (peak.is_nan() || peak > config.max_rate_m_per_s)
        {
            return Err(ConfigError::GaitTooFast {
                peak_m_per_s: peak,
                max_m_per_s: config.max_rate_m_per_s,
            });
        }
        Ok(Self {
            config,
            gait,
            mode: Mode::Idle,
            window: 0,
            time_in_window_us: 0,
            gait_time_us: 0,
            last_command_m: [config.min_length_m; BAR_COUNT],
            command_known: false,
            last_tick_us: None,
            readings: None,
            reading_clock: None,
            last_fresh_at_us: None,
            commands_failing_since_us: None,
            command_failed_this_tick: false,
            state_since_us: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The gait.
    pub fn gait(&self) -> &G {
        &self.gait
    }

    /// The gait, e.g. to give a closed-loop gait a new heading. Changing a gait's behaviour
    /// mid-run is the caller's responsibility; determinism holds as long as the calls are
    /// part of the replayed sequence.
    pub fn gait_mut(&mut self) -> &mut G {
        &mut self.gait
    }

    /// The current state.
    pub fn state(&self) -> State {
        match self.mode {
            Mode::Idle => State::Idle,
            Mode::Homing { .. } => State::Homing,
            Mode::Ready => State::Ready,
            Mode::Running { .. } => State::Running {
                window: self.window,
                time_in_window_us: self.time_in_window_us,
            },
            Mode::Paused => State::Paused {
                window: self.window,
                time_in_window_us: self.time_in_window_us,
            },
            Mode::Stopping { .. } => State::Stopping,
            Mode::Fault(r) => State::Fault(r),
        }
    }

    /// When the state last changed by a command or a fault, or a tick's phase change
    /// (controller clock, microseconds).
    pub fn state_since_us(&self) -> u64 {
        self.state_since_us
    }

    /// The gait clock (microseconds, pauses excluded); 0 before the first start.
    pub fn gait_time_us(&self) -> u64 {
        self.gait_time_us
    }

    /// The lengths commanded by the last tick (metres).
    pub fn last_command_m(&self) -> [f32; BAR_COUNT] {
        self.last_command_m
    }

    /// The latest fresh readings, if any.
    pub fn last_readings(&self) -> Option<&BankReadings> {
        self.readings.as_ref()
    }

    /// Applies an operator command now; a refused command changes nothing.
    pub fn handle(&mut self, now_us: u64, cmd: OperatorCommand) -> Result<(), Refusal> {
        use OperatorCommand as C;
        use RefusalReason as R;
        let refuse = |reason| {
            Err(Refusal {
                command: cmd,
                state: self.state().kind(),
                reason,
            })
        };
        let next = match (self.mode, cmd) {
            (Mode::Fault(_), C::EmergencyStop) => return Ok(()),
            (_, C::EmergencyStop) => Mode::Fault(FaultReason::EmergencyStop),
            (Mode::Fault(_), C::Reset) => {
                // a reading clock that jumped (the fault's likely cause) is taken afresh
                self.reading_clock = None;
                Mode::Idle
            }
            (Mode::Fault(_), _) => return refuse(R::Faulted),
            (_, C::Reset) => return refuse(R::NotFaulted),

            (Mode::Idle, C::Start) => Mode::Homing { ramp: None },
            (Mode::Ready, C::Start) => {
                self.begin_gait();
                Mode::Running { first_tick: true }
            }
            (Mode::Homing { .. } | Mode::Running { .. }, C::Start) => {
                return refuse(R::AlreadyStarted);
            }
            (Mode::Paused, C::Start) => return refuse(R::Paused),
            (Mode::Stopping { .. }, C::Start | C::Pause | C::Stop) => return refuse(R::Stopping),

            (Mode::Running { .. }, C::Pause) => Mode::Paused,
            (Mode::Paused, C::Pause) => return refuse(R::AlreadyPaused),
            (_, C::Pause) => return refuse(R::NotRunning),

            (Mode::Paused, C::Resume) => Mode::Running { first_tick: true },
            (_, C::Resume) => return refuse(R::NotPaused),

            (Mode::Homing { .. } | Mode::Running { .. } | Mode::Paused, C::Stop) => {
                Mode::Stopping { ramp: None }
            }
            (Mode::Idle | Mode::Ready, C::Stop) => return refuse(R::NotMoving),
        };
        self.mode = next;
        self.state_since_us = now_us;
        Ok(())
    }

    /// Reports that the bank refused the last command. Any kind but the transient ones
    /// (timeout, communication) is a fault at once. Transient failures are ridden out (the next
    /// tick sends a new command) unless every command has failed for longer than
    /// `sensor_timeout_us`: then the commands are not getting through (a write path that is
    /// down while the readings still come) and that is a fault too.
    pub fn command_failed(&mut self, now_us: u64, kind: ErrorKind) {
        if !transient(kind) {
            self.fault(now_us, FaultReason::CommandRejected { kind });
            return;
        }
        self.command_failed_this_tick = true;
        let since_us = *self.commands_failing_since_us.get_or_insert(now_us);
        if now_us.saturating_sub(since_us) > self.config.sensor_timeout_us {
            self.fault(now_us, FaultReason::CommandRejected { kind });
        }
    }

    /// One control period at controller time `now_us`. `readings` is `Err(kind)` when the bank
    /// could not be read: `Timeout`/`Communication` count as "no fresh readings" (a fault once
    /// that lasts longer than `sensor_timeout_us`), any other kind is an actuator fault.
    pub fn tick(&mut self, now_us: u64, readings: Result<&BankReadings, ErrorKind>) -> TickOutput {
        let dt_us = match self.last_tick_us {
            Some(last) if now_us < last => {
                self.fault(
                    now_us,
                    FaultReason::ClockWentBackwards {
                        last_us: last,
                        now_us,
                    },
                );
                0
            }
            Some(last) => {
                self.last_tick_us = Some(now_us);
                now_us - last
            }
            None => {
                self.last_tick_us = Some(now_us);
                self.config.control_period_us
            }
        };
        if self.last_fresh_at_us.is_none() {
            self.last_fresh_at_us = Some(now_us);
        }
        // the previous tick's command went out (or none was sent): no failing streak
        if !core::mem::take(&mut self.command_failed_this_tick) {
            self.commands_failing_since_us = None;
        }

        let fresh = self.intake(now_us, readings);
        if !fresh {
            let silent_us = now_us.saturating_sub(self.last_fresh_at_us.unwrap_or(now_us));
            if silent_us > self.config.sensor_timeout_us {
                self.fault(now_us, FaultReason::SensorTimeout { silent_us });
            }
        }

        let (target, gait_time_us, limit) = self.decide(now_us, dt_us, fresh);
        let (command, rate_limited, stroke_limited) = if limit {
            self.limit(target, dt_us)
        } else {
            (target, 0, 0)
        };
        self.last_command_m = command;
        TickOutput {
            command: BankCommand {
                target_length_m: command,
            },
            command_valid: self.command_known,
            state: self.state(),
            gait_time_us,
            fresh_readings: fresh,
            rate_limited,
            stroke_limited,
        }
    }

    /// Takes in this tick's readings; returns whether they were fresh (and valid).
    fn intake(&mut self, now_us: u64, readings: Result<&BankReadings, ErrorKind>) -> bool {
        let faulted = matches!(self.mode, Mode::Fault(_));
        let r = match readings {
            Err(kind) => {
                if !transient(kind) {
                    self.fault(now_us, FaultReason::Actuator { bar: None, kind });
                }
                return false;
            }
            Ok(r) => r,
        };
        if let Some((last_us, at_us)) = self.reading_clock {
            if r.time_us <= last_us {
                return false;
            }
            let limit_us = last_us
                .saturating_add(now_us.saturating_sub(at_us))
                .saturating_add(self.config.sensor_timeout_us)
                .saturating_add(READING_CLOCK_LEAD_US);
            if r.time_us > limit_us {
                self.fault(
                    now_us,
                    FaultReason::ReadingClockAhead {
                        reading_us: r.time_us,
                        limit_us,
                    },
                );
                return false;
            }
        }
        if let Some(ch) = non_finite(r) {
            self.fault(now_us, FaultReason::NonFiniteReading(ch));
            return false;
        }
        let (lo, hi) = (
            self.config.min_length_m - READING_STROKE_MARGIN_M,
            self.config.max_length_m + READING_STROKE_MARGIN_M,
        );
        if let Some((bar, a)) = r
            .actuators
            .iter()
            .enumerate()
            .find(|(_, a)| !(lo..=hi).contains(&a.length_m))
        {
            self.fault(
                now_us,
                FaultReason::ImplausibleReading {
                    bar: bar as u8,
                    length_m: a.length_m,
                },
            );
            return false;
        }
        self.readings = Some(*r);
        self.reading_clock = Some((r.time_us, now_us));
        self.last_fresh_at_us = Some(now_us);
        if faulted {
            return true;
        }
        if let Some((bar, kind)) = r
            .actuators
            .iter()
            .enumerate()
            .find_map(|(i, a)| a.status.fault().map(|k| (i as u8, k)))
        {
            self.fault(
                now_us,
                FaultReason::Actuator {
                    bar: Some(bar),
                    kind,
                },
            );
            return true;
        }
        if !self.command_known {
            let (lo, hi) = (self.config.min_length_m, self.config.max_length_m);
            self.last_command_m = r.lengths_m().map(|l| clamp(l, lo, hi));
            self.command_known = true;
            return true;
        }
        if !matches!(self.mode, Mode::Idle) {
            let limit = self.config.tracking_error_limit_m;
            let worst = r
                .lengths_m()
                .iter()
                .zip(&self.last_command_m)
                .map(|(m, c)| (m - c).abs())
                .enumerate()
                .fold(None, |w: Option<(usize, f32)>, (i, e)| match w {
                    Some((_, we)) if we >= e => w,
                    _ => Some((i, e)),
                });
            if let Some((bar, error_m)) = worst
                && error_m > limit
            {
                self.fault(
                    now_us,
                    FaultReason::TrackingError {
                        bar: bar as u8,
                        error_m,
                    },
                );
            }
        }
        true
    }

    /// Whether fresh readings show every bar within tolerance of the retracted length.
    fn retracted(&self, fresh: bool) -> bool {
        let (min, tol) = (self.config.min_length_m, self.config.homing_tolerance_m);
        fresh
            && self
                .readings
                .is_some_and(|r| r.lengths_m().iter().all(|l| (l - min).abs() <= tol))
    }

    fn begin_gait(&mut self) {
        self.gait.restart();
        self.gait_time_us = 0;
        self.window = 0;
        self.time_in_window_us = 0;
    }

    /// The target of this tick by state, the gait clock to report, and whether to apply the
    /// stroke and rate limits (not in Idle, which follows the measured lengths, nor in Fault,
    /// which holds).
    fn decide(
        &mut self,
        now_us: u64,
        dt_us: u64,
        fresh: bool,
    ) -> ([f32; BAR_COUNT], Option<u64>, bool) {
        let hold = self.last_command_m;
        let min = self.config.min_length_m;
        match self.mode {
            Mode::Fault(_) => (hold, None, false),
            Mode::Idle => {
                let (lo, hi) = (min, self.config.max_length_m);
                let target = match self.readings {
                    Some(r) if fresh => r.lengths_m().map(|l| clamp(l, lo, hi)),
                    _ => hold,
                };
                (target, None, false)
            }
            Mode::Ready => ([min; BAR_COUNT], None, true),
            Mode::Paused => (hold, Some(self.gait_time_us), true),
            Mode::Homing { ramp } | Mode::Stopping { ramp } => {
                if !self.command_known {
                    return (hold, None, false);
                }
                let ramp = ramp
                    .unwrap_or_else(|| Ramp::new(now_us, hold, min, self.config.ramp_rate_m_per_s));
                let homing = matches!(self.mode, Mode::Homing { .. });
                self.mode = if homing {
                    Mode::Homing { ramp: Some(ramp) }
                } else {
                    Mode::Stopping { ramp: Some(ramp) }
                };
                let target = ramp.at(now_us);
                if now_us >= ramp.end_us && self.retracted(fresh) {
                    self.state_since_us = now_us;
                    if homing {
                        self.begin_gait();
                        self.mode = Mode::Running { first_tick: true };
                        return self.run_gait(now_us, 0, fresh);
                    }
                    self.mode = Mode::Ready;
                } else if now_us.saturating_sub(ramp.end_us) > self.config.settle_timeout_us {
                    let reason = if homing {
                        FaultReason::HomingTimeout
                    } else {
                        FaultReason::StopTimeout
                    };
                    self.fault(now_us, reason);
                    return (hold, None, false);
                }
                (target, None, true)
            }
            Mode::Running { .. } => self.run_gait(now_us, dt_us, fresh),
        }
    }

    /// Advances the gait clock (unless this is the first tick after start/resume) and asks
    /// the gait for this tick's targets.
    fn run_gait(
        &mut self,
        now_us: u64,
        dt_us: u64,
        fresh: bool,
    ) -> ([f32; BAR_COUNT], Option<u64>, bool) {
        if let Mode::Running { first_tick } = self.mode {
            if !first_tick {
                self.gait_time_us = self.gait_time_us.saturating_add(dt_us);
            }
            self.mode = Mode::Running { first_tick: false };
        }
        let readings = self.readings.unwrap_or_default();
        let input = GaitInput {
            gait_time_us: self.gait_time_us,
            readings: &readings,
            fresh,
            last_command_m: &self.last_command_m,
            config: &self.config,
        };
        let step = self.gait.update(&input);
        let target = match step {
            GaitStep::Continue {
                target_length_m, ..
            }
            | GaitStep::Finished { target_length_m } => target_length_m,
            GaitStep::Fault(f) => {
                self.fault(now_us, FaultReason::Gait(f));
                return (self.last_command_m, None, false);
            }
        };
        if let Some(bar) = target.iter().position(|t| !t.is_finite()) {
            self.fault(
                now_us,
                FaultReason::Gait(GaitFault::NonFiniteTarget { bar: bar as u8 }),
            );
            return (self.last_command_m, None, false);
        }
        match step {
            GaitStep::Continue {
                window,
                time_in_window_us,
                ..
            } => {
                if window != self.window {
                    self.state_since_us = now_us;
                }
                self.window = window;
                self.time_in_window_us = time_in_window_us;
            }
            _ => {
                self.mode = Mode::Stopping { ramp: None };
                self.state_since_us = now_us;
            }
        }
        (target, Some(self.gait_time_us), true)
    }

    /// Clamps to the stroke, then limits the change from the last command to
    /// `max_rate * dt` (the last command is inside the stroke, so the result is too).
    fn limit(&self, target: [f32; BAR_COUNT], dt_us: u64) -> ([f32; BAR_COUNT], u8, u8) {
        let (lo, hi) = (self.config.min_length_m, self.config.max_length_m);
        let max_step = self.config.max_rate_m_per_s * (dt_us as f32 * 1.0e-6);
        let mut out = [lo; BAR_COUNT];
        let (mut rate, mut stroke) = (0u8, 0u8);
        for (i, ((o, &t), &prev)) in out
            .iter_mut()
            .zip(&target)
            .zip(&self.last_command_m)
            .enumerate()
        {
            let c = clamp(t, lo, hi);
            if c != t {
                stroke |= 1 << i;
            }
            let d = c - prev;
            let v = if d > max_step {
                rate |= 1 << i;
                prev + max_step
            } else if d < -max_step {
                rate |= 1 << i;
                prev - max_step
            } else {
                c
            };
            *o = clamp(v, lo, hi);
        }
        (out, rate, stroke)
    }

    fn fault(&mut self, now_us: u64, reason: FaultReason) {
        if !matches!(self.mode, Mode::Fault(_)) {
            self.mode = Mode::Fault(reason);
            self.state_since_us = now_us;
        }
    }
}

/// One step of the imperative shell: read the bank, tick, send the command. A read error is
/// passed to [`Controller::tick`] as its kind; a refused command is reported with
/// [`Controller::command_failed`] (the returned state includes that fault).
pub fn drive<B: ActuatorBank, G: Gait>(
    ctrl: &mut Controller<G>,
    bank: &mut B,
    now_us: u64,
) -> TickOutput {
    let readings = bank.read().map_err(|e| e.kind());
    let mut out = ctrl.tick(now_us, readings.as_ref().map_err(|k| *k));
    if out.command_valid
        && let Err(e) = bank.command(&out.command)
    {
        ctrl.command_failed(now_us, e.kind());
        out.state = ctrl.state();
    }
    out
}
