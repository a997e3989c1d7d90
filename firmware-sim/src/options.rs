//! The gait options of `sixbar simulate`, `sixbar demo`, `sixbar gait` and the firmware, and
//! their validation, in one place.
//!
//! * [`GaitArgs`]: `--gait FILE|rolling`, `--profile`, `--window`, `--max-rate` (all gaits;
//!   `sixbar gait` takes only these).
//! * [`RollingArgs`]: `--heading`, `--goto`, `--goto-tolerance`, `--full-stroke`, `--overlap`
//!   (the closed-loop rolling gait, `docs/gaits.md`; `--heading` is also the reference line of
//!   the metrics for any gait).
//! * [`GaitOptions`]: both, as the run commands take them; [`GaitOptions::build`] validates
//!   them into a [`GaitSetup`] and [`GaitOptions::to_args`] passes them on to a child process
//!   (`sixbar demo` -> `sixbar firmware`), so that both sides build the same gait.
//!
//! Also the robot loader ([`load_robot`]), the plant model of a run ([`PlantModelArgs`]) and the
//! controller limits of a gait ([`controller_config`]) that every run command shares.

use anyhow::{Context, bail};
use sixbar_control::{
    Controller, ControllerConfig, Gait, Goal, Profile, RollingConfig, RollingGait, Schedule,
    ScheduleParams, TimetableGait, TipTable,
};
use sixbar_model::{Robot, RobotParams};
use sixbar_plant::{FrictionParams, PlantConfig, PreloadPose, StringLaw};
pub use sixbar_record::capture::TableInputs;
use std::path::{Path, PathBuf};

/// The `--gait` value that selects the closed-loop rolling gait.
pub const ROLLING: &str = "rolling";

/// The gait of a run: which one, and the STEP windows and rate limit of its commands.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct GaitArgs {
    /// Gait table in the paper's `+ - 0` form (rows `L1 + - 0 ...`), or `rolling` for the
    /// closed-loop rolling gait (`docs/gaits.md`); default: Table 4.
    #[arg(long, value_name = "FILE")]
    pub gait: Option<PathBuf>,
    /// Interpolation of a bar's change of length: `step` (eq. 24) or `step5`.
    #[arg(long, default_value = "step", value_parser = parse_profile)]
    pub profile: Profile,
    /// STEP window (seconds): of every window of a gait table, or of one extension of the
    /// rolling gait. 5 is the paper's 80 mm in 5 s (peak 24 mm/s); 2.4 the fastest the
    /// 50 mm/s actuators and rate limit allow.
    #[arg(long, default_value_t = 5.0, value_name = "SECONDS")]
    pub window: f64,
    /// Rate limit of the commands (m/s); default: the controller's 0.05.
    #[arg(long, value_name = "M_PER_S", value_parser = parse_rate)]
    pub max_rate: Option<f32>,
}

impl Default for GaitArgs {
    /// The command-line defaults: Table 4, STEP, 5 s windows, the default rate limit.
    fn default() -> Self {
        Self {
            gait: None,
            profile: Profile::Step,
            window: 5.0,
            max_rate: None,
        }
    }
}

/// Options of the closed-loop rolling gait (`--gait rolling`, `docs/gaits.md`).
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct RollingArgs {
    /// Commanded heading (degrees from world +x towards +y) of `--gait rolling` (default 45);
    /// with any gait also the reference line of "along heading" and the lateral drift.
    #[arg(
        long,
        value_name = "DEG",
        allow_hyphen_values = true,
        conflicts_with = "goto"
    )]
    pub heading: Option<f64>,
    /// `--gait rolling`: roll to this point instead (metres from the start, `X,Y`) and stop
    /// within `--goto-tolerance`.
    #[arg(long, value_name = "X,Y", value_parser = parse_point, allow_hyphen_values = true)]
    pub goto: Option<[f64; 2]>,
    /// `--gait rolling`: stop this close to the `--goto` point (metres).
    #[arg(long, default_value_t = 0.1, value_name = "METRES", requires = "goto")]
    pub goto_tolerance: f64,
    /// `--gait rolling`: extend fully every time, even after the expected tip was sensed (by
    /// default the bars retract as soon as it is).
    #[arg(long)]
    pub full_stroke: bool,
    /// `--gait rolling`: start the next action as soon as the robot is on the predicted face,
    /// while the previous bars are still retracting (the fastest gait, with `--window 2.4`).
    #[arg(long)]
    pub overlap: bool,
}

impl Default for RollingArgs {
    /// The command-line defaults (no heading, no point, 0.1 m tolerance, early retraction, no
    /// overlap).
    fn default() -> Self {
        Self {
            heading: None,
            goto: None,
            goto_tolerance: 0.1,
            full_stroke: false,
            overlap: false,
        }
    }
}

/// The gait options of a run command (`simulate`, `demo`, the firmware).
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct GaitOptions {
    /// Which gait, its windows and rate limit.
    #[command(flatten)]
    pub base: GaitArgs,
    /// The rolling gait's goal and options.
    #[command(flatten)]
    pub rolling: RollingArgs,
}

/// The stroke of the bars: the retracted (resting, homing, `-`) and extended (`+`) lengths.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    /// Retracted length (m).
    pub retracted_m: f32,
    /// Extended length (m).
    pub extended_m: f32,
}

impl Stroke {
    /// The robot's stroke: its bar length and the longest extension (Table 3).
    pub fn of(params: &RobotParams) -> Self {
        Self {
            retracted_m: params.bar_length_m as f32,
            extended_m: params.bar_max_length_m as f32,
        }
    }
}

/// The rolling gait's settings, validated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollingSetup {
    /// Gait configuration.
    pub config: RollingConfig,
    /// Where to go.
    pub goal: Goal,
}

/// Which gait runs.
#[derive(Clone, Copy, Debug)]
// made once per run and moved into the controller by value, as the gaits are: no box
#[allow(clippy::large_enum_variant)]
pub enum GaitChoice {
    /// An open-loop timetable (Table 4 or a file).
    Timetable(TimetableGait),
    /// The closed-loop rolling gait ([`sixbar_control::RollingGait`]; its face/action table is
    /// derived from the robot when the run starts).
    Rolling(RollingSetup),
}

/// A validated gait: what [`GaitOptions::build`] makes of the options.
#[derive(Clone, Debug)]
pub struct GaitSetup {
    /// The gait.
    pub choice: GaitChoice,
    /// Its name for reports: `Table 4`, the table's file, or `rolling`.
    pub name: String,
    /// STEP or STEP5.
    pub profile: Profile,
    /// `--max-rate`, if given.
    pub max_rate_m_per_s: Option<f32>,
    /// Reference heading of the metrics (rad from +x towards +y): the rolling gait's heading
    /// (or the direction of its point), else `--heading` if given.
    pub heading_rad: Option<f64>,
}

impl GaitSetup {
    /// The rolling gait's settings, if it is the rolling gait.
    pub fn rolling(&self) -> Option<RollingSetup> {
        match self.choice {
            GaitChoice::Rolling(r) => Some(r),
            GaitChoice::Timetable(_) => None,
        }
    }

    /// Whether a controller with `config` takes this gait (its stroke and peak rate within the
    /// limits), as [`new_controller`] will check it when the run starts: lets a command that
    /// starts processes refuse the gait before it starts them. The rolling gait's table is
    /// derived for `robot` on `plant` for it.
    pub fn check(
        &self,
        config: ControllerConfig,
        robot: &Robot,
        plant: &PlantConfig,
    ) -> anyhow::Result<()> {
        match self.choice {
            GaitChoice::Timetable(g) => new_controller(config, g).map(drop),
            GaitChoice::Rolling(r) => {
                let table = rolling_table(robot, &TableInputs::of(robot, plant))?;
                let g = RollingGait::new(&table, r.config, r.goal)
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                new_controller(config, g).map(drop)
            }
        }
    }
}

/// `Controller::new` with its refusal as an error that says what was refused.
pub fn new_controller<G: Gait>(config: ControllerConfig, gait: G) -> anyhow::Result<Controller<G>> {
    Controller::new(config, gait).map_err(|e| anyhow::anyhow!("controller configuration: {e}"))
}

/// The rolling gait's face/action table of `robot` for the strings and bar lengths of `inputs`
/// (`TableInputs::of(robot, plant)`: the strings as the plant builds them, under its law and
/// preload pose; the table the run's log header records).
pub fn rolling_table(robot: &Robot, inputs: &TableInputs) -> anyhow::Result<TipTable> {
    inputs
        .derive(robot)
        .map_err(|e| anyhow::anyhow!("deriving the rolling gait's face/action table: {e}"))
}

/// `X,Y` in metres.
pub fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y] = v.as_slice() else {
        return Err(format!("expected X,Y in metres, got `{s}`"));
    };
    let p = |t: &str| {
        t.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("`{t}` is not a finite number"))
    };
    Ok([p(x)?, p(y)?])
}

/// `step` or `step5`.
pub fn parse_profile(s: &str) -> Result<Profile, String> {
    s.parse::<Profile>().map_err(|e| e.to_string())
}

/// A rate limit in m/s: a positive number that an `f32` holds (parsed as `f64` first, so that
/// `1e308` is refused as out of range rather than read as infinity).
pub fn parse_rate(s: &str) -> Result<f32, String> {
    let rate: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of m/s"))?;
    let narrowed = rate as f32;
    if !(rate.is_finite() && rate > 0.0 && narrowed.is_finite() && narrowed > 0.0) {
        return Err(format!(
            "must be a positive number of m/s that a 32-bit float holds ({:e} .. {:e}), got {}",
            f32::MIN_POSITIVE,
            f32::MAX,
            sixbar_model::MessageNumber(rate)
        ));
    }
    Ok(narrowed)
}

/// A length in metres for a 32-bit controller: finite, positive, and held by an `f32` (it
/// would otherwise become infinite, or zero, on the way in).
pub fn parse_length_m(s: &str) -> Result<f32, String> {
    let l: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number of metres"))?;
    let narrowed = l as f32;
    if !(l.is_finite() && l > 0.0 && narrowed.is_finite() && narrowed > 0.0) {
        return Err(format!(
            "must be a positive number of metres that a 32-bit float holds, got {}",
            sixbar_model::MessageNumber(l)
        ));
    }
    Ok(narrowed)
}

/// `bidirectional` or `tension-only`.
pub fn parse_law(s: &str) -> Result<StringLaw, String> {
    s.parse::<StringLaw>().map_err(|e| format!("`{s}`: {e}"))
}

/// `table2` or `self-stressed`.
pub fn parse_preload_pose(s: &str) -> Result<PreloadPose, String> {
    s.parse::<PreloadPose>().map_err(|e| format!("`{s}`: {e}"))
}

/// `I,J,K` (1-based, distinct, 1..=12; each may be written `nI`, as the messages name the
/// nodes) to 0-based node indices.
pub fn parse_face(s: &str) -> Result<[usize; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected three node numbers I,J,K, got `{s}`"));
    }
    let mut f = [0usize; 3];
    for (i, p) in parts.iter().enumerate() {
        let digits = p.strip_prefix(['n', 'N']).unwrap_or(p);
        let n: usize = digits
            .parse()
            .map_err(|_| format!("`{p}` is not a node number"))?;
        if !(1..=12).contains(&n) {
            return Err(format!("node {n} is not in 1..=12"));
        }
        f[i] = n - 1;
    }
    if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
        return Err(format!("the three nodes of `{s}` must be distinct"));
    }
    Ok(f)
}

/// `--what` seconds to whole microseconds (1 us .. 1e6 s), refusing anything else.
pub fn micros(what: &str, s: f64) -> anyhow::Result<u64> {
    let n = sixbar_model::MessageNumber(s);
    if !(s.is_finite() && s > 0.0) {
        bail!("--{what} must be a positive number of seconds, got {n}");
    }
    let us = (s * 1e6).round();
    if us > 1e12 {
        bail!("--{what} must be at most 1e6 s (11.6 days), got {n} s");
    }
    if us < 1.0 || (us - s * 1e6).abs() > 1e-6 * us {
        bail!("--{what} must be a whole number of microseconds, got {n} s");
    }
    Ok(us as u64)
}

/// Refuses a real-time `--spin-us` (busy-waiting before each deadline) of a whole control
/// period or more: the `process` (`plant`, `firmware`) would busy-wait through every period.
pub fn check_spin_us(spin_us: u64, period_us: u64, process: &str) -> anyhow::Result<()> {
    if spin_us >= period_us {
        bail!(
            "--spin-us {spin_us} must be shorter than the control period ({period_us} us): the \
             {process} would busy-wait through every period"
        );
    }
    Ok(())
}

/// The largest input text file read (a robot TOML, a gait table): 16 MiB, far above any real
/// one, so that a wrong path (`/dev/zero`, a disk image) is an error and not all of memory.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// Reads the UTF-8 text file `path` (a `what`, for messages) of at most [`MAX_INPUT_BYTES`];
/// invalid UTF-8 is named by its line.
pub fn read_text_file(path: &Path, what: &str) -> anyhow::Result<String> {
    use std::io::Read as _;
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_BYTES + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading {}", path.display()))?;
    if bytes.len() as u64 > MAX_INPUT_BYTES {
        bail!(
            "{} is larger than {} MiB: not a {what}",
            path.display(),
            MAX_INPUT_BYTES >> 20
        );
    }
    String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = 1 + good.iter().filter(|&&b| b == b'\n').count();
        anyhow::anyhow!(
            "{}: line {line}: not UTF-8 text (a {what} is UTF-8)",
            path.display()
        )
    })
}

/// Loads robot parameters from a TOML file (fields of `RobotParams`; missing ones: the
/// paper's), or the paper's robot; validates them.
pub fn load_robot(path: Option<&Path>) -> anyhow::Result<Robot> {
    let params = match path {
        None => RobotParams::default(),
        Some(p) => {
            let text = read_text_file(p, "robot TOML file")?;
            toml::from_str::<RobotParams>(&text)
                .with_context(|| format!("parsing {}", p.display()))?
        }
    };
    Robot::new(params).map_err(|e| anyhow::anyhow!("invalid robot parameters: {e}"))
}

/// The plant model of a run: the flags of `sixbar simulate`, `sixbar plant`, `sixbar demo` and
/// the firmware (which derives the rolling gait's table for these strings and writes them into
/// its log header), defined once so that every process of a run models the same robot.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct PlantModelArgs {
    /// Robot parameters from a TOML file (fields of `RobotParams`; missing ones: the paper's).
    #[arg(long, value_name = "FILE")]
    pub robot: Option<PathBuf>,
    /// Physics step (seconds); must divide the control period. Default 1.25e-4 (converged;
    /// 1e-3 runs 6.5-7.5 times faster with a biased result, see docs/plant.md), or the largest
    /// step below it that divides the control period (1e-4 at 200 us).
    #[arg(long, value_name = "SECONDS")]
    pub dt: Option<f64>,
    /// String law: `bidirectional` (ADAMS spring-damper, the paper's model) or `tension-only`
    /// (cables that go slack).
    #[arg(long, default_value = "bidirectional", value_parser = parse_law)]
    pub string_law: StringLaw,
    /// Pose in which the 10 N string preload is measured: `table2` (the paper) or
    /// `self-stressed` (d = l/2, a prestressed cable net); default: `table2` for bidirectional
    /// springs, `self-stressed` for tension-only cables (docs/plant.md).
    #[arg(long, value_name = "POSE", value_parser = parse_preload_pose)]
    pub preload_pose: Option<PreloadPose>,
    /// Hull face put on the ground first, as the paper's 1-based node numbers, e.g. `5,11,12`.
    #[arg(long, value_name = "I,J,K", value_parser = parse_face)]
    pub rest_face: Option<[usize; 3]>,
    /// Direction of a sliding contact's friction within the physics step: `implicit` (turns
    /// with the slip, `FrictionParams::implicit_direction`, the default) or `explicit` (the slip
    /// direction at the start of the step, the default before session 5; docs/plant.md).
    #[arg(long, value_enum, default_value_t = FrictionDirection::Implicit)]
    pub friction_direction: FrictionDirection,
}

/// `--friction-direction`: how a sliding contact's Coulomb force is directed within a step.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FrictionDirection {
    /// Turns with the slip within the step (a damper across the slip in the direct solve).
    #[default]
    Implicit,
    /// Keeps the slip direction of the start of the step.
    Explicit,
}

impl PlantModelArgs {
    /// The robot of `--robot` (or the paper's), validated.
    pub fn load_robot(&self) -> anyhow::Result<Robot> {
        load_robot(self.robot.as_deref())
    }

    /// The plant configuration at `control_period_us`, not validated (see
    /// [`plant_config`](Self::plant_config)).
    pub fn config(&self, control_period_us: u64) -> PlantConfig {
        let d = PlantConfig::default();
        PlantConfig {
            dt_s: self
                .dt
                .unwrap_or_else(|| PlantConfig::default_dt_s(control_period_us)),
            string_law: self.string_law,
            preload_pose: self.preload_pose,
            rest_face: self.rest_face,
            control_period_us,
            friction: FrictionParams {
                implicit_direction: self.friction_direction == FrictionDirection::Implicit,
                ..d.friction
            },
            ..d
        }
    }

    /// The plant configuration at `control_period_us`, validated.
    pub fn plant_config(&self, control_period_us: u64) -> anyhow::Result<PlantConfig> {
        let plant = self.config(control_period_us);
        plant.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(plant)
    }

    /// The same options as command-line arguments (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = vec!["--string-law".to_string(), self.string_law.to_string()];
        if let Some(p) = &self.robot {
            a.extend(["--robot".to_string(), p.display().to_string()]);
        }
        if let Some(dt) = self.dt {
            a.extend(["--dt".to_string(), dt.to_string()]);
        }
        if let Some(pose) = self.preload_pose {
            a.extend(["--preload-pose".to_string(), pose.to_string()]);
        }
        if let Some([i, j, k]) = self.rest_face {
            a.extend([
                "--rest-face".to_string(),
                format!("{},{},{}", i + 1, j + 1, k + 1),
            ]);
        }
        if self.friction_direction == FrictionDirection::Explicit {
            a.extend(["--friction-direction".to_string(), "explicit".to_string()]);
        }
        a
    }
}

/// The controller's limits for a gait on bars with this stroke at this control period; the
/// rest (ramps, tracking, sensor timeout) are the defaults.
pub fn controller_config(
    stroke: Stroke,
    control_period_us: u64,
    max_rate_m_per_s: Option<f32>,
) -> ControllerConfig {
    let d = ControllerConfig::default();
    ControllerConfig {
        min_length_m: stroke.retracted_m,
        max_length_m: stroke.extended_m,
        control_period_us,
        max_rate_m_per_s: max_rate_m_per_s.unwrap_or(d.max_rate_m_per_s),
        ..d
    }
}

impl GaitArgs {
    /// Whether `--gait rolling` was asked for.
    pub fn is_rolling(&self) -> bool {
        self.gait.as_deref() == Some(Path::new(ROLLING))
    }

    /// `--window` in whole microseconds.
    pub fn window_us(&self) -> anyhow::Result<u64> {
        micros("window", self.window)
    }

    /// The timetable (Table 4 or the `--gait` file) with these windows, this stroke and
    /// profile, and its name; refuses `rolling`.
    pub fn timetable(&self, stroke: Stroke) -> anyhow::Result<(TimetableGait, String)> {
        let params = ScheduleParams {
            window_us: self.window_us()?,
            retracted_length_m: stroke.retracted_m,
            extended_length_m: stroke.extended_m,
        };
        let (schedule, name) = match &self.gait {
            _ if self.is_rolling() => {
                bail!("the rolling gait is not a timetable (it needs a plant that rolls)")
            }
            None => (
                Schedule::new(params, Schedule::paper_table4().windows())?,
                "Table 4".to_string(),
            ),
            Some(path) => {
                let text = read_text_file(path, "gait table")?;
                let s = Schedule::parse(&text, params)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                (s, path.display().to_string())
            }
        };
        Ok((TimetableGait::new(schedule, self.profile), name))
    }

    /// The same options as command-line arguments (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(g) = &self.gait {
            a.extend(["--gait".to_string(), g.display().to_string()]);
        }
        a.extend([
            "--profile".to_string(),
            self.profile.name().to_string(),
            format!("--window={}", self.window),
        ]);
        if let Some(r) = self.max_rate {
            a.push(format!("--max-rate={r}"));
        }
        a
    }
}

impl RollingArgs {
    /// The same options as command-line arguments (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(h) = self.heading {
            a.push(format!("--heading={h}"));
        }
        if let Some([x, y]) = self.goto {
            a.push(format!("--goto={x},{y}"));
            a.push(format!("--goto-tolerance={}", self.goto_tolerance));
        }
        if self.full_stroke {
            a.push("--full-stroke".into());
        }
        if self.overlap {
            a.push("--overlap".into());
        }
        a
    }

    /// The goal: the `--goto` point, else the `--heading` (45 deg by default).
    fn goal(&self) -> anyhow::Result<Goal> {
        match self.goto {
            Some([x, y]) => Goal::point(x, y, self.goto_tolerance).ok_or_else(|| {
                let max = Goal::MAX_POINT_M;
                if x.abs() > max || y.abs() > max {
                    anyhow::anyhow!(
                        "--goto must lie within {max:e} m of the start along x and y, got {},{}",
                        sixbar_model::MessageNumber(x),
                        sixbar_model::MessageNumber(y)
                    )
                } else {
                    anyhow::anyhow!(
                        "--goto-tolerance must be a positive number of metres up to {max:e}, \
                         got {}",
                        sixbar_model::MessageNumber(self.goto_tolerance)
                    )
                }
            }),
            None => Goal::heading_deg(self.heading.unwrap_or(45.0))
                .ok_or_else(|| anyhow::anyhow!("invalid --heading")),
        }
    }
}

impl GaitOptions {
    /// Whether `--gait rolling` was asked for.
    pub fn is_rolling(&self) -> bool {
        self.base.is_rolling()
    }

    /// Validates the options into the gait for bars with this stroke.
    pub fn build(&self, stroke: Stroke) -> anyhow::Result<GaitSetup> {
        let (b, r) = (&self.base, &self.rolling);
        if let Some(h) = r.heading
            && !(h.is_finite() && h.abs() <= 360.0)
        {
            bail!(
                "--heading must be a finite number of degrees within -360..360, got {}",
                sixbar_model::MessageNumber(h)
            );
        }
        if let Some(rate) = b.max_rate
            && !(rate.is_finite() && rate > 0.0)
        {
            bail!(
                "--max-rate must be a positive number of m/s, got {}",
                sixbar_model::MessageNumber(f64::from(rate))
            );
        }
        let (choice, name) = if b.is_rolling() {
            let config = RollingConfig {
                retracted_m: stroke.retracted_m,
                extended_m: stroke.extended_m,
                window_us: b.window_us()?,
                profile: b.profile,
                early_retract: !r.full_stroke,
                overlap: r.overlap,
                overlap_rate_rad_s: 0.2,
                ..RollingConfig::default()
            };
            let rolling = RollingSetup {
                config,
                goal: r.goal()?,
            };
            (GaitChoice::Rolling(rolling), ROLLING.to_string())
        } else {
            if r.goto.is_some() || r.full_stroke || r.overlap {
                bail!("--goto, --full-stroke and --overlap need --gait rolling");
            }
            let (gait, name) = b.timetable(stroke)?;
            (GaitChoice::Timetable(gait), name)
        };
        let heading_rad = match choice {
            GaitChoice::Rolling(RollingSetup {
                goal: Goal::Heading { unit },
                ..
            }) => Some(unit[1].atan2(unit[0])),
            GaitChoice::Rolling(RollingSetup {
                goal: Goal::Point { xy_m, .. },
                ..
            }) => Some(xy_m[1].atan2(xy_m[0])),
            GaitChoice::Timetable(_) => r.heading.map(f64::to_radians),
        };
        Ok(GaitSetup {
            choice,
            name,
            profile: b.profile,
            max_rate_m_per_s: b.max_rate,
            heading_rad,
        })
    }

    /// The same options as command-line arguments (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut a = self.base.to_args();
        a.extend(self.rolling.to_args());
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        o: GaitOptions,
    }

    fn parse(args: &[String]) -> Result<GaitOptions, clap::Error> {
        Cli::try_parse_from(std::iter::once("x".to_string()).chain(args.iter().cloned()))
            .map(|c| c.o)
    }

    fn strs(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    const PAPER: Stroke = Stroke {
        retracted_m: 0.18,
        extended_m: 0.26,
    };

    #[test]
    fn defaults_are_the_command_lines() {
        assert_eq!(parse(&[]).unwrap(), GaitOptions::default());
    }

    #[test]
    fn options_round_trip_through_arguments() {
        let o = GaitOptions {
            base: GaitArgs {
                gait: Some(ROLLING.into()),
                profile: Profile::Step5,
                window: 2.4,
                max_rate: Some(0.0625),
            },
            rolling: RollingArgs {
                heading: None,
                goto: Some([-0.5, 1.25]),
                goto_tolerance: 0.05,
                full_stroke: true,
                overlap: true,
            },
        };
        assert_eq!(parse(&o.to_args()).unwrap(), o);
        let h = GaitOptions {
            rolling: RollingArgs {
                heading: Some(-30.5),
                ..RollingArgs::default()
            },
            ..GaitOptions::default()
        };
        assert_eq!(parse(&h.to_args()).unwrap(), h);
        assert_eq!(
            parse(&GaitOptions::default().to_args()).unwrap(),
            GaitOptions::default()
        );
        // a float that has no short decimal form survives too
        let w = GaitOptions {
            base: GaitArgs {
                window: 0.1 + 0.2,
                ..GaitArgs::default()
            },
            ..GaitOptions::default()
        };
        assert_eq!(parse(&w.to_args()).unwrap().base.window, 0.1 + 0.2);
    }

    #[test]
    fn the_rolling_gait_takes_the_stroke_window_profile_and_goal() {
        let o = parse(&strs(&[
            "--gait",
            "rolling",
            "--heading",
            "90",
            "--window",
            "2.4",
            "--profile",
            "step5",
            "--overlap",
        ]))
        .unwrap();
        let s = o.build(PAPER).unwrap();
        let r = s.rolling().unwrap();
        assert_eq!(r.config.window_us, 2_400_000);
        assert_eq!(r.config.profile, Profile::Step5);
        assert!(r.config.overlap && r.config.early_retract);
        assert_eq!((r.config.retracted_m, r.config.extended_m), (0.18, 0.26));
        assert_eq!(r.goal, Goal::heading_deg(90.0).unwrap());
        assert_eq!(s.name, "rolling");
        let h = s.heading_rad.unwrap();
        assert!((h - core::f64::consts::FRAC_PI_2).abs() < 1e-12, "{h}");

        let p = parse(&strs(&["--gait", "rolling", "--goto", "-1,1"]))
            .unwrap()
            .build(PAPER)
            .unwrap();
        assert_eq!(
            p.rolling().unwrap().goal,
            Goal::point(-1.0, 1.0, 0.1).unwrap()
        );
        let h = p.heading_rad.unwrap();
        assert!((h - 0.75 * core::f64::consts::PI).abs() < 1e-12);
        // default heading 45 deg
        let d = parse(&strs(&["--gait", "rolling"]))
            .unwrap()
            .build(PAPER)
            .unwrap();
        assert_eq!(d.rolling().unwrap().goal, Goal::heading_deg(45.0).unwrap());
    }

    #[test]
    fn a_timetable_takes_the_window_stroke_and_profile() {
        let s = parse(&strs(&[
            "--window",
            "4",
            "--profile",
            "step5",
            "--heading",
            "30",
        ]))
        .unwrap()
        .build(Stroke {
            retracted_m: 0.2,
            extended_m: 0.3,
        })
        .unwrap();
        let GaitChoice::Timetable(g) = s.choice else {
            panic!("a timetable");
        };
        assert_eq!(g.profile(), Profile::Step5);
        let p = g.schedule().params();
        assert_eq!(
            (p.window_us, p.retracted_length_m, p.extended_length_m),
            (4_000_000, 0.2, 0.3)
        );
        assert_eq!(s.name, "Table 4");
        assert_eq!(s.heading_rad, Some(30f64.to_radians()));
        assert!(s.rolling().is_none());
    }

    #[test]
    fn input_files_are_bounded_and_bad_bytes_are_placed() {
        // an endless device is refused at the bound, not read into all of memory
        let e = read_text_file(Path::new("/dev/zero"), "gait table").unwrap_err();
        assert!(
            format!("{e:#}").contains("/dev/zero is larger than 16 MiB: not a gait table"),
            "{e:#}"
        );
        let dir = std::env::temp_dir().join(format!("sixbar-options-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, b"bar_mass_kg = 0.15\n# caf\xe9\n").unwrap();
        let e = load_robot(Some(&bad)).unwrap_err();
        assert!(
            format!("{e:#}").contains("bad.toml: line 2: not UTF-8 text"),
            "{e:#}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_options_are_refused_with_clear_errors() {
        let err = |a: &[&str]| match parse(&strs(a)) {
            Err(e) => e.to_string(),
            Ok(o) => format!("{:#}", o.build(PAPER).unwrap_err()),
        };
        assert!(err(&["--overlap"]).contains("need --gait rolling"));
        assert!(err(&["--goto", "1,1"]).contains("need --gait rolling"));
        assert!(err(&["--full-stroke"]).contains("need --gait rolling"));
        assert!(err(&["--gait", "rolling", "--heading", "nan"]).contains("finite"));
        assert!(err(&["--gait", "rolling", "--heading", "inf"]).contains("finite"));
        // cos and sin of 1e308 degrees are rounding noise, not a direction
        assert!(err(&["--gait", "rolling", "--heading", "1e308"]).contains("within -360..360"));
        assert!(parse(&strs(&["--gait", "rolling", "--heading", "-360"])).is_ok());
        assert!(
            err(&[
                "--gait",
                "rolling",
                "--goto",
                "1,1",
                "--goto-tolerance",
                "0"
            ])
            .contains("--goto-tolerance must be a positive")
        );
        assert!(err(&["--gait", "rolling", "--goto", "1"]).contains("expected X,Y"));
        // a tolerance without a point to be tolerant about
        assert!(
            err(&["--gait", "rolling", "--goto-tolerance", "0.2"]).contains("--goto <X,Y>"),
            "{}",
            err(&["--gait", "rolling", "--goto-tolerance", "0.2"])
        );
        assert!(err(&["--gait", "rolling", "--goto", "1,nan"]).contains("not a finite"));
        assert!(
            err(&["--gait", "rolling", "--goto", "1,1", "--heading", "3"])
                .contains("cannot be used with")
        );
        for w in ["0", "-1", "nan", "0.0000001"] {
            let w = format!("--window={w}");
            assert!(err(&["--gait", "rolling", &w]).contains("--window"), "{w}");
            assert!(err(&[&w]).contains("--window"), "{w}");
        }
        assert!(err(&["--max-rate", "0"]).contains("--max-rate"));
        assert!(err(&["--max-rate", "nan"]).contains("--max-rate"));
        // beyond what an f32 holds: refused with the number as given, not as `inf` or 0
        assert!(err(&["--max-rate", "1e308"]).contains("got 1e308"));
        assert!(err(&["--max-rate", "1e-60"]).contains("got 1e-60"));
        assert!(err(&["--max-rate", "fast"]).contains("not a number of m/s"));
        assert!(err(&["--profile", "cubic"]).contains("cubic"));
        assert!(err(&["--gait", "/nonexistent/table.txt"]).contains("/nonexistent/table.txt"));
    }

    #[test]
    fn without_dt_the_plant_config_takes_a_step_that_divides_the_period() {
        // the rule itself is tested in sixbar-plant (`PlantConfig::default_dt_s`)
        let d = PlantConfig::default().dt_s;
        for period_us in [1, 50, 125, 200, 333, 1000, 1001, 5000, 20_000] {
            let a = PlantModelArgs::default();
            let cfg = a.plant_config(period_us).expect("a valid default step");
            assert!(cfg.dt_s <= d, "{period_us} us: {}", cfg.dt_s);
        }
        // an explicit step is taken as given, and refused if it does not divide
        let a = PlantModelArgs {
            dt: Some(1.25e-4),
            ..Default::default()
        };
        assert!(a.plant_config(200).is_err());
    }

    #[test]
    fn micros_accepts_whole_microseconds_only() {
        assert_eq!(micros("dt", 0.001).unwrap(), 1_000);
        assert_eq!(micros("dt", 5.0).unwrap(), 5_000_000);
        assert_eq!(micros("dt", 0.000_001).unwrap(), 1);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 0.000_000_5, 0.001_000_4] {
            assert!(micros("dt", bad).is_err(), "{bad}");
        }
        assert_eq!(micros("duration", 1e6).unwrap(), 1_000_000_000_000);
        let e = micros("duration", 1e7).unwrap_err().to_string();
        assert!(e.contains("at most 1e6 s"), "{e}");
    }

    #[test]
    fn lengths_and_rates_fit_a_32_bit_controller() {
        assert_eq!(parse_length_m("0.3"), Ok(0.3));
        for bad in ["0", "-0.1", "nan", "inf", "1e300", "1e-300", "x"] {
            let e = parse_length_m(bad).unwrap_err();
            assert!(e.contains("metres"), "{bad}: {e}");
        }
        // named as given, not as the f32 it would have become
        assert!(parse_length_m("1e300").unwrap_err().ends_with("got 1e300"));
        assert!(
            parse_rate("1e300")
                .unwrap_err()
                .contains("32-bit float holds")
        );
        assert_eq!(parse_rate("0.05"), Ok(0.05));
    }

    #[test]
    fn faces_and_points_parse_strictly() {
        assert_eq!(parse_face("5,11,12").unwrap(), [4, 10, 11]);
        // as the messages name them
        assert_eq!(parse_face("n5,n11,N12").unwrap(), [4, 10, 11]);
        assert!(parse_face("nn5,11,12").is_err());
        assert!(parse_face("5,5,12").is_err());
        assert!(parse_face("0,1,2").is_err());
        assert!(parse_face("1,2").is_err());
        assert_eq!(parse_point(" -1.5 , 2").unwrap(), [-1.5, 2.0]);
        assert!(parse_point("1,2,3").is_err());
    }
}

/// The digest of a plant's model settings that the plant publishes in its configuration frame
/// (`PlantInfoFrame::model_digest`) and a firmware compares with the one of its own plant-model
/// options: FNV-1a of the robot parameters and the plant configuration as JSON (floats in their
/// shortest exact form), folded to 32 bits; never 0, which the frame keeps for "not given".
///
/// Settings that mean the same model digest alike: the preload pose is the one the string law
/// implies when none is given, and the rest face is the default one when none is given, its
/// nodes in ascending order (a face may be written in any order).
pub fn model_digest(robot: &RobotParams, plant: &PlantConfig) -> u32 {
    let mut face = plant.rest_face.unwrap_or(sixbar_plant::DEFAULT_REST_FACE);
    face.sort_unstable();
    let plant = PlantConfig {
        preload_pose: Some(plant.preload_pose()),
        rest_face: Some(face),
        ..*plant
    };
    let json = serde_json::to_vec(&(robot, &plant)).unwrap_or_default();
    let mut h = sixbar_control::Fnv1a::new();
    h.write(&json);
    let d = h.finish();
    ((d >> 32) as u32 ^ d as u32).max(1)
}

#[cfg(test)]
mod model_digest_tests {
    use super::*;

    #[test]
    fn the_model_digest_tells_plant_models_apart() {
        let robot = RobotParams::default();
        let plant = PlantConfig::default();
        let d = model_digest(&robot, &plant);
        assert_ne!(d, 0);
        assert_eq!(d, model_digest(&robot, &plant), "deterministic");
        let heavier = RobotParams {
            bar_mass_kg: 0.3,
            ..robot
        };
        let coarse = PlantConfig {
            dt_s: 1e-3,
            ..plant
        };
        let cables = PlantConfig {
            string_law: StringLaw::TensionOnly,
            ..plant
        };
        let others = [
            model_digest(&heavier, &plant),
            model_digest(&robot, &coarse),
            model_digest(&robot, &cables),
        ];
        assert!(
            others.iter().all(|&o| o != d && o != 0),
            "{d:08x} {others:08x?}"
        );
        // the same model written otherwise: the default preload pose and rest face given, the
        // face in another order
        let explicit = PlantConfig {
            preload_pose: Some(PreloadPose::Table2),
            rest_face: Some([11, 4, 10]),
            ..plant
        };
        assert_eq!(model_digest(&robot, &explicit), d);
        let cables = |preload_pose| PlantConfig {
            string_law: StringLaw::TensionOnly,
            preload_pose,
            ..plant
        };
        assert_eq!(
            model_digest(&robot, &cables(None)),
            model_digest(&robot, &cables(Some(PreloadPose::SelfStressed)))
        );
        assert_ne!(
            model_digest(&robot, &cables(None)),
            model_digest(&robot, &cables(Some(PreloadPose::Table2)))
        );
    }
}
