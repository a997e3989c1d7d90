//! The gait controller of the six-bar tensegrity robot: `no_std`, no allocator, no panics.
//!
//! * [`step`] / [`step5`]: ADAMS `STEP` (eq. 24 of the paper) and `STEP5`; [`Profile`].
//! * [`Schedule`]: a timetable of `+ - 0` windows such as Table 4 ([`Schedule::paper_table4`],
//!   [`Schedule::parse`] for the paper's text form), validated on construction.
//! * [`Gait`]: what picks the bar lengths each tick, from the gait clock or from sensor
//!   readings; [`TimetableGait`] plays a schedule with a profile.
//! * [`Controller`]: the state machine (Idle, Homing, Ready, Running, Paused, Stopping, Fault)
//!   around a gait, with a pure [`tick`](Controller::tick)`(now, readings) -> `[`TickOutput`]
//!   that keeps every command inside the stroke and the rate limit; [`drive`] for the
//!   imperative shell; [`run_on_mock`] the reference run on the mock bank, [`run_on_bank`] the
//!   same loop on any bank.
//! * [`digest_commands`] / [`Fnv1a`]: digests of commanded `f32` bit patterns, to compare runs
//!   on the host and on the Cortex-M4F.
//!
//! Determinism: times are integer microseconds; lengths are computed with IEEE-754 `+ - * /`
//! and comparisons only (no `mul_add`, no libm, no fast-math), in `f64` for the profiles and
//! `f32` for the limits, with one rounding `f64 -> f32` per value. These operations are
//! correctly rounded on x86_64 (SSE2) and on thumbv7em (FPv4-SP for `f32`, compiler-builtins
//! for `f64`), so both produce the same bits. See `docs/control.md`.
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(test)]
extern crate std;

mod config;
mod controller;
pub mod digest;
pub mod faces;
pub mod gait;
pub mod geom;
pub mod profile;
pub mod rolling;
pub mod run;
pub mod schedule;
pub mod shape;
mod state;
pub mod tipmodel;

#[cfg(test)]
mod controller_tests;

pub use config::{ConfigError, ControllerConfig};
pub use controller::{
    Controller, READING_CLOCK_LEAD_US, READING_STROKE_MARGIN_M, TickOutput, drive,
};
pub use digest::{CommandDigest, Fnv1a, digest_commands};
pub use gait::{Gait, GaitFault, GaitInput, GaitStep, Repeat, TimetableGait};
pub use profile::{Profile, StepError, UnknownProfile, step, step5};
pub use rolling::{
    Confirmation, Goal, RollEvent, RollingConfig, RollingError, RollingGait, RollingStats,
};
pub use run::{RunError, RunReport, run_on_bank, run_on_mock};
pub use schedule::{
    Action, MAX_WINDOWS, PAPER_TABLE4_TEXT, ParseError, ParseErrorKind, Schedule, ScheduleError,
    ScheduleParams, Window,
};
pub use state::{
    Channel, FaultReason, OperatorCommand, Refusal, RefusalReason, State, StateKind, UnknownCommand,
};
#[cfg(feature = "postcard")]
pub use tipmodel::DecodeError;
pub use tipmodel::{ModelError, Outcome, Strings, TableError, TipTable};
