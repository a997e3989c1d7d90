//! A closed-loop rolling gait (issue 8): sense the resting face, choose the bar(s) whose
//! extension tips the robot toward the goal, extend them with a STEP profile, retract, confirm
//! where the robot ended up, and repeat.
//!
//! # Cycle
//! 1. **Settle**: all bars retracted; wait until the robot is at rest (filtered IMU rate below
//!    [`RollingConfig::rest_rate_rad_s`] and the sensed face unchanged for
//!    [`RollingConfig::debounce_us`]; at most [`RollingConfig::settle_timeout_us`]).
//! 2. **Confirm** the previous action against the [`TipTable`] prediction: the sensed face is on
//!    the predicted rhombus ([`Confirmation::Confirmed`]), on another one
//!    ([`Confirmation::Unexpected`]: re-plan from where the robot is), or still on the start
//!    rhombus (a missed tip, [`Confirmation::Missed`]: that action is penalised from that face and
//!    another is tried). The position estimate (odometry: the predicted ground displacement of
//!    each completed tip, rotated into the world with the IMU orientation at its start) is
//!    updated.
//! 3. **Plan** from the sensed face: every action of the table whose predicted end face is on
//!    another rhombus is a candidate; its predicted displacement in the world is
//!    `q * displacement_body` (`q` the IMU orientation). For a heading, the feasible tips are those
//!    that make forward progress along it; among them the one that ends closest to the commanded
//!    line (the line through the start point along the heading) wins, with a small bonus for
//!    progress. For a point, the tip that ends closest to it.
//! 4. **Extend** the action's bars from the retracted to the extended length with
//!    `STEP(t, 0, L_r, T, L_e)` over [`RollingConfig::window_us`] (eq. 24). A change of rhombus
//!    sensed during the extension is the tip; with [`RollingConfig::early_retract`] the bars start
//!    retracting as soon as the expected rhombus is sensed.
//! 5. **Retract** with a STEP from wherever the bars are, over the same peak rate; back to 1.
//!
//! Faces are sensed by [`FaceSet::sense`] (contacts, IMU) and debounced: a new face counts
//! only after it has been sensed continuously for `debounce_us`, which rejects flickering
//! contact bits and IMU noise.
//!
//! `no_std`, no allocator, no panics; the clock is the gait time (integer microseconds);
//! the only transcendental functions (`cos`/`sin` of the commanded heading, at construction)
//! come from the `libm` crate on every target.

use crate::faces::{FACE_COUNT, FaceId, FaceSet};
use crate::gait::{Gait, GaitFault, GaitInput, GaitStep};
use crate::geom::{V3, norm, rotate, unit_quat};
use crate::profile::Profile;
use crate::tipmodel::{ACTION_COUNT, ACTIONS, Outcome, TipTable};
use sixbar_hal::BAR_COUNT;

/// [`GaitFault::Code`] of the rolling gait: no face could be sensed for
/// [`RollingConfig::lost_timeout_us`] (no usable IMU and no contacts that name a face).
pub const FAULT_NO_FACE: u16 = 801;
/// [`GaitFault::Code`]: the profile could not be evaluated (non-finite lengths).
pub const FAULT_PROFILE: u16 = 802;
/// [`GaitFault::Code`]: no action of the table moves the robot from the sensed face.
pub const FAULT_NO_ACTION: u16 = 803;

/// Where to go.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Goal {
    /// Keep rolling along this world direction (unit vector in the ground plane, x and y).
    Heading {
        /// Unit direction `[cos, sin]` of the heading (from world +x towards +y).
        unit: [f64; 2],
    },
    /// Roll to this point (metres, relative to the start position) and stop within `tolerance_m`.
    Point {
        /// Target relative to the start (m, world x and y).
        xy_m: [f64; 2],
        /// Finish when the position estimate is this close (m).
        tolerance_m: f64,
    },
}

impl Goal {
    /// A heading in degrees from world +x towards +y (`libm` `cos`/`sin`, the same bits on every
    /// target). `None` for a non-finite angle.
    pub fn heading_deg(deg: f64) -> Option<Self> {
        if !deg.is_finite() {
            return None;
        }
        let r = deg * (core::f64::consts::PI / 180.0);
        Some(Self::Heading {
            unit: [libm::cos(r), libm::sin(r)],
        })
    }

    /// A point (m, relative to the start); `None` for non-finite values or a tolerance <= 0.
    pub fn point(x_m: f64, y_m: f64, tolerance_m: f64) -> Option<Self> {
        (x_m.is_finite() && y_m.is_finite() && tolerance_m.is_finite() && tolerance_m > 0.0)
            .then_some(Self::Point {
                xy_m: [x_m, y_m],
                tolerance_m,
            })
    }
}

/// Timing and limits of the rolling gait.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RollingConfig {
    /// Retracted (resting) length of every bar (m). Default 0.18.
    pub retracted_m: f32,
    /// Extended length of an acting bar (m). Default 0.26.
    pub extended_m: f32,
    /// Duration of one full extension (and of a full retraction), the STEP window (us).
    /// Default 5 s: the paper's 80 mm in 5 s (peak 24 mm/s with STEP).
    pub window_us: u64,
    /// Interpolation profile. Default STEP (eq. 24).
    pub profile: Profile,
    /// Shortest rest before the face is read (us). Default 0.3 s.
    pub settle_min_us: u64,
    /// Longest wait for rest; then the face is read anyway (us). Default 4 s.
    pub settle_timeout_us: u64,
    /// At rest when the filtered IMU angular rate is below this (rad/s). Default 0.05.
    pub rest_rate_rad_s: f32,
    /// A sensed face counts only after this long without change (us). Default 80 ms.
    pub debounce_us: u64,
    /// Start retracting as soon as the expected rhombus is sensed during an extension.
    /// Default false (always extend fully, as the paper's schedule does).
    pub early_retract: bool,
    /// Stop after this many actions (0: never). Default 0.
    pub max_actions: u32,
    /// Fault when no face was sensed for this long (us). Default 5 s.
    pub lost_timeout_us: u64,
}

impl Default for RollingConfig {
    fn default() -> Self {
        Self {
            retracted_m: 0.18,
            extended_m: 0.26,
            window_us: 5_000_000,
            profile: Profile::Step,
            settle_min_us: 300_000,
            settle_timeout_us: 4_000_000,
            rest_rate_rad_s: 0.05,
            debounce_us: 80_000,
            early_retract: false,
            max_actions: 0,
            lost_timeout_us: 5_000_000,
        }
    }
}

/// Why a rolling gait could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RollingError {
    /// Lengths not finite, not positive or not `retracted < extended`.
    BadLengths,
    /// The window is zero.
    ZeroWindow,
}

impl core::fmt::Display for RollingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::BadLengths => "rolling gait lengths must be finite with 0 < retracted < extended",
            Self::ZeroWindow => "rolling gait window must be > 0",
        })
    }
}

/// How an action ended, compared with the table's prediction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Confirmation {
    /// On the predicted rhombus (or closed face).
    Confirmed,
    /// On another rhombus than predicted: re-planned from there.
    Unexpected,
    /// No tip: still on the start rhombus.
    Missed,
}

/// One completed action.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollEvent {
    /// Action number (0-based).
    pub index: u32,
    /// Bars extended (bit `i`: `L_{i+1}`).
    pub bars: u8,
    /// Face sensed before the action.
    pub start: FaceId,
    /// Face the table predicted.
    pub expected: FaceId,
    /// Face sensed after it.
    pub sensed: FaceId,
    /// The verdict.
    pub result: Confirmation,
    /// Gait time of the extension start and of the confirmation (us).
    pub started_us: u64,
    /// Gait time of the confirmation (us).
    pub confirmed_us: u64,
    /// Gait time at which the tip was first sensed during the action (us).
    pub tip_sensed_us: Option<u64>,
    /// Position estimate after it (m, relative to the start).
    pub position_m: [f64; 2],
}

/// Counters of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RollingStats {
    /// Actions started.
    pub actions: u32,
    /// Confirmed tips.
    pub confirmed: u32,
    /// Tips onto another face than predicted.
    pub unexpected: u32,
    /// Actions that tipped nothing.
    pub missed: u32,
    /// Early retractions.
    pub early_retractions: u32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Plan {
    action: u8,
    start: FaceId,
    expected: FaceId,
    world_disp: [f64; 2],
    q: [f64; 4],
    started_us: u64,
    tip_us: Option<u64>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Settle { since_us: u64 },
    Extend { since_us: u64 },
    Retract { since_us: u64, from_m: [f32; BAR_COUNT], duration_us: u64 },
    Done,
}

/// The rolling gait, borrowing its [`TipTable`] (derive it once, e.g. into a `static`).
#[derive(Clone, Copy, Debug)]
pub struct RollingGait<'t> {
    table: &'t TipTable,
    cfg: RollingConfig,
    goal: Goal,
    phase: Phase,
    // sensing
    raw: Option<FaceId>,
    raw_since_us: u64,
    face: Option<FaceId>,
    face_since_us: u64,
    last_face_us: u64,
    rate_filt: f64,
    q: Option<[f64; 4]>,
    // bookkeeping
    plan: Option<Plan>,
    position: [f64; 2],
    failures: [[u8; ACTION_COUNT]; FACE_COUNT],
    stats: RollingStats,
    last_event: Option<RollEvent>,
    last_command: [f32; BAR_COUNT],
}

impl<'t> RollingGait<'t> {
    /// A rolling gait toward `goal`, using `table` (whose lengths should match `cfg`).
    pub fn new(table: &'t TipTable, cfg: RollingConfig, goal: Goal) -> Result<Self, RollingError> {
        let ok = |v: f32| v.is_finite() && v > 0.0;
        if !(ok(cfg.retracted_m) && ok(cfg.extended_m) && cfg.retracted_m < cfg.extended_m) {
            return Err(RollingError::BadLengths);
        }
        if cfg.window_us == 0 {
            return Err(RollingError::ZeroWindow);
        }
        let mut g = Self {
            table,
            cfg,
            goal,
            phase: Phase::Settle { since_us: 0 },
            raw: None,
            raw_since_us: 0,
            face: None,
            face_since_us: 0,
            last_face_us: 0,
            rate_filt: 0.0,
            q: None,
            plan: None,
            position: [0.0; 2],
            failures: [[0; ACTION_COUNT]; FACE_COUNT],
            stats: RollingStats::default(),
            last_event: None,
            last_command: [cfg.retracted_m; BAR_COUNT],
        };
        g.restart();
        Ok(g)
    }

    /// The configuration.
    pub fn config(&self) -> &RollingConfig {
        &self.cfg
    }
    /// The goal.
    pub fn goal(&self) -> Goal {
        self.goal
    }
    /// Sets a new goal (takes effect at the next plan); the commanded line starts at the
    /// current position estimate.
    pub fn set_goal(&mut self, goal: Goal) {
        self.goal = goal;
    }
    /// The debounced resting face, if known.
    pub fn face(&self) -> Option<FaceId> {
        self.face
    }
    /// Position estimate (odometry, m, relative to the start).
    pub fn position_estimate_m(&self) -> [f64; 2] {
        self.position
    }
    /// Counters.
    pub fn stats(&self) -> RollingStats {
        self.stats
    }
    /// The last completed action.
    pub fn last_event(&self) -> Option<RollEvent> {
        self.last_event
    }
    /// The bars being extended now (bit mask), 0 when none.
    pub fn active_bars(&self) -> u8 {
        match (self.phase, self.plan) {
            (Phase::Extend { .. } | Phase::Retract { .. }, Some(p)) => ACTIONS[usize::from(p.action)],
            _ => 0,
        }
    }
    /// The table.
    pub fn table(&self) -> &'t TipTable {
        self.table
    }

    fn faces(&self) -> &'t FaceSet {
        self.table.faces()
    }

    fn sense(&mut self, input: &GaitInput<'_>) {
        let t = input.gait_time_us;
        if !input.fresh {
            return;
        }
        let r = input.readings;
        if let Some(q) = unit_quat(r.imu.orientation_wxyz) {
            self.q = Some(q);
        }
        let w = r.imu.angular_rate_rad_s.map(f64::from);
        let rate = libm::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        if rate.is_finite() {
            // first-order low-pass, 50 ms time constant at 1 kHz
            self.rate_filt += (rate - self.rate_filt) * 0.02;
        }
        let sensed = self.faces().sense(r.ground_contact, r.imu.orientation_wxyz).map(|s| s.face);
        if sensed != self.raw {
            self.raw = sensed;
            self.raw_since_us = t;
        }
        if let Some(f) = self.raw {
            self.last_face_us = t;
            if Some(f) != self.face && t.saturating_sub(self.raw_since_us) >= self.cfg.debounce_us {
                self.face = Some(f);
                self.face_since_us = t;
            }
        }
    }

    fn same_rhombus(&self, a: FaceId, b: FaceId) -> bool {
        self.faces().same_rhombus(a, b)
    }

    fn world_xy(&self, q: [f64; 4], body: V3) -> [f64; 2] {
        let w = rotate(q, body);
        [w[0], w[1]]
    }

    /// Chooses the next action from `face` (module docs); `None` if nothing moves the robot.
    fn choose(&self, face: FaceId, q: [f64; 4]) -> Option<(usize, Outcome, [f64; 2])> {
        let f = usize::from(face) % FACE_COUNT;
        let p = self.position;
        let mut cands: [Option<(usize, Outcome, [f64; 2])>; ACTION_COUNT] = [None; ACTION_COUNT];
        let mut best_progress = f64::NEG_INFINITY;
        for (a, c) in cands.iter_mut().enumerate() {
            let Some(o) = self.table.outcome(face, a) else { continue };
            if self.same_rhombus(o.end_face, face) || self.failures[f][a] >= 2 {
                continue;
            }
            let w = self.world_xy(q, o.displacement_body);
            if !(w[0].is_finite() && w[1].is_finite()) || norm([w[0], w[1], 0.0]) < 0.03 {
                continue;
            }
            *c = Some((a, *o, w));
            if let Goal::Heading { unit } = self.goal {
                best_progress = best_progress.max(unit[0] * w[0] + unit[1] * w[1]);
            }
        }
        let mut best: Option<(f64, (usize, Outcome, [f64; 2]))> = None;
        for c in cands.iter().flatten() {
            let (a, o, w) = *c;
            let after = [p[0] + w[0], p[1] + w[1]];
            let len = norm([w[0], w[1], 0.0]);
            let penalty = 0.02 * f64::from(self.failures[f][a]) + if o.ambiguous { 0.005 } else { 0.0 };
            let cost = match self.goal {
                Goal::Heading { unit } => {
                    let progress = unit[0] * w[0] + unit[1] * w[1];
                    let lateral = -unit[1] * after[0] + unit[0] * after[1];
                    if progress > 0.3 * len {
                        lateral.abs() + 0.2 * (best_progress - progress)
                    } else {
                        // not forward: only if nothing is (sideways or back, the least bad)
                        10.0 + lateral.abs() - progress
                    }
                }
                Goal::Point { xy_m, .. } => {
                    let d = [xy_m[0] - after[0], xy_m[1] - after[1]];
                    norm([d[0], d[1], 0.0])
                }
            } + penalty;
            if best.is_none_or(|(b, _)| cost < b) {
                best = Some((cost, *c));
            }
        }
        best.map(|(_, c)| c)
    }

    fn confirm(&mut self, now: u64, face: FaceId) {
        let Some(plan) = self.plan.take() else { return };
        let result = if self.same_rhombus(face, plan.expected) {
            Confirmation::Confirmed
        } else if self.same_rhombus(face, plan.start) {
            Confirmation::Missed
        } else {
            Confirmation::Unexpected
        };
        let a = usize::from(plan.action);
        let s = usize::from(plan.start) % FACE_COUNT;
        match result {
            Confirmation::Confirmed => {
                self.stats.confirmed += 1;
                self.position[0] += plan.world_disp[0];
                self.position[1] += plan.world_disp[1];
                self.failures[s][a] = self.failures[s][a].saturating_sub(1);
            }
            Confirmation::Missed => {
                self.stats.missed += 1;
                self.failures[s][a] = self.failures[s][a].saturating_add(1);
            }
            Confirmation::Unexpected => {
                self.stats.unexpected += 1;
                self.failures[s][a] = self.failures[s][a].saturating_add(1);
                // odometry: the predicted displacement of an action that ends where we are
                let mut disp = None;
                for k in 0..ACTION_COUNT {
                    if let Some(o) = self.table.outcome(plan.start, k)
                        && self.same_rhombus(o.end_face, face)
                    {
                        disp = Some(self.world_xy(plan.q, o.displacement_body));
                        break;
                    }
                }
                if let Some(d) = disp {
                    self.position[0] += d[0];
                    self.position[1] += d[1];
                }
            }
        }
        self.last_event = Some(RollEvent {
            index: self.stats.actions.saturating_sub(1),
            bars: ACTIONS[a % ACTION_COUNT],
            start: plan.start,
            expected: plan.expected,
            sensed: face,
            result,
            started_us: plan.started_us,
            confirmed_us: now,
            tip_sensed_us: plan.tip_us,
            position_m: self.position,
        });
    }

    fn goal_reached(&self) -> bool {
        match self.goal {
            Goal::Heading { .. } => false,
            Goal::Point { xy_m, tolerance_m } => {
                let d = [xy_m[0] - self.position[0], xy_m[1] - self.position[1]];
                norm([d[0], d[1], 0.0]) <= tolerance_m
            }
        }
    }

    fn retracted(&self) -> [f32; BAR_COUNT] {
        [self.cfg.retracted_m; BAR_COUNT]
    }

    fn step(&self, window: u32, t_in: u64, target: [f32; BAR_COUNT]) -> GaitStep {
        GaitStep::Continue {
            target_length_m: target,
            window,
            time_in_window_us: t_in,
        }
    }

    fn start_retract(&mut self, t: u64) {
        let lo = self.cfg.retracted_m;
        let stroke = self.cfg.extended_m - lo;
        let from = self.last_command;
        let frac = from.iter().fold(0.0f32, |m, &l| m.max((l - lo) / stroke)).clamp(0.0, 1.0);
        let d = (self.cfg.window_us as f64 * f64::from(frac)) as u64;
        self.phase = Phase::Retract {
            since_us: t,
            from_m: from,
            duration_us: d.max(1),
        };
    }
}

impl Gait for RollingGait<'_> {
    fn restart(&mut self) {
        self.phase = Phase::Settle { since_us: 0 };
        self.raw = None;
        self.face = None;
        self.raw_since_us = 0;
        self.face_since_us = 0;
        self.last_face_us = 0;
        self.rate_filt = 0.0;
        self.plan = None;
        self.position = [0.0; 2];
        self.failures = [[0; ACTION_COUNT]; FACE_COUNT];
        self.stats = RollingStats::default();
        self.last_event = None;
        self.last_command = self.retracted();
    }

    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep {
        let t = input.gait_time_us;
        self.sense(input);
        let window = self.stats.actions;
        let t_in = self.plan.map_or(0, |p| t.saturating_sub(p.started_us));
        let target = match self.phase {
            Phase::Done => return GaitStep::Finished { target_length_m: self.retracted() },
            Phase::Settle { since_us } => {
                let waited = t.saturating_sub(since_us);
                let still = self.rate_filt < f64::from(self.cfg.rest_rate_rad_s)
                    && t.saturating_sub(self.face_since_us) >= self.cfg.debounce_us
                    && self.raw == self.face;
                let ready = waited >= self.cfg.settle_min_us && (still || waited >= self.cfg.settle_timeout_us);
                if self.face.is_none() && t.saturating_sub(self.last_face_us) > self.cfg.lost_timeout_us {
                    return GaitStep::Fault(GaitFault::Code(FAULT_NO_FACE));
                }
                match (ready, self.face, self.q) {
                    (true, Some(face), Some(q)) => {
                        self.confirm(t, face);
                        let done_actions = self.cfg.max_actions != 0 && self.stats.actions >= self.cfg.max_actions;
                        if done_actions || self.goal_reached() {
                            self.phase = Phase::Done;
                            return GaitStep::Finished { target_length_m: self.retracted() };
                        }
                        let Some((a, o, w)) = self.choose(face, q) else {
                            if matches!(self.goal, Goal::Point { .. }) {
                                // no tip gets closer: as close as the robot can get
                                self.phase = Phase::Done;
                                return GaitStep::Finished { target_length_m: self.retracted() };
                            }
                            return GaitStep::Fault(GaitFault::Code(FAULT_NO_ACTION));
                        };
                        self.plan = Some(Plan {
                            action: a as u8,
                            start: face,
                            expected: o.end_face,
                            world_disp: w,
                            q,
                            started_us: t,
                            tip_us: None,
                        });
                        self.stats.actions += 1;
                        self.phase = Phase::Extend { since_us: t };
                        self.retracted()
                    }
                    _ => self.retracted(),
                }
            }
            Phase::Extend { since_us } => {
                let Some(mut plan) = self.plan else {
                    self.phase = Phase::Settle { since_us: t };
                    return self.step(window, t_in, self.retracted());
                };
                let tau = t.saturating_sub(since_us);
                if plan.tip_us.is_none() && self.face.is_some_and(|f| !self.same_rhombus(f, plan.start)) {
                    plan.tip_us = Some(t);
                    self.plan = Some(plan);
                }
                let tipped_as_expected = self.face.is_some_and(|f| self.same_rhombus(f, plan.expected));
                if tau >= self.cfg.window_us || (self.cfg.early_retract && tipped_as_expected) {
                    if tau < self.cfg.window_us {
                        self.stats.early_retractions += 1;
                    }
                    self.start_retract(t);
                    return self.update_retract(t, window, t_in);
                }
                let mask = ACTIONS[usize::from(plan.action) % ACTION_COUNT];
                let (lo, hi) = (f64::from(self.cfg.retracted_m), f64::from(self.cfg.extended_m));
                let v = match self.cfg.profile.eval(tau as f64, 0.0, lo, self.cfg.window_us as f64, hi) {
                    Ok(v) => v as f32,
                    Err(_) => return GaitStep::Fault(GaitFault::Code(FAULT_PROFILE)),
                };
                core::array::from_fn(|b| if mask & (1 << b) != 0 { v } else { self.cfg.retracted_m })
            }
            Phase::Retract { .. } => return self.update_retract(t, window, t_in),
        };
        self.last_command = target;
        self.step(window, t_in, target)
    }

    fn length_range_m(&self) -> Option<(f32, f32)> {
        Some((self.cfg.retracted_m, self.cfg.extended_m))
    }

    fn peak_rate_m_per_s(&self) -> Option<f32> {
        let window_s = self.cfg.window_us as f32 * 1.0e-6;
        Some(self.cfg.profile.peak_slope_factor() * (self.cfg.extended_m - self.cfg.retracted_m) / window_s)
    }
}

impl RollingGait<'_> {
    fn update_retract(&mut self, t: u64, window: u32, t_in: u64) -> GaitStep {
        let Phase::Retract { since_us, from_m, duration_us } = self.phase else {
            return self.step(window, t_in, self.last_command);
        };
        let tau = t.saturating_sub(since_us);
        let lo = f64::from(self.cfg.retracted_m);
        let mut target = self.retracted();
        for (out, &from) in target.iter_mut().zip(from_m.iter()) {
            if from > self.cfg.retracted_m {
                match self.cfg.profile.eval(tau as f64, 0.0, f64::from(from), duration_us as f64, lo) {
                    Ok(v) => *out = v as f32,
                    Err(_) => return GaitStep::Fault(GaitFault::Code(FAULT_PROFILE)),
                }
            }
        }
        if tau >= duration_us {
            self.phase = Phase::Settle { since_us: t };
        }
        self.last_command = target;
        self.step(window, t_in, target)
    }
}
