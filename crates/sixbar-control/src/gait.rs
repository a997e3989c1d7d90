//! What the controller runs while it is `Running`: a [`Gait`] picks the bar lengths of every
//! tick, from the gait clock (a timetable such as Table 4, [`TimetableGait`]) or from the
//! sensor readings (ground contacts, IMU) for a closed-loop gait.

use crate::ControllerConfig;
use crate::profile::Profile;
use crate::schedule::{Action, Schedule, ScheduleError};
use core::num::NonZeroU32;
use sixbar_hal::{BAR_COUNT, BankReadings};

/// What a gait sees in one tick.
#[derive(Clone, Copy, Debug)]
pub struct GaitInput<'a> {
    /// Time spent `Running` since the gait started (microseconds; pauses do not count).
    pub gait_time_us: u64,
    /// The latest valid readings (from this tick when `fresh`, else from an earlier one).
    pub readings: &'a BankReadings,
    /// Whether `readings` arrived in this tick.
    pub fresh: bool,
    /// The lengths commanded in the previous tick (metres).
    pub last_command_m: &'a [f32; BAR_COUNT],
    /// The controller's limits (stroke, rate).
    pub config: &'a ControllerConfig,
}

/// A gait's decision for one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GaitStep {
    /// Command these lengths; the gait is in step (window) `window`, `time_in_window_us` into it.
    Continue {
        /// Target bar lengths (metres); the controller clamps them to the stroke and rate limit.
        target_length_m: [f32; BAR_COUNT],
        /// Index of the current window or action, counting from 0 over the whole run.
        window: u32,
        /// Time since that window or action began (microseconds).
        time_in_window_us: u64,
    },
    /// The gait is complete; command these final lengths, then the controller stops (retracts).
    Finished {
        /// Final bar lengths (metres).
        target_length_m: [f32; BAR_COUNT],
    },
    /// The gait cannot go on; the controller faults and holds.
    Fault(GaitFault),
}

/// Why a gait gave up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum GaitFault {
    /// The gait produced a NaN or infinite target for a bar (0-based).
    NonFiniteTarget {
        /// Bar index (0-based).
        bar: u8,
    },
    /// A gait-specific reason, documented by that gait.
    Code(u16),
}

impl core::fmt::Display for GaitFault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Self::NonFiniteTarget { bar } => {
                write!(f, "gait produced a non-finite target for L{}", bar + 1)
            }
            Self::Code(c) => write!(f, "gait fault code {c}"),
        }
    }
}

/// A gait: called once per tick while the controller is `Running`.
///
/// Implementations must be deterministic (the same inputs in the same order give the same
/// outputs), must not allocate and must not panic. Closed-loop gaits keep their own state
/// (e.g. the face the robot rests on, a pending tip-over) and read `input.readings`.
pub trait Gait {
    /// Starts over from the beginning; called when `Running` is entered by Start (not by
    /// Resume), before the first [`update`](Gait::update) with `gait_time_us == 0`.
    fn restart(&mut self);

    /// The targets of this tick.
    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep;

    /// The shortest and longest length the gait will ever command (metres), if known in
    /// advance; [`Controller::new`](crate::Controller::new) refuses a gait outside the stroke.
    fn length_range_m(&self) -> Option<(f32, f32)> {
        None
    }

    /// The highest bar speed the gait asks for (m/s), if known in advance;
    /// [`Controller::new`](crate::Controller::new) refuses a gait faster than the rate limit
    /// (which would otherwise silently distort it).
    fn peak_rate_m_per_s(&self) -> Option<f32> {
        None
    }
}

impl<G: Gait + ?Sized> Gait for &mut G {
    fn restart(&mut self) {
        G::restart(self)
    }
    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep {
        G::update(self, input)
    }
    fn length_range_m(&self) -> Option<(f32, f32)> {
        G::length_range_m(self)
    }
    fn peak_rate_m_per_s(&self) -> Option<f32> {
        G::peak_rate_m_per_s(self)
    }
}

/// How often a timetable runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Repeat {
    /// This many passes, then the gait finishes.
    Cycles(NonZeroU32),
    /// Until stopped.
    Forever,
}

impl Repeat {
    /// One pass.
    pub const ONCE: Self = Self::Cycles(NonZeroU32::MIN);
}

/// An open-loop gait: a [`Schedule`] played with a [`Profile`].
///
/// At gait time `t` in window `k` (`t = k T + τ`), bar `i` is at
/// `STEP(τ, 0, L_from, T, L_to)` (eq. 24, or STEP5) where `L_from`/`L_to` are the retracted
/// and extended lengths for `+` (reversed for `-`), and at its resting length for `0`. The
/// profile is evaluated in `f64` on integer microseconds and rounded once to `f32`: the
/// command is the `f32` nearest to the `f64` value of eq. (24).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimetableGait {
    schedule: Schedule,
    profile: Profile,
    repeat: Repeat,
}

impl TimetableGait {
    /// One pass through `schedule`.
    pub fn new(schedule: Schedule, profile: Profile) -> Self {
        Self {
            schedule,
            profile,
            repeat: Repeat::ONCE,
        }
    }

    /// Table 4 of the paper with the cubic STEP, one 60 s pass.
    pub fn paper() -> Self {
        Self::new(Schedule::paper_table4(), Profile::Step)
    }

    /// Repeats the schedule; more than one pass needs a schedule that ends retracted.
    pub fn repeating(
        schedule: Schedule,
        profile: Profile,
        repeat: Repeat,
    ) -> Result<Self, ScheduleError> {
        if repeat != Repeat::ONCE && !schedule.is_closed() {
            return Err(ScheduleError::NotClosed {
                extended_at_end: schedule.extended_before(schedule.len()),
            });
        }
        Ok(Self {
            schedule,
            profile,
            repeat,
        })
    }

    /// The schedule played.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The interpolation profile.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    /// How often the schedule runs.
    pub fn repeat(&self) -> Repeat {
        self.repeat
    }

    /// Total duration (microseconds); `None` when repeating forever.
    pub fn duration_us(&self) -> Option<u64> {
        match self.repeat {
            Repeat::Cycles(n) => Some(
                self.schedule
                    .duration_us()
                    .saturating_mul(u64::from(n.get())),
            ),
            Repeat::Forever => None,
        }
    }

    /// The gait's targets at gait time `t_us` (a pure function of time).
    pub fn at(&self, t_us: u64) -> GaitStep {
        let n = self.schedule.len() as u64;
        let w_us = self.schedule.params().window_us;
        if self.duration_us().is_some_and(|d| t_us >= d) {
            let end = self.schedule.len();
            return GaitStep::Finished {
                target_length_m: core::array::from_fn(|bar| {
                    self.schedule.resting_length_m(end, bar)
                }),
            };
        }
        // window_us > 0 and len > 0 are guaranteed by Schedule.
        let global = t_us / w_us.max(1);
        let tau = t_us % w_us.max(1);
        let k = (global % n.max(1)) as usize;
        let Some(actions) = self.schedule.windows().get(k) else {
            return GaitStep::Fault(GaitFault::Code(0));
        };
        let p = self.schedule.params();
        let (lo, hi) = (
            f64::from(p.retracted_length_m),
            f64::from(p.extended_length_m),
        );
        let mut target = [0.0f32; BAR_COUNT];
        for (bar, (a, out)) in actions.iter().zip(target.iter_mut()).enumerate() {
            let (h0, h1) = match a {
                Action::Hold => {
                    *out = self.schedule.resting_length_m(k, bar);
                    continue;
                }
                Action::Extend => (lo, hi),
                Action::Retract => (hi, lo),
            };
            match self.profile.eval(tau as f64, 0.0, h0, w_us as f64, h1) {
                Ok(v) => *out = v as f32,
                Err(_) => return GaitStep::Fault(GaitFault::NonFiniteTarget { bar: bar as u8 }),
            }
        }
        GaitStep::Continue {
            target_length_m: target,
            window: u32::try_from(global).unwrap_or(u32::MAX),
            time_in_window_us: tau,
        }
    }
}

impl Gait for TimetableGait {
    fn restart(&mut self) {}

    fn update(&mut self, input: &GaitInput<'_>) -> GaitStep {
        self.at(input.gait_time_us)
    }

    fn length_range_m(&self) -> Option<(f32, f32)> {
        let p = self.schedule.params();
        Some((p.retracted_length_m, p.extended_length_m))
    }

    fn peak_rate_m_per_s(&self) -> Option<f32> {
        let p = self.schedule.params();
        let moves = self.schedule.event_count() > 0;
        let window_s = p.window_us as f32 * 1.0e-6;
        Some(if moves {
            self.profile.peak_slope_factor() * p.stroke_m() / window_s
        } else {
            0.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schedule::ScheduleParams;
    use crate::step;

    fn lengths(g: &TimetableGait, t_us: u64) -> [f32; BAR_COUNT] {
        match g.at(t_us) {
            GaitStep::Continue {
                target_length_m, ..
            }
            | GaitStep::Finished { target_length_m } => target_length_m,
            GaitStep::Fault(f) => panic!("{f}"),
        }
    }

    #[test]
    fn table4_follows_eq_24() {
        let g = TimetableGait::paper();
        assert_eq!(lengths(&g, 0), [0.18; BAR_COUNT]);
        // mid-window 1: L1 and L6 half way (STEP(2.5, 0, .18, 5, .26) = 0.22)
        let mid = lengths(&g, 2_500_000);
        assert_eq!(
            mid[0],
            step(2.5e6, 0.0, 0.18f32.into(), 5e6, 0.26f32.into()).unwrap() as f32
        );
        assert!((mid[0] - 0.22).abs() < 1e-7);
        assert_eq!((mid[5], mid[1]), (mid[0], 0.18));
        // end of window 1 / start of window 2: fully extended, exactly the f32 0.26
        assert_eq!(lengths(&g, 5_000_000)[0], 0.26);
        assert_eq!(
            lengths(&g, 4_999_999)[0],
            step(4_999_999.0, 0.0, 0.18f32.into(), 5e6, 0.26f32.into()).unwrap() as f32
        );
        // window 2 retracts L1: 1 s into it
        assert_eq!(
            lengths(&g, 6_000_000)[0],
            step(1e6, 0.0, 0.26f32.into(), 5e6, 0.18f32.into()).unwrap() as f32
        );
        // window 12 (55-60 s) retracts L4 and L5
        let w12 = lengths(&g, 57_500_000);
        assert_eq!(w12[3], w12[4]);
        assert!((w12[3] - 0.22).abs() < 1e-7);
        assert_eq!(
            g.at(57_500_000),
            GaitStep::Continue {
                target_length_m: w12,
                window: 11,
                time_in_window_us: 2_500_000
            }
        );
        assert_eq!(
            g.at(60_000_000),
            GaitStep::Finished {
                target_length_m: [0.18; BAR_COUNT]
            }
        );
        assert_eq!(
            g.at(u64::MAX),
            GaitStep::Finished {
                target_length_m: [0.18; BAR_COUNT]
            }
        );
    }

    #[test]
    fn step5_profile_and_peak_rates() {
        let g = TimetableGait::new(Schedule::paper_table4(), Profile::Step5);
        let l = lengths(&g, 1_000_000)[0];
        assert_eq!(
            l,
            crate::step5(1e6, 0.0, 0.18f32.into(), 5e6, 0.26f32.into()).unwrap() as f32
        );
        let r = TimetableGait::paper().peak_rate_m_per_s().unwrap();
        assert!(
            (r - 0.024).abs() < 1e-6,
            "1.5 x 0.08 m / 5 s = 24 mm/s, got {r}"
        );
        assert!((g.peak_rate_m_per_s().unwrap() - 0.03).abs() < 1e-6);
        assert_eq!(g.length_range_m(), Some((0.18, 0.26)));
    }

    #[test]
    fn repeating() {
        let s = Schedule::paper_table4();
        let g = TimetableGait::repeating(
            s,
            Profile::Step,
            Repeat::Cycles(NonZeroU32::new(2).unwrap()),
        )
        .unwrap();
        assert_eq!(g.duration_us(), Some(120_000_000));
        assert_eq!(lengths(&g, 62_500_000), lengths(&g, 2_500_000));
        assert!(matches!(
            g.at(62_500_000),
            GaitStep::Continue { window: 12, .. }
        ));
        assert!(matches!(g.at(120_000_000), GaitStep::Finished { .. }));
        let f = TimetableGait::repeating(s, Profile::Step, Repeat::Forever).unwrap();
        assert_eq!(f.duration_us(), None);
        assert_eq!(
            lengths(&f, 3_600_000_000 + 2_500_000),
            lengths(&g, 2_500_000)
        );

        let open =
            Schedule::new(ScheduleParams::default(), &[[Action::Extend; BAR_COUNT]]).unwrap();
        assert_eq!(
            TimetableGait::repeating(open, Profile::Step, Repeat::Forever),
            Err(ScheduleError::NotClosed {
                extended_at_end: 0b11_1111
            })
        );
        let once = TimetableGait::repeating(open, Profile::Step, Repeat::ONCE).unwrap();
        assert_eq!(
            once.at(5_000_000),
            GaitStep::Finished {
                target_length_m: [0.26; BAR_COUNT]
            }
        );
    }
}
