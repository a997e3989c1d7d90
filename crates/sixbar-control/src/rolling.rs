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
//!    rhombus (a missed tip, [`Confirmation::Missed`]). A missed or unexpected action is penalised
//!    from its start face (after three failures it is not tried from there again), so the next
//!    plan tries another. The position estimate (odometry: the predicted ground displacement of
//!    each completed tip, rotated into the world with the IMU orientation at its start) is
//!    updated.
//! 3. **Plan** from the sensed face: every action of the table whose predicted end face is on
//!    another rhombus is a candidate; its predicted displacement in the world is
//!    `q * displacement_body` (`q` the IMU orientation). For a heading, the feasible tips are
//!    those that do not go mostly backwards (progress along the heading above -0.6 of their
//!    length); among them the one that ends closest to the commanded line (the line through the
//!    start point along the heading) wins, each metre of progress given up against the most
//!    forward tip counting as half a metre of deviation and each metre that a tip goes back as
//!    one more (it has to be covered again). The robot rolls on a square lattice
//!    (every rhombus-to-rhombus tip is across its bar, and the bar of the next rhombus lies
//!    along the tip): along the lattice diagonals every tip is forward; other headings are
//!    followed by mixing tips, some of them sideways or slightly back. For a point, the tip that
//!    ends closest to it; the gait finishes within the tolerance, or when no tip gets it at least
//!    1 cm closer (the lattice's nearest point). A point farther than 0.3 m that no tip gets
//!    closer to (it lies across the directions the face tips in) is headed for as a heading
//!    from the current position until a tip gets closer again.
//! 4. **Extend** the action's bars from the retracted to the extended length with
//!    `STEP(t, 0, L_r, T, L_e)` over [`RollingConfig::window_us`] (eq. 24). A change of rhombus
//!    sensed during the extension is the tip; with [`RollingConfig::early_retract`] (the default)
//!    the bars start retracting as soon as the expected rhombus is sensed.
//! 5. **Retract** with a STEP from wherever the bars are, over the same peak rate; back to 1.
//!
//! Faces are sensed by [`FaceSet::sense`] (contacts, IMU) in every fresh reading and filtered:
//! each reading votes for its face, the votes decay over 20 readings, and a face counts only
//! when its rhombus has held a 60 % majority for `debounce_us` (the face is then the rhombus'
//! stronger one), which rejects flickering contact bits and IMU noise.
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

/// An action that missed or went astray this often from a face is not tried from it again
/// (each confirmed tip of that action from that face forgives one).
const MAX_FAILURES: u8 = 3;

/// A point goal farther than this (m, about one and a half tips) that no tip gets 1 cm closer
/// to is headed for as a heading (a detour by sideways tips); nearer, the gait finishes there.
const POINT_DETOUR_M: f64 = 0.3;

/// Readings over which the face votes decay (1/e), 20 ms at 1 kHz.
const VOTE_TICKS: f32 = 20.0;

/// [`GaitFault::Code`] of the rolling gait: no face could be sensed for
/// [`RollingConfig::lost_timeout_us`] (no usable IMU and no contacts that name a face).
pub const FAULT_NO_FACE: u16 = 801;
/// [`GaitFault::Code`]: the profile could not be evaluated (non-finite lengths).
pub const FAULT_PROFILE: u16 = 802;
/// [`GaitFault::Code`]: no action of the table moves the robot from the sensed face.
pub const FAULT_NO_ACTION: u16 = 803;
/// [`GaitFault::Code`]: the robot rests on a face but no usable IMU orientation (a unit
/// quaternion) arrived for [`RollingConfig::lost_timeout_us`], so no action can be planned.
pub const FAULT_NO_ORIENTATION: u16 = 804;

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

    /// The farthest a point goal may lie from the start along either axis, and the largest
    /// tolerance (m): 1000 km, far beyond any run, and far below where the squared distances
    /// of the heading control would overflow (1e154 m).
    pub const MAX_POINT_M: f64 = 1e6;

    /// A point (m, relative to the start); `None` for non-finite values, a coordinate beyond
    /// [`Self::MAX_POINT_M`], or a tolerance <= 0 or beyond it.
    pub fn point(x_m: f64, y_m: f64, tolerance_m: f64) -> Option<Self> {
        let within = |v: f64| v.abs() <= Self::MAX_POINT_M; // false for NaN
        (within(x_m) && within(y_m) && within(tolerance_m) && tolerance_m > 0.0).then_some(
            Self::Point {
                xy_m: [x_m, y_m],
                tolerance_m,
            },
        )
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
    /// A sensed face counts only after it has led the votes this long, and the robot is at
    /// rest only when its rhombus has not changed for this long (us). Default 80 ms.
    pub debounce_us: u64,
    /// Start retracting as soon as the expected rhombus is sensed during an extension (confirm
    /// the tip, then retract). Default true; false extends fully every time, as the paper's
    /// schedule does, which over-drives some tips (they stall on a closed face).
    pub early_retract: bool,
    /// Overlap actions: as soon as the robot is sensed on the predicted rhombus (for twice
    /// `debounce_us`, turning slower than `overlap_rate_rad_s`), plan the next action and start extending its bars while the
    /// previous ones are still retracting. Default false.
    pub overlap: bool,
    /// Largest filtered IMU rate at which an overlapping plan is made (rad/s). Default 0.2.
    pub overlap_rate_rad_s: f32,
    /// Stop after this many actions (0: never). Default 0.
    pub max_actions: u32,
    /// Fault when no face was sensed for this long (us). Default 5 s.
    pub lost_timeout_us: u64,
    /// Jam limit (N): when an extending bar's measured force exceeds it, the extension is
    /// abandoned (the bars retract at once); if the robot did not tip, the action is not tried
    /// from that face again.
    /// Default 320 N, 80 % of a 400 N actuator, so the gait backs off before the actuator's
    /// own over-force fault stops the controller.
    pub jam_force_n: f32,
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
            early_retract: true,
            overlap: false,
            overlap_rate_rad_s: 0.2,
            max_actions: 0,
            lost_timeout_us: 5_000_000,
            jam_force_n: 320.0,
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
    /// The jam force is not a positive number.
    BadJamForce,
    /// The lengths differ from those the tip table was derived for (by more than 1 um): its
    /// predictions would be of another robot's actions.
    LengthsDifferFromTable,
}

impl core::fmt::Display for RollingError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::BadLengths => "rolling gait lengths must be finite with 0 < retracted < extended",
            Self::ZeroWindow => "rolling gait window must be > 0",
            Self::BadJamForce => "rolling gait jam force must be a positive number of newtons",
            Self::LengthsDifferFromTable => {
                "rolling gait lengths differ from those its tip table was derived for (derive the \
                 table for the same retracted and extended lengths)"
            }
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
    /// The displacement the table predicted for it, in the world (m).
    pub predicted_m: [f64; 2],
    /// The extension was abandoned at the jam force ([`RollingConfig::jam_force_n`]).
    pub jammed: bool,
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
    /// Actions planned and started while the previous one was still retracting.
    pub overlaps: u32,
}

/// A candidate action: index into [`ACTIONS`], its outcome, its world displacement (m).
type Candidate = (usize, Outcome, [f64; 2]);

#[derive(Clone, Copy, Debug, PartialEq)]
struct Plan {
    action: u8,
    start: FaceId,
    expected: FaceId,
    world_disp: [f64; 2],
    q: [f64; 4],
    started_us: u64,
    tip_us: Option<u64>,
    jammed: bool,
}

/// One bar's current STEP: from `from_m` at `since_us` to `to_m` over `duration_us`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    from_m: f32,
    to_m: f32,
    since_us: u64,
    duration_us: u64,
}

impl Segment {
    const fn hold(l: f32) -> Self {
        Self {
            from_m: l,
            to_m: l,
            since_us: 0,
            duration_us: 0,
        }
    }
    fn done(&self, t: u64) -> bool {
        t.saturating_sub(self.since_us) >= self.duration_us
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Waiting for the first tick, which ramps the bars from where they are to the rest length.
    Start,
    /// Bars on their way to the rest length (ramp-in or retraction of the last action).
    Retract,
    /// At rest: waiting to read the face.
    Settle {
        since_us: u64,
    },
    /// The planned action's bars extending.
    Extend,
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
    votes: [f32; FACE_COUNT],
    leader: Option<FaceId>,
    leader_since_us: u64,
    face: Option<FaceId>,
    face_since_us: u64,
    last_face_us: u64,
    /// Gait time of the last usable IMU orientation.
    last_q_us: u64,
    rate_filt: f64,
    q: Option<[f64; 4]>,
    // bookkeeping
    plan: Option<Plan>,
    position: [f64; 2],
    failures: [[u8; ACTION_COUNT]; FACE_COUNT],
    stats: RollingStats,
    last_event: Option<RollEvent>,
    segs: [Segment; BAR_COUNT],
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
        if !ok(cfg.jam_force_n) {
            return Err(RollingError::BadJamForce);
        }
        let (table_retracted_m, table_extended_m) = table.lengths_m();
        let differs = |cfg_m: f32, table_m: f64| libm::fabs(f64::from(cfg_m) - table_m) > 1e-6;
        if differs(cfg.retracted_m, table_retracted_m) || differs(cfg.extended_m, table_extended_m)
        {
            return Err(RollingError::LengthsDifferFromTable);
        }
        let mut g = Self {
            table,
            cfg,
            goal,
            phase: Phase::Start,
            votes: [0.0; FACE_COUNT],
            leader: None,
            leader_since_us: 0,
            face: None,
            face_since_us: 0,
            last_face_us: 0,
            last_q_us: 0,
            rate_filt: 0.0,
            q: None,
            plan: None,
            position: [0.0; 2],
            failures: [[0; ACTION_COUNT]; FACE_COUNT],
            stats: RollingStats::default(),
            last_event: None,
            segs: [Segment::hold(cfg.retracted_m); BAR_COUNT],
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
            (Phase::Extend | Phase::Retract, Some(p)) => {
                ACTIONS[usize::from(p.action) % ACTION_COUNT]
            }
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
            self.last_q_us = t;
        }
        let w = r.imu.angular_rate_rad_s.map(f64::from);
        let rate = libm::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        if rate.is_finite() {
            // first-order low-pass, 50 ms time constant at 1 kHz
            self.rate_filt += (rate - self.rate_filt) * 0.02;
        }
        let sensed = self
            .faces()
            .sense(r.ground_contact, r.imu.orientation_wxyz)
            .map(|s| s.face);
        // exponentially weighted votes (time constant VOTE_TICKS readings); the leader must hold
        // a majority of the recent votes and keep it for `debounce_us` before it is the face
        for v in &mut self.votes {
            *v *= 1.0 - 1.0 / VOTE_TICKS;
        }
        if let Some(f) = sensed {
            self.last_face_us = t;
            if let Some(v) = self.votes.get_mut(usize::from(f)) {
                *v += 1.0;
            }
        }
        // the majority is counted per rhombus (its two faces together: the wing is often a
        // near tie when the robot lies on the bar); the leader is that rhombus' stronger face
        let total: f32 = self.votes.iter().sum();
        let faces = self.faces();
        let mut best: Option<(FaceId, f32)> = None;
        for k in 0..FACE_COUNT as FaceId {
            let p = faces.partner(k);
            let (v, vp) = (
                self.votes[usize::from(k)],
                self.votes[usize::from(p) % FACE_COUNT],
            );
            let region = if p == k { v } else { v + vp };
            if (v > vp || (v == vp && k <= p)) && best.is_none_or(|(_, b)| region > b) {
                best = Some((k, region));
            }
        }
        let leader = best
            .and_then(|(k, score)| (score > 0.6 * total && score > 0.5 * VOTE_TICKS).then_some(k));
        let same_region = match (leader, self.leader) {
            (Some(a), Some(b)) => self.same_rhombus(a, b),
            (None, None) => true,
            _ => false,
        };
        if !same_region {
            self.leader_since_us = t;
        }
        self.leader = leader;
        if let Some(f) = self.leader
            && Some(f) != self.face
            && t.saturating_sub(self.leader_since_us) >= self.cfg.debounce_us
        {
            // stability is judged per rhombus: rocking between its two faces is not a tip
            if !self.face.is_some_and(|g| self.same_rhombus(f, g)) {
                self.face_since_us = t;
            }
            self.face = Some(f);
        }
    }

    fn same_rhombus(&self, a: FaceId, b: FaceId) -> bool {
        self.faces().same_rhombus(a, b)
    }

    fn world_xy(&self, q: [f64; 4], body: V3) -> [f64; 2] {
        let w = rotate(q, body);
        [w[0], w[1]]
    }

    /// The actions worth trying from `face` with the robot at orientation `q`: those the table
    /// predicts to end on another rhombus, not given up on, robust to the sensed wing where
    /// possible, moving at least 3 cm; with their world displacements. Also returns the largest
    /// progress along the heading among them (`-inf` for a point goal or none).
    fn candidates(
        &self,
        face: FaceId,
        q: [f64; 4],
        goal: Goal,
    ) -> ([Option<Candidate>; ACTION_COUNT], f64) {
        let f = usize::from(face) % FACE_COUNT;
        let mut cands: [Option<Candidate>; ACTION_COUNT] = [None; ACTION_COUNT];
        let mut best_progress = f64::NEG_INFINITY;
        let partner = self.faces().partner(face);
        // on a rhombus the sensed wing may be wrong (the robot can rest almost on the bar):
        // prefer actions that end on the same rhombus from either wing
        let robust = |a: usize| {
            partner == face
                || match (self.table.outcome(face, a), self.table.outcome(partner, a)) {
                    (Some(x), Some(y)) => self.same_rhombus(x.end_face, y.end_face),
                    _ => false,
                }
        };
        let any_robust = (0..ACTION_COUNT).any(|a| {
            robust(a)
                && self
                    .table
                    .outcome(face, a)
                    .is_some_and(|o| !self.same_rhombus(o.end_face, face))
        });
        for (a, c) in cands.iter_mut().enumerate() {
            let Some(o) = self.table.outcome(face, a) else {
                continue;
            };
            if self.same_rhombus(o.end_face, face)
                || self.failures[f][a] >= MAX_FAILURES
                || (any_robust && !robust(a))
            {
                continue;
            }
            let w = self.world_xy(q, o.displacement_body);
            if !(w[0].is_finite() && w[1].is_finite()) || norm([w[0], w[1], 0.0]) < 0.03 {
                continue;
            }
            *c = Some((a, *o, w));
            if let Goal::Heading { unit } = goal {
                best_progress = best_progress.max(unit[0] * w[0] + unit[1] * w[1]);
            }
        }
        (cands, best_progress)
    }

    /// Cost of a tip by `w` from `p` towards `goal` (module docs); `None` if it does not count
    /// (a point goal that it brings less than 1 cm closer).
    fn tip_cost(goal: Goal, p: [f64; 2], w: [f64; 2], best_progress: f64) -> Option<f64> {
        let after = [p[0] + w[0], p[1] + w[1]];
        match goal {
            Goal::Heading { unit } => {
                let len = norm([w[0], w[1], 0.0]);
                let progress = unit[0] * w[0] + unit[1] * w[1];
                let lateral = -unit[1] * after[0] + unit[0] * after[1];
                Some(if progress > -0.6 * len {
                    // feasible: not a tip mostly backwards; the distance from the line after
                    // it, plus half the progress given up against the most forward tip, plus
                    // the distance it goes back (which the robot has to cover again)
                    lateral.abs() + 0.5 * (best_progress - progress) + (-progress).max(0.0)
                } else {
                    10.0 + lateral.abs() - progress
                })
            }
            Goal::Point { xy_m, .. } => {
                let d = [xy_m[0] - after[0], xy_m[1] - after[1]];
                let now = [xy_m[0] - p[0], xy_m[1] - p[1]];
                let (after_m, now_m) = (norm([d[0], d[1], 0.0]), norm([now[0], now[1], 0.0]));
                // only tips that get closer (by at least 1 cm) count
                (after_m < now_m - 0.01).then_some(after_m)
            }
        }
    }

    /// Chooses the next action from `face` (module docs); `None` if nothing moves the robot.
    /// (A two-tip lookahead, scoring each candidate with the best tip from its end face too,
    /// was tried and changed no choice at the diagonal headings: the lattice leaves none.)
    fn choose(&self, face: FaceId, q: [f64; 4]) -> Option<Candidate> {
        self.choose_for(self.goal, self.position, face, q)
            .or_else(|| {
                // a point farther than a tip that no single tip gets closer to (it lies across the
                // directions this face can tip in): head for it as for a heading, sideways tips
                // included, and choose greedily again from the next face
                let Goal::Point { xy_m, .. } = self.goal else {
                    return None;
                };
                let d = [xy_m[0] - self.position[0], xy_m[1] - self.position[1]];
                let dist = norm([d[0], d[1], 0.0]);
                (dist > POINT_DETOUR_M).then_some(())?;
                let toward = Goal::Heading {
                    unit: [d[0] / dist, d[1] / dist],
                };
                // the line to follow runs from here (position 0 of this choice) to the point
                self.choose_for(toward, [0.0; 2], face, q)
            })
    }

    /// The cheapest tip from `face` towards `goal`, the robot at `p`.
    fn choose_for(&self, goal: Goal, p: [f64; 2], face: FaceId, q: [f64; 4]) -> Option<Candidate> {
        let f = usize::from(face) % FACE_COUNT;
        let (cands, best_progress) = self.candidates(face, q, goal);
        let mut best: Option<(f64, Candidate)> = None;
        for c in cands.iter().flatten() {
            let (a, o, w) = *c;
            let Some(mut cost) = Self::tip_cost(goal, p, w, best_progress) else {
                continue;
            };
            cost += 0.04 * f64::from(self.failures[f][a % ACTION_COUNT])
                + if o.ambiguous { 0.005 } else { 0.0 };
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
        let a = usize::from(plan.action) % ACTION_COUNT;
        let s = usize::from(plan.start) % FACE_COUNT;
        let rolled = self.rolled_displacement(plan.start, face, plan.q);
        match result {
            Confirmation::Confirmed => {
                self.stats.confirmed += 1;
                let d = rolled.unwrap_or(plan.world_disp);
                self.position[0] += d[0];
                self.position[1] += d[1];
                self.failures[s][a] = self.failures[s][a].saturating_sub(1);
            }
            Confirmation::Missed => {
                self.stats.missed += 1;
                self.failures[s][a] = self.failures[s][a].saturating_add(1);
            }
            Confirmation::Unexpected => {
                self.stats.unexpected += 1;
                self.failures[s][a] = self.failures[s][a].saturating_add(1);
                // odometry: the measured roll, else the prediction of an action that ends here
                let mut disp = rolled;
                for k in 0..ACTION_COUNT {
                    if disp.is_some() {
                        break;
                    }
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
            predicted_m: plan.world_disp,
            jammed: plan.jammed,
        });
        if plan.jammed && result == Confirmation::Missed {
            // the actuators cannot do it from here: do not try it again from this face (a jam
            // that still tipped the robot counts as the tip it was)
            self.failures[s][a] = MAX_FAILURES;
        }
    }

    /// The ground displacement of a roll from face `from` (orientation `q0`) to face `to` (the
    /// current orientation), measured with the IMU: rolling without slip, the nodes the two
    /// faces' rhombi share (the pivot: an edge or a vertex) stay where they were, so the centre
    /// of mass moved by `R1 (c - p) - R0 (c - p)` (rest-shape body coordinates).
    fn rolled_displacement(&self, from: FaceId, to: FaceId, q0: [f64; 4]) -> Option<[f64; 2]> {
        let q1 = self.q?;
        let faces = self.faces();
        let common = faces.region_bits(from) & faces.region_bits(to);
        let n = common.count_ones();
        if n == 0 || n > 2 {
            return None;
        }
        let x = self.table.rest_shape();
        let mut p = [0.0; 3];
        for (i, xi) in x.iter().enumerate() {
            if common & (1 << i) != 0 {
                for k in 0..3 {
                    p[k] += xi[k] / f64::from(n);
                }
            }
        }
        let c = crate::shape::centre_of_mass(x);
        let r = [c[0] - p[0], c[1] - p[1], c[2] - p[2]];
        let (a, b) = (rotate(q1, r), rotate(q0, r));
        Some([a[0] - b[0], a[1] - b[1]])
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

    /// Starts a STEP of the bars of `mask` from where they are to `to_m`, at the gait's peak
    /// rate (a full stroke takes `window_us`).
    fn move_bars(&mut self, mask: u8, to_m: f32, t: u64) -> Result<(), GaitFault> {
        let stroke = self.cfg.extended_m - self.cfg.retracted_m;
        for b in 0..BAR_COUNT {
            if mask & (1 << b) == 0 {
                continue;
            }
            let from = self.value(b, t)?;
            let frac = ((to_m - from).abs() / stroke).min(1.0);
            let d = (self.cfg.window_us as f64 * f64::from(frac)) as u64;
            self.segs[b] = Segment {
                from_m: from,
                to_m,
                since_us: t,
                duration_us: d,
            };
        }
        Ok(())
    }

    fn value(&self, b: usize, t: u64) -> Result<f32, GaitFault> {
        let s = self.segs[b % BAR_COUNT];
        if s.done(t) {
            return Ok(s.to_m);
        }
        let tau = t.saturating_sub(s.since_us) as f64;
        self.cfg
            .profile
            .eval(
                tau,
                0.0,
                f64::from(s.from_m),
                s.duration_us as f64,
                f64::from(s.to_m),
            )
            .map(|v| v as f32)
            .map_err(|_| GaitFault::Code(FAULT_PROFILE))
    }

    fn command(&self, t: u64) -> Result<[f32; BAR_COUNT], GaitFault> {
        let mut out = [0.0f32; BAR_COUNT];
        for (b, o) in out.iter_mut().enumerate() {
            *o = self.value(b, t)?;
        }
        Ok(out)
    }

    fn all_done(&self, t: u64) -> bool {
        self.segs.iter().all(|s| s.done(t))
    }

    /// Reads the face and chooses the next action: `Ok(true)` when it started extending,
    /// `Ok(false)` when the gait is finished.
    fn plan_next(&mut self, t: u64, face: FaceId, q: [f64; 4]) -> Result<bool, GaitFault> {
        self.confirm(t, face);
        let done_actions = self.cfg.max_actions != 0 && self.stats.actions >= self.cfg.max_actions;
        if done_actions || self.goal_reached() {
            return Ok(false);
        }
        let Some((a, o, w)) = self.choose(face, q) else {
            // a point that no tip gets closer to is as close as the robot can get
            return if matches!(self.goal, Goal::Point { .. }) {
                Ok(false)
            } else {
                Err(GaitFault::Code(FAULT_NO_ACTION))
            };
        };
        self.plan = Some(Plan {
            action: a as u8,
            start: face,
            expected: o.end_face,
            world_disp: w,
            q,
            started_us: t,
            tip_us: None,
            jammed: false,
        });
        self.stats.actions += 1;
        self.move_bars(ACTIONS[a % ACTION_COUNT], self.cfg.extended_m, t)?;
        self.phase = Phase::Extend;
        Ok(true)
    }

    /// The robot has left the start rhombus of the current plan (a tip), and is on a settled
    /// reading of its new face.
    fn tipped(&self) -> bool {
        match (self.plan, self.face) {
            (Some(p), Some(f)) => !self.same_rhombus(f, p.start),
            _ => false,
        }
    }

    fn tick(&mut self, input: &GaitInput<'_>) -> Result<Option<[f32; BAR_COUNT]>, GaitFault> {
        let t = input.gait_time_us;
        if let Some(mut p) = self.plan
            && p.tip_us.is_none()
            && self.tipped()
        {
            p.tip_us = Some(t);
            self.plan = Some(p);
        }
        match self.phase {
            Phase::Done => return Ok(None),
            Phase::Start => {
                // from the commanded lengths at the gait's own peak rate
                self.segs = input.last_command_m.map(Segment::hold);
                self.move_bars(0b11_1111, self.cfg.retracted_m, t)?;
                self.phase = Phase::Retract;
            }
            Phase::Retract => {
                // only onto the predicted rhombus: a rhombus-to-rhombus roll passes over a closed
                // face, which must not be mistaken for its end
                let on_expected = match (self.plan, self.face) {
                    (Some(p), Some(f)) => self.same_rhombus(f, p.expected),
                    _ => false,
                };
                let overlap = self.cfg.overlap
                    && on_expected
                    && t.saturating_sub(self.face_since_us) >= 2 * self.cfg.debounce_us
                    && self.rate_filt < f64::from(self.cfg.overlap_rate_rad_s);
                if overlap && let (Some(face), Some(q)) = (self.face, self.q) {
                    if !self.plan_next(t, face, q)? {
                        self.phase = Phase::Done;
                        return Ok(None);
                    }
                    self.stats.overlaps += 1;
                } else if self.all_done(t) {
                    self.phase = Phase::Settle { since_us: t };
                }
            }
            Phase::Settle { since_us } => {
                let waited = t.saturating_sub(since_us);
                let still = self.rate_filt < f64::from(self.cfg.rest_rate_rad_s)
                    && t.saturating_sub(self.face_since_us) >= self.cfg.debounce_us
                    && matches!((self.leader, self.face), (Some(l), Some(f)) if self.same_rhombus(l, f));
                let ready = waited >= self.cfg.settle_min_us
                    && (still || waited >= self.cfg.settle_timeout_us);
                if self.face.is_none()
                    && t.saturating_sub(self.last_face_us) > self.cfg.lost_timeout_us
                {
                    return Err(GaitFault::Code(FAULT_NO_FACE));
                }
                if t.saturating_sub(self.last_q_us) > self.cfg.lost_timeout_us {
                    return Err(GaitFault::Code(FAULT_NO_ORIENTATION));
                }
                if ready
                    && let (Some(face), Some(q)) = (self.face, self.q)
                    && !self.plan_next(t, face, q)?
                {
                    self.phase = Phase::Done;
                    return Ok(None);
                }
            }
            Phase::Extend => {
                let Some(plan) = self.plan else {
                    self.phase = Phase::Retract;
                    return self.command(t).map(Some);
                };
                let mask = ACTIONS[usize::from(plan.action) % ACTION_COUNT];
                let expected = self
                    .face
                    .is_some_and(|f| self.same_rhombus(f, plan.expected));
                let extended = (0..BAR_COUNT)
                    .filter(|b| mask & (1 << b) != 0)
                    .all(|b| self.segs[b].done(t));
                let jammed = input.fresh
                    && input.readings.actuators.iter().enumerate().any(|(b, a)| {
                        mask & (1 << b) != 0 && a.force_n.abs() > self.cfg.jam_force_n
                    });
                if self.cfg.early_retract && expected && !extended {
                    self.stats.early_retractions += 1;
                    self.move_bars(mask, self.cfg.retracted_m, t)?;
                    self.phase = Phase::Retract;
                } else if jammed && !extended {
                    self.plan = Some(Plan {
                        jammed: true,
                        ..plan
                    });
                    self.move_bars(mask, self.cfg.retracted_m, t)?;
                    self.phase = Phase::Retract;
                } else if extended {
                    // this tick commands the full extension exactly; retract from here on
                    let top = self.command(t)?;
                    self.move_bars(mask, self.cfg.retracted_m, t)?;
                    self.phase = Phase::Retract;
                    return Ok(Some(top));
                }
            }
        }
        self.command(t).map(Some)
    }
}

impl Gait for RollingGait<'_> {
    fn restart(&mut self) {
        self.phase = Phase::Start;
        self.votes = [0.0; FACE_COUNT];
        self.leader = None;
        self.leader_since_us = 0;
        self.face = None;
        self.face_since_us = 0;
        self.last_face_us = 0;
        self.last_q_us = 0;
        self.rate_filt = 0.0;
        self.plan = None;
        self.position = [0.0; 2];
        self.failures = [[0; ACTION_COUNT]; FACE_COUNT];
        self.stats = RollingStats::default();
        self.last_event = None;
        self.segs = [Segment::hold(self.cfg.retracted_m); BAR_COUNT];
    }

    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep {
        self.sense(input);
        let t = input.gait_time_us;
        match self.tick(input) {
            Ok(Some(target)) => GaitStep::Continue {
                target_length_m: target,
                window: self.stats.actions,
                time_in_window_us: self.plan.map_or(t, |p| t.saturating_sub(p.started_us)),
            },
            Ok(None) => GaitStep::Finished {
                target_length_m: self.retracted(),
            },
            Err(f) => GaitStep::Fault(f),
        }
    }

    fn length_range_m(&self) -> Option<(f32, f32)> {
        Some((self.cfg.retracted_m, self.cfg.extended_m))
    }

    fn peak_rate_m_per_s(&self) -> Option<f32> {
        let window_s = self.cfg.window_us as f32 * 1.0e-6;
        Some(
            self.cfg.profile.peak_slope_factor() * (self.cfg.extended_m - self.cfg.retracted_m)
                / window_s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{cross, dot};
    use crate::{Controller, ControllerConfig, OperatorCommand, State};
    use sixbar_hal::BankReadings;
    use sixbar_model::Robot;
    extern crate std;
    use std::sync::OnceLock;

    fn table() -> &'static TipTable {
        static T: OnceLock<TipTable> = OnceLock::new();
        T.get_or_init(|| TipTable::derive(&Robot::paper()).unwrap())
    }

    /// Readings of the robot resting on face `f` at rest: its three caps touch, the IMU
    /// orientation turns the face's normal straight down.
    fn resting_on(f: FaceId, time_us: u64) -> BankReadings {
        let fs = table().faces();
        let n = fs.normal(f);
        let down = [0.0, 0.0, -1.0];
        let c = cross(n, down);
        let w = 1.0 + dot(n, down);
        let s = libm::sqrt(w * w + dot(c, c));
        let mut r = BankReadings {
            time_us,
            ..Default::default()
        };
        r.imu.orientation_wxyz = [w / s, c[0] / s, c[1] / s, c[2] / s].map(|v| v as f32);
        r.ground_contact = fs.nodes(f).iter().fold(0, |b, &i| b | (1 << i));
        for a in &mut r.actuators {
            a.length_m = 0.18;
            a.status = sixbar_hal::Status(sixbar_hal::Status::HOMED);
        }
        r
    }

    fn input<'a>(
        t: u64,
        r: &'a BankReadings,
        last: &'a [f32; 6],
        cfg: &'a ControllerConfig,
    ) -> GaitInput<'a> {
        GaitInput {
            gait_time_us: t,
            readings: r,
            fresh: true,
            last_command_m: last,
            config: cfg,
        }
    }

    /// Runs the gait on readings from `face_at(t)` every ms until `until_us`; returns the
    /// commands.
    fn drive(
        g: &mut RollingGait<'_>,
        until_us: u64,
        face_at: impl Fn(u64) -> FaceId,
    ) -> std::vec::Vec<(u64, GaitStep)> {
        let cfg = ControllerConfig::default();
        let mut last = [0.18f32; 6];
        let mut out = std::vec::Vec::new();
        let mut t = 0;
        while t <= until_us {
            let r = resting_on(face_at(t), t);
            let s = g.update(&input(t, &r, &last, &cfg));
            if let GaitStep::Continue {
                target_length_m, ..
            }
            | GaitStep::Finished { target_length_m } = s
            {
                last = target_length_m;
            }
            out.push((t, s));
            if !matches!(s, GaitStep::Continue { .. }) {
                break;
            }
            t += 1000;
        }
        out
    }

    fn default_face() -> FaceId {
        table().faces().find([4, 10, 11]).unwrap()
    }

    #[test]
    fn first_plan_is_a_forward_tip_along_the_heading() {
        let fs = table().faces();
        for deg in [0.0, 45.0, 90.0, 180.0, 270.0] {
            let goal = Goal::heading_deg(deg).unwrap();
            let Goal::Heading { unit } = goal else {
                unreachable!()
            };
            let mut g = RollingGait::new(table(), RollingConfig::default(), goal).unwrap();
            g.restart();
            let f = default_face();
            let steps = drive(&mut g, 1_500_000, |_| f);
            // after the settle time it extends some bars, the others stay retracted
            let (_, last) = steps.last().unwrap();
            let GaitStep::Continue {
                target_length_m,
                window,
                ..
            } = *last
            else {
                panic!("{last:?}")
            };
            assert_eq!(window, 1);
            let bars = g.active_bars();
            assert_ne!(bars, 0);
            for (b, &l) in target_length_m.iter().enumerate() {
                if bars & (1 << b) != 0 {
                    assert!(l > 0.18 && l < 0.26, "{l}");
                } else {
                    assert_eq!(l, 0.18);
                }
            }
            // the predicted displacement goes forward (this face rolls only across the bar L6,
            // along world y here: for 0 and 180 degrees the tip is sideways, nothing is forward)
            let plan = g.plan.unwrap();
            let progress = unit[0] * plan.world_disp[0] + unit[1] * plan.world_disp[1];
            if deg == 45.0 || deg == 90.0 || deg == 270.0 {
                assert!(progress > 0.08, "{deg}: {plan:?}");
            }
            assert!(!fs.same_rhombus(plan.expected, f));
        }
    }

    #[test]
    fn a_tip_that_goes_back_pays_for_the_distance_twice() {
        // heading +x, the robot 0.1 m to the left of the line: tip A goes 2 cm back and ends on
        // the line, tip B goes 0.1 m forward and ends 7 cm off it
        let g = RollingGait::new(
            table(),
            RollingConfig::default(),
            Goal::heading_deg(0.0).unwrap(),
        )
        .unwrap();
        let p = [0.0, 0.1];
        let (a, b) = ([-0.02, -0.1], [0.1, -0.03]);
        let best = 0.1;
        let cost_a = RollingGait::tip_cost(g.goal(), p, a, best).unwrap();
        let cost_b = RollingGait::tip_cost(g.goal(), p, b, best).unwrap();
        // A: on the line, 0.12 m of progress given up (half counts), 0.02 m back (counts again)
        assert!((cost_a - (0.0 + 0.06 + 0.02)).abs() < 1e-12, "{cost_a}");
        assert!((cost_b - 0.07).abs() < 1e-12, "{cost_b}");
        // without the backward term A (0.06) would win over B (0.07)
        assert!(cost_b < cost_a);
        // a tip mostly backwards is not feasible: it costs more than any feasible one
        let c = RollingGait::tip_cost(g.goal(), p, [-0.1, -0.02], best).unwrap();
        assert!(c > 10.0, "{c}");
    }

    #[test]
    fn a_missed_tip_is_detected_penalised_and_replanned() {
        let goal = Goal::heading_deg(90.0).unwrap();
        let cfg = RollingConfig {
            window_us: 2_400_000,
            ..Default::default()
        };
        let mut g = RollingGait::new(table(), cfg, goal).unwrap();
        let f = default_face();
        // the robot never tips
        drive(&mut g, 30_000_000, |_| f);
        let st = g.stats();
        assert!(st.actions >= 4, "{st:?}");
        assert_eq!(st.confirmed, 0);
        assert!(st.missed >= 3);
        let e = g.last_event().unwrap();
        assert_eq!(e.result, Confirmation::Missed);
        assert_eq!(e.sensed, f);
        // the position estimate did not move, and the same action is not tried a third time
        assert_eq!(g.position_estimate_m(), [0.0, 0.0]);
        let fi = usize::from(f);
        assert!(g.failures[fi].iter().all(|&n| n <= MAX_FAILURES));
        assert!(g.failures[fi].iter().filter(|&&n| n > 0).count() >= 2);
    }

    #[test]
    fn a_jammed_extension_is_abandoned_and_not_tried_again() {
        let cfg = RollingConfig {
            window_us: 2_400_000,
            ..Default::default()
        };
        let mut g = RollingGait::new(table(), cfg, Goal::heading_deg(45.0).unwrap()).unwrap();
        let f = default_face();
        let ccfg = ControllerConfig::default();
        let mut last = [0.18f32; 6];
        let mut longest = 0.18f32;
        let mut events = std::vec::Vec::new();
        let mut t = 0;
        // the robot never tips, and a bar pushed past 0.21 m meets 350 N (a jam)
        while t <= 20_000_000 {
            let mut r = resting_on(f, t);
            for (a, &l) in r.actuators.iter_mut().zip(&last) {
                a.length_m = l;
                a.force_n = if l > 0.21 { 350.0 } else { 20.0 };
            }
            if let GaitStep::Continue {
                target_length_m, ..
            } = g.update(&input(t, &r, &last, &ccfg))
            {
                last = target_length_m;
                longest = last.iter().fold(longest, |m, &l| m.max(l));
            }
            if let Some(e) = g.last_event()
                && events.last() != Some(&e)
            {
                events.push(e);
            }
            t += 1000;
        }
        assert!(events.len() >= 2, "{events:?}");
        let first = events[0];
        assert!(
            first.jammed && first.result == Confirmation::Missed,
            "{first:?}"
        );
        // it backed off within a tick of the jam force, far from the full 0.26 m
        assert!(longest < 0.22, "extended to {longest} m");
        // never the same action from this face again
        let a = ACTIONS.iter().position(|&m| m == first.bars).unwrap();
        assert_eq!(g.failures[usize::from(f)][a], MAX_FAILURES);
        assert!(
            events[1..].iter().all(|e| e.bars != first.bars),
            "{events:?}"
        );
        // a jam force that is not a number of newtons is refused
        let bad = RollingConfig {
            jam_force_n: f32::NAN,
            ..Default::default()
        };
        assert_eq!(
            RollingGait::new(table(), bad, Goal::heading_deg(0.0).unwrap()).err(),
            Some(RollingError::BadJamForce)
        );
    }

    #[test]
    fn an_unexpected_face_is_reported_and_the_next_plan_starts_there() {
        let goal = Goal::heading_deg(90.0).unwrap();
        let cfg = RollingConfig {
            window_us: 2_400_000,
            max_actions: 2,
            ..Default::default()
        };
        let mut g = RollingGait::new(table(), cfg, goal).unwrap();
        let f = default_face();
        // plan once to learn the expected face, then land on a face of another rhombus instead
        drive(&mut g, 400_000, |_| f);
        let expected = g.plan.unwrap().expected;
        let fs = table().faces();
        let other = (0..FACE_COUNT as FaceId)
            .find(|&k| {
                fs.bar(k).is_some() && !fs.same_rhombus(k, expected) && !fs.same_rhombus(k, f)
            })
            .unwrap();
        let mut g = RollingGait::new(table(), cfg, goal).unwrap();
        let steps = drive(
            &mut g,
            20_000_000,
            |t| if t < 2_000_000 { f } else { other },
        );
        let st = g.stats();
        assert_eq!(st.unexpected, 1, "{st:?}");
        let e = g.last_event().unwrap();
        assert!(matches!(
            e.result,
            Confirmation::Unexpected | Confirmation::Missed
        ));
        // the second action was planned from the sensed face
        assert!(
            steps
                .iter()
                .any(|(_, s)| matches!(s, GaitStep::Continue { window: 2, .. }))
        );
        assert!(matches!(steps.last().unwrap().1, GaitStep::Finished { .. }));
    }

    #[test]
    fn commands_follow_step_within_the_stroke_and_the_rate() {
        let cfg = RollingConfig {
            window_us: 2_400_000,
            ..Default::default()
        };
        let mut g = RollingGait::new(table(), cfg, Goal::heading_deg(45.0).unwrap()).unwrap();
        let peak = g.peak_rate_m_per_s().unwrap();
        assert!((peak - 0.05).abs() < 1e-6, "1.5 x 80 mm / 2.4 s");
        assert_eq!(g.length_range_m(), Some((0.18, 0.26)));
        let f = default_face();
        let steps = drive(&mut g, 12_000_000, |_| f);
        let mut prev = [0.18f32; 6];
        let mut reached_top = false;
        for (_, s) in &steps {
            let GaitStep::Continue {
                target_length_m, ..
            } = s
            else {
                continue;
            };
            for (b, &l) in target_length_m.iter().enumerate() {
                assert!((0.18..=0.26).contains(&l), "{l}");
                assert!(
                    (l - prev[b]).abs() <= peak * 1e-3 * 1.001 + 1e-7,
                    "{} -> {l}",
                    prev[b]
                );
                reached_top |= l == 0.26;
            }
            prev = *target_length_m;
        }
        assert!(
            reached_top,
            "a full extension reaches exactly the extended length"
        );
    }

    #[test]
    fn a_point_goal_finishes_and_no_face_faults() {
        // already there: finishes at the first plan
        let mut g = RollingGait::new(
            table(),
            RollingConfig::default(),
            Goal::point(0.01, 0.0, 0.05).unwrap(),
        )
        .unwrap();
        let f = default_face();
        let steps = drive(&mut g, 2_000_000, |_| f);
        assert!(
            matches!(steps.last().unwrap().1, GaitStep::Finished { target_length_m } if target_length_m == [0.18; 6])
        );
        // no IMU and no contacts: a fault after the timeout, not a guess
        let mut g = RollingGait::new(
            table(),
            RollingConfig::default(),
            Goal::heading_deg(0.0).unwrap(),
        )
        .unwrap();
        let cfg = ControllerConfig::default();
        let last = [0.18f32; 6];
        let mut r = BankReadings::default();
        r.imu.orientation_wxyz = [f32::NAN; 4];
        let mut res = None;
        for k in 0..7000u64 {
            r.time_us = k * 1000;
            let s = g.update(&input(r.time_us, &r, &last, &cfg));
            if let GaitStep::Fault(e) = s {
                res = Some((k, e));
                break;
            }
        }
        let (k, e) = res.unwrap();
        assert_eq!(e, GaitFault::Code(FAULT_NO_FACE));
        assert!((5000..5100).contains(&k));
        // contacts name a face but the IMU gives no unit quaternion (zero, finite, so the
        // controller takes it): a fault after the timeout, not a stall that plans nothing
        for bad in [[0.0; 4], [f32::NAN; 4], [1e-7, 0.0, 0.0, 0.0]] {
            let mut g = RollingGait::new(
                table(),
                RollingConfig::default(),
                Goal::heading_deg(0.0).unwrap(),
            )
            .unwrap();
            let mut res = None;
            for k in 0..7000u64 {
                let mut r = resting_on(default_face(), k * 1000);
                r.imu.orientation_wxyz = bad;
                if let GaitStep::Fault(e) = g.update(&input(r.time_us, &r, &last, &cfg)) {
                    res = Some((k, e));
                    break;
                }
            }
            let (k, e) = res.unwrap();
            assert_eq!(e, GaitFault::Code(FAULT_NO_ORIENTATION), "{bad:?}");
            assert!((5000..5100).contains(&k), "{bad:?}: {k}");
            assert_eq!(g.stats().actions, 0);
        }
        // bad configurations are refused
        let bad = RollingConfig {
            retracted_m: 0.3,
            ..Default::default()
        };
        assert_eq!(
            RollingGait::new(table(), bad, Goal::heading_deg(0.0).unwrap()).err(),
            Some(RollingError::BadLengths)
        );
        let bad = RollingConfig {
            window_us: 0,
            ..Default::default()
        };
        assert_eq!(
            RollingGait::new(table(), bad, Goal::heading_deg(0.0).unwrap()).err(),
            Some(RollingError::ZeroWindow)
        );
        // a table derived for other lengths (the paper's table is for 0.18-0.26 m)
        for (retracted_m, extended_m) in [(0.18, 0.24), (0.19, 0.26)] {
            let other = RollingConfig {
                retracted_m,
                extended_m,
                ..Default::default()
            };
            assert_eq!(
                RollingGait::new(table(), other, Goal::heading_deg(0.0).unwrap()).err(),
                Some(RollingError::LengthsDifferFromTable)
            );
        }
        assert_eq!(Goal::heading_deg(f64::NAN), None);
        assert_eq!(Goal::point(0.0, 0.0, 0.0), None);
        // a goal so far that the squared distances would overflow is refused, not mis-steered
        assert_eq!(Goal::point(-1e155, 1e155, 0.1), None);
        assert_eq!(Goal::point(1e6 + 1.0, 0.0, 0.1), None);
        assert_eq!(Goal::point(0.0, f64::NAN, 0.1), None);
        assert_eq!(Goal::point(1.0, 1.0, f64::INFINITY), None);
        assert!(Goal::point(-1e6, 1e6, 0.1).is_some());
    }

    #[test]
    fn runs_inside_the_controller() {
        let g = RollingGait::new(
            table(),
            RollingConfig {
                max_actions: 1,
                ..Default::default()
            },
            Goal::heading_deg(90.0).unwrap(),
        )
        .unwrap();
        let mut c = Controller::new(ControllerConfig::default(), g).unwrap();
        c.handle(0, OperatorCommand::Start).unwrap();
        let f = default_face();
        let mut seen_running = false;
        let mut t = 0;
        // the robot never tips: one action, missed, then the gait finishes and the bars retract
        let mut l = [0.18f32; 6];
        while t < 20_000_000 {
            // an ideal actuator: the measured length is the previous command
            let mut r = resting_on(f, t);
            for (a, &x) in r.actuators.iter_mut().zip(l.iter()) {
                a.length_m = x;
            }
            l = c.tick(t, Ok(&r)).command.target_length_m;
            let st = c.state();
            seen_running |= matches!(st, State::Running { .. });
            if matches!(st, State::Ready) {
                break;
            }
            assert!(!matches!(st, State::Fault(_)), "{st:?}");
            t += 1000;
        }
        assert!(seen_running);
        assert_eq!(c.state(), State::Ready);
        assert_eq!(c.gait().stats().missed, 1);
    }

    #[test]
    fn overlap_starts_the_next_action_while_the_last_bars_retract() {
        let goal = Goal::heading_deg(90.0).unwrap();
        let cfg = RollingConfig {
            window_us: 2_400_000,
            overlap: true,
            max_actions: 2,
            ..Default::default()
        };
        let mut g = RollingGait::new(table(), cfg, goal).unwrap();
        let f = default_face();
        drive(&mut g, 400_000, |_| f);
        let first = g.plan.unwrap();
        let first_bars = ACTIONS[usize::from(first.action)];
        // the robot lands on the predicted face 2 s into the first action
        let mut g = RollingGait::new(table(), cfg, goal).unwrap();
        let steps = drive(&mut g, 8_000_000, |t| {
            if t < first.started_us + 2_000_000 {
                f
            } else {
                first.expected
            }
        });
        assert_eq!(g.stats().overlaps, 1, "{:?}", g.stats());
        assert_eq!(g.stats().confirmed, 1);
        // some tick of the second action extends a bar while a bar of the first still retracts
        let mut prev = [0.18f32; 6];
        let mut overlapped = false;
        for (_, s) in &steps {
            if let GaitStep::Continue {
                target_length_m: l,
                window,
                ..
            } = s
            {
                if *window == 2 {
                    let rising = (0..6).any(|b| l[b] > prev[b]);
                    let falling = (0..6).any(|b| first_bars & (1 << b) != 0 && l[b] < prev[b]);
                    overlapped |= rising && falling;
                }
                prev = *l;
            }
        }
        assert!(overlapped);
    }

    #[test]
    fn controller_refuses_a_rolling_gait_faster_than_its_rate_limit() {
        let g = RollingGait::new(
            table(),
            RollingConfig {
                window_us: 2_000_000,
                ..Default::default()
            },
            Goal::heading_deg(0.0).unwrap(),
        )
        .unwrap();
        assert!(Controller::new(ControllerConfig::default(), g).is_err());
    }
}
