//! `sixbar simulate`: the gait controller and the plant in one process, in lockstep.
//!
//! `settle()`, `Start` at plant time 0, then every control period, in the pinned order,
//! `readings -> Controller::tick -> apply_command -> advance` ([`sixbar_plant::run_lockstep`],
//! the same loop the two-process demo runs). The trajectory CSV and the metrics cover
//! `--duration` seconds from the first gait tick (the controller homes first; the settled bars
//! are already retracted, so homing takes a few periods).

use anyhow::{Context, bail};
use serde::Serialize;
use sixbar_control::{Controller, ControllerConfig, FaultReason, Profile, State, TimetableGait};
use sixbar_firmware::options::{
    GaitArgs, GaitChoice, GaitOptions, GaitSetup, PlantModelArgs, RollingSetup, Stroke,
    TableInputs, controller_config, micros, rolling_table,
};
use sixbar_firmware::rolling_report::RollingLog;
pub use sixbar_firmware::rolling_report::RollingReport;
use sixbar_hal::{BankCommand, BankReadings};
use sixbar_model::Robot;
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder, PAPER_CLAIMS, PaperClaims};
use sixbar_plant::trajectory::TrajectoryWriter;
use sixbar_plant::{
    LockstepSummary, Plant, PlantConfig, SettleReport, Snapshot, face_name, run_lockstep,
};
use sixbar_record::capture::{RunCapture, rolling_header, run_header};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `sixbar simulate`.
#[derive(clap::Args, Clone, Debug)]
pub struct Args {
    /// Seconds of gait to simulate (from the first gait tick).
    #[arg(long, default_value_t = 60.0, value_name = "SECONDS")]
    pub duration: f64,
    /// Write the trajectory CSV here (`t,com_x,...,n12_z`, bar lengths, actuator forces,
    /// contact forces; see `docs/plant.md`).
    #[arg(long, value_name = "PATH")]
    pub out: Option<PathBuf>,
    /// CSV sample period (seconds, from one control period to 0.01; default 0.01 or one
    /// control period where that is longer); needs `--out`.
    #[arg(long, value_name = "SECONDS", requires = "out")]
    pub every: Option<f64>,
    /// Print JSON (settle report, metrics, paper claims) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// The plant model (robot, step, strings, resting face).
    #[command(flatten)]
    pub model: PlantModelArgs,
    /// Measure physics steps per second and the real-time factor of the run (one core).
    #[arg(long)]
    pub bench: bool,
    /// Run the gait for the given robot and eight that differ from it by 0.1-0.2 % in friction
    /// or bar mass, on all cores, and report each run and the spread of the metrics: a single
    /// run is decided by near-ties (docs/plant.md, "Convergence and sensitivity").
    #[arg(long, conflicts_with_all = ["out", "record", "bench"])]
    pub ensemble: bool,
    /// Record the run to a log for `sixbar replay`, `export` and `report` (docs/recording.md).
    #[arg(long, value_name = "PATH")]
    pub record: Option<PathBuf>,
    /// The gait (Table 4, a table file or the closed-loop rolling gait), its windows and rate
    /// limit, the rolling gait's goal, and the heading of the metrics (shared with the
    /// firmware: `sixbar_firmware::options`).
    #[command(flatten)]
    pub gait: GaitOptions,
}

/// Everything a run needs, built and validated from the arguments.
#[derive(Clone)]
pub struct Setup {
    /// The robot.
    pub robot: Robot,
    /// Plant configuration.
    pub plant: PlantConfig,
    /// Controller configuration.
    pub controller: ControllerConfig,
    /// The timetable (Table 4 with `--gait rolling`: the open loop of `--bench`'s physics-only
    /// run).
    pub gait: TimetableGait,
    /// Its name for reports (`Table 4`, the file, or `rolling`).
    pub gait_name: String,
    /// STEP or STEP5.
    pub profile: Profile,
    /// Gait time to simulate (us).
    pub duration_us: u64,
    /// CSV sample period (us).
    pub every_us: u64,
    /// `--gait rolling`: the closed-loop gait runs instead of `gait`.
    pub rolling: Option<RollingSetup>,
    /// Reference heading of the metrics (rad), if any.
    pub heading_rad: Option<f64>,
    /// The validated gait options.
    pub gait_setup: GaitSetup,
}

/// The stroke per distance for a reader: two decimals, or why there is none (a robot that did
/// not move has an infinite SPD; the JSON gives `null`).
pub(super) fn spd_text(spd: f64) -> String {
    if spd.is_finite() {
        format!("{spd:.2}")
    } else {
        "undefined (no net displacement)".into()
    }
}

/// What a diverged integration says: the step and the way out.
pub(super) fn diverged_text(dt_s: f64) -> String {
    format!(
        "the plant's state is no longer finite: its physics step, {dt_s} s, is too coarse for \
         this robot, e.g. stiff strings on light bars; try a smaller --dt"
    )
}

/// Refuses to start a gait on a plant whose settling diverged.
pub fn check_settled(plant: &Plant, dt_s: f64) -> anyhow::Result<()> {
    if !plant.is_finite() {
        bail!("settling the robot failed: {}", diverged_text(dt_s));
    }
    Ok(())
}

/// Whether two output paths name one file: one file (device and inode: hard links too) when
/// both exist, else the same path after resolving symbolic links, dangling ones included (a
/// link to a file that the run would create).
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt as _;
    if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return (x.dev(), x.ino()) == (y.dev(), y.ino());
    }
    match (resolve_output_path(a), resolve_output_path(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// The file an output path will write: symbolic links followed (also to a file not yet
/// created), then the directory canonicalized.
fn resolve_output_path(p: &Path) -> Option<PathBuf> {
    let mut p = std::path::absolute(p).ok()?;
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&p).ok()?;
                p = p.parent()?.join(target);
            }
            Ok(_) => return std::fs::canonicalize(&p).ok(),
            Err(_) => {
                let dir = std::fs::canonicalize(p.parent()?).ok()?;
                return Some(dir.join(p.file_name()?));
            }
        }
    }
    None
}

impl Setup {
    /// Builds the setup from `simulate`'s arguments (also used by `sixbar demo`).
    pub fn from_args(args: &Args) -> anyhow::Result<Self> {
        Self::at_period(args, PlantConfig::default().control_period_us)
    }

    /// [`Setup::from_args`] for a control period of `control_period_us` (the plant's step is
    /// then `--dt`, checked against this period, or the default step that divides it).
    pub fn at_period(args: &Args, control_period_us: u64) -> anyhow::Result<Self> {
        if let (Some(out), Some(record)) = (&args.out, &args.record)
            && same_file(out, record)
        {
            bail!(
                "--out and --record name the same file ({}): the trajectory CSV and the run log \
                 would overwrite each other",
                out.display()
            );
        }
        let robot = args.model.load_robot()?;
        let duration_us = micros("duration", args.duration)?;
        let plant = args.model.plant_config(control_period_us)?;
        let every_us = match args.every {
            Some(every) => micros("every", every)?,
            None => 10_000.max(plant.control_period_us),
        };
        if every_us > 10_000.max(plant.control_period_us) {
            bail!(
                "--every must be at most 0.01 s (the trajectory is sampled at least every 10 ms, \
                 or every control period where that is longer)"
            );
        }
        if duration_us < plant.control_period_us {
            bail!(
                "--duration {} s is shorter than one control period ({} s): there would be no \
                 gait tick to measure",
                duration_us as f64 / 1e6,
                plant.control_period_us as f64 / 1e6
            );
        }
        if every_us < plant.control_period_us {
            let period_s = plant.control_period_us as f64 / 1e6;
            bail!(
                "--every {} s is shorter than the control period ({period_s} s): the trajectory \
                 is sampled once per period at most (pass --every {period_s} or more)",
                every_us as f64 / 1e6
            );
        }
        let stroke = Stroke::of(robot.params());
        let gait = args.gait.build(stroke)?;
        let controller = controller_config(stroke, plant.control_period_us, gait.max_rate_m_per_s);
        let timetable = match gait.choice {
            GaitChoice::Timetable(t) => t,
            GaitChoice::Rolling(_) => GaitArgs::default().timetable(stroke)?.0,
        };
        Ok(Self {
            robot,
            plant,
            controller,
            gait: timetable,
            gait_name: gait.name.clone(),
            profile: gait.profile,
            duration_us,
            every_us,
            rolling: gait.rolling(),
            heading_rad: gait.heading_rad,
            gait_setup: gait,
        })
    }
}

/// Records the run from the first gait tick: metrics every period, CSV every `every_us`, with
/// times relative to the gait start.
pub struct Recorder {
    metrics: MetricsRecorder,
    /// The CSV writer and the path it writes (named in its errors).
    csv: Option<(TrajectoryWriter<BufWriter<File>>, PathBuf)>,
    gait_start_us: Option<u64>,
    end_us: Option<u64>,
    /// The latest state seen before the gait started: the state at the gait start once it does.
    before: Option<Snapshot>,
}

impl Recorder {
    /// Measures progress and drift against this heading (rad from +x towards +y).
    pub fn with_heading(mut self, heading_rad: Option<f64>) -> Self {
        if let Some(h) = heading_rad {
            self.metrics = self.metrics.with_heading(h);
        }
        self
    }
}

impl Recorder {
    /// A recorder for `robot`, writing the CSV to `out` if given.
    pub fn new(robot: &Robot, out: Option<&Path>, every_us: u64) -> anyhow::Result<Self> {
        let csv = match out {
            Some(p) => {
                let f = File::create(p).with_context(|| format!("creating {}", p.display()))?;
                let w = TrajectoryWriter::new(BufWriter::new(f), every_us)
                    .with_context(|| format!("writing {}", p.display()))?;
                Some((w, p.to_path_buf()))
            }
            None => None,
        };
        Ok(Self {
            metrics: MetricsRecorder::new(robot.params()),
            csv,
            gait_start_us: None,
            end_us: None,
            before: None,
        })
    }

    /// Marks the plant time of the first gait tick and how long to record from it; records the
    /// state at that instant (the last one observed) as `t = 0`.
    pub fn start(&mut self, plant_time_us: u64, duration_us: u64) -> anyhow::Result<()> {
        if self.gait_start_us.is_some() {
            return Ok(());
        }
        self.gait_start_us = Some(plant_time_us);
        self.end_us = Some(plant_time_us + duration_us);
        if let Some(s) = self.before.take().filter(|s| s.time_us == plant_time_us) {
            self.record(Snapshot { time_us: 0, ..s })?;
        }
        Ok(())
    }

    fn record(&mut self, s: Snapshot) -> anyhow::Result<()> {
        self.metrics.record(&s);
        if let Some((w, p)) = &mut self.csv {
            w.record(&s)
                .with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(())
    }

    /// Whether the recording window is over.
    pub fn done(&self, plant_time_us: u64) -> bool {
        self.end_us.is_some_and(|e| plant_time_us >= e)
    }

    /// Records the plant's state if it is inside the window.
    pub fn observe(&mut self, plant: &Plant) -> anyhow::Result<()> {
        let (Some(start), Some(end)) = (self.gait_start_us, self.end_us) else {
            self.before = Some(plant.snapshot());
            return Ok(());
        };
        let t = plant.time_us();
        if t <= start || t > end {
            return Ok(());
        }
        self.record(Snapshot {
            time_us: t - start,
            ..plant.snapshot()
        })
    }

    /// Flushes the CSV and returns the metrics and the number of CSV rows.
    pub fn finish(self) -> anyhow::Result<(LocomotionMetrics, u64)> {
        let rows = match self.csv {
            Some((w, p)) => {
                let rows = w.rows();
                w.finish()
                    .with_context(|| format!("writing {}", p.display()))?;
                rows
            }
            None => 0,
        };
        Ok((self.metrics.finish(), rows))
    }
}

/// The outcome of a run.
#[derive(Serialize)]
pub struct Outcome {
    /// Gait name.
    pub gait: String,
    /// Plant settings (`preload_pose` resolved: the one the run used).
    pub plant: PlantConfig,
    /// What settling found.
    pub settle: SettleReport,
    /// Plant time of the first gait tick (us).
    pub gait_start_us: u64,
    /// Lockstep summary.
    pub lockstep: LockstepSummary,
    /// Controller state at the end.
    pub controller_state: String,
    /// The first controller fault, when and why (`None`: none). The run goes on to its end
    /// with the bars held, as the firmware's does in the demo; a diverged plant (a non-finite
    /// reading) ends it there.
    pub fault: Option<String>,
    /// That fault was a non-finite reading: the plant's integration diverged.
    #[serde(skip)]
    pub diverged: bool,
    /// Measured metrics.
    pub metrics: LocomotionMetrics,
    /// The paper's claims.
    pub paper: PaperClaims,
    /// CSV rows written.
    pub csv_rows: u64,
    /// The rolling gait's own account (`--gait rolling`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rolling: Option<RollingReport>,
    /// Wall time of the lockstep loop (s) and physics steps in it.
    #[serde(skip)]
    pub wall_s: f64,
    #[serde(skip)]
    /// Physics substeps of the lockstep loop.
    pub physics_steps: u64,
}

/// Settles the plant and runs controller and plant in lockstep for the gait duration.
pub fn simulate(
    setup: &Setup,
    out: Option<&Path>,
    record: Option<&Path>,
) -> anyhow::Result<Outcome> {
    let capture = match record {
        None => None,
        Some(path) => {
            let (r, pl) = (setup.robot.params(), &setup.plant);
            let c = &setup.controller;
            let mut header = match setup.rolling {
                None => run_header("simulate", r, pl, c, &setup.gait),
                Some(rs) => rolling_header(
                    "simulate",
                    r,
                    pl,
                    c,
                    &rs.config,
                    rs.goal,
                    TableInputs::of(&setup.robot, pl),
                ),
            };
            // the reference of the metrics, so that `sixbar report` measures as this run
            header.metrics_heading_rad = setup.heading_rad;
            Some(
                RunCapture::start(path, &header)
                    .with_context(|| format!("starting the recorder at {}", path.display()))?,
            )
        }
    };
    let outcome = simulate_recorded(setup, out, capture.as_ref());
    if let (Some(c), Some(path)) = (capture, record) {
        // finish the log even when the run failed: what was recorded stays readable
        let stats = c
            .finish()
            .with_context(|| format!("finishing the recording {}", path.display()))?;
        eprintln!("{stats}");
    }
    outcome
}

fn simulate_recorded(
    setup: &Setup,
    out: Option<&Path>,
    capture: Option<&RunCapture>,
) -> anyhow::Result<Outcome> {
    let Some(rs) = setup.rolling else {
        return simulate_with(setup, out, capture, setup.gait, |_| {});
    };
    let table = rolling_table(&setup.robot, &TableInputs::of(&setup.robot, &setup.plant))?;
    let gait = sixbar_control::RollingGait::new(&table, rs.config, rs.goal)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut log = RollingLog::new(&table);
    let mut o = simulate_with(setup, out, capture, gait, |g| log.observe(g))?;
    o.rolling = Some(log.report(
        &rs,
        setup.plant.actuator.max_speed_m_s,
        f64::from(setup.controller.max_rate_m_per_s),
    ));
    Ok(o)
}

/// [`simulate`] for any gait; `inspect` sees the gait after every tick (the rolling gait's
/// counters and odometry).
fn simulate_with<G: sixbar_control::Gait>(
    setup: &Setup,
    out: Option<&Path>,
    capture: Option<&RunCapture>,
    gait: G,
    mut inspect: impl FnMut(&G),
) -> anyhow::Result<Outcome> {
    let mut plant =
        Plant::new(setup.robot.clone(), setup.plant).map_err(|e| anyhow::anyhow!("{e}"))?;
    let settle = plant.settle();
    check_settled(&plant, setup.plant.dt_s)?;
    let mut ctrl = Controller::new(setup.controller, gait)
        .map_err(|e| anyhow::anyhow!("controller configuration: {e}"))?;
    ctrl.handle(plant.time_us(), sixbar_control::OperatorCommand::Start)
        .map_err(|e| anyhow::anyhow!("start refused: {e}"))?;
    if let Some(c) = capture {
        c.operator(
            plant.time_us(),
            sixbar_control::OperatorCommand::Start,
            true,
        );
    }
    let rec = std::cell::RefCell::new(
        Recorder::new(&setup.robot, out, setup.every_us)?.with_heading(setup.heading_rad),
    );
    let period = setup.plant.control_period_us;
    // homing first: allow up to 10 s of it on top of the gait
    let max_periods = (setup.duration_us + 10_000_000) / period + 1;
    let mut io_error: Option<anyhow::Error> = None;
    let mut fault: Option<String> = None;
    let mut diverged = false;
    let duration = setup.duration_us;
    let t0 = Instant::now();
    let lockstep = run_lockstep(
        &mut plant,
        max_periods,
        |t, r: &BankReadings| -> Result<Option<BankCommand>, String> {
            if rec.borrow().done(t) {
                return Ok(None);
            }
            let out = ctrl.tick(t, Ok(r));
            if let Some(c) = capture {
                c.tick(t, Ok(r), &out);
            }
            inspect(ctrl.gait());
            if let State::Fault(reason) = out.state
                && fault.is_none()
            {
                // a non-finite reading of this in-process plant means its integration diverged:
                // nothing after it means anything, the run ends here
                diverged = matches!(reason, FaultReason::NonFiniteReading(_));
                let hint = if diverged {
                    format!(" ({})", diverged_text(setup.plant.dt_s))
                } else {
                    String::new()
                };
                fault = Some(sixbar_firmware::fault_text(t, &reason) + &hint);
                if diverged {
                    return Ok(None);
                }
            }
            if out.gait_time_us.is_some() {
                rec.borrow_mut()
                    .start(t, duration)
                    .map_err(|e| format!("{e:#}"))?;
            }
            Ok(Some(out.command))
        },
        |p| {
            if let Some(c) = capture {
                c.plant(p);
            }
            // a diverged state is not recorded (the next tick ends the run on it)
            if io_error.is_none()
                && p.is_finite()
                && let Err(e) = rec.borrow_mut().observe(p)
            {
                io_error = Some(e);
            }
        },
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    let wall_s = t0.elapsed().as_secs_f64();
    if let Some(e) = io_error {
        return Err(e);
    }
    let rec = rec.into_inner();
    let Some(gait_start_us) = rec.gait_start_us else {
        bail!(
            "the controller never started the gait (state {:?})",
            ctrl.state()
        );
    };
    let (metrics, csv_rows) = rec.finish()?;
    let physics_steps = lockstep.periods * u64::from(plant.substeps_per_period());
    Ok(Outcome {
        gait: setup.gait_name.clone(),
        // the pose the strings were prestressed in, as used (the default depends on the law)
        plant: PlantConfig {
            preload_pose: Some(setup.plant.preload_pose()),
            ..setup.plant
        },
        settle,
        gait_start_us,
        lockstep,
        controller_state: format!("{:?}", ctrl.state()),
        fault,
        diverged,
        metrics,
        paper: PAPER_CLAIMS,
        csv_rows,
        rolling: None,
        wall_s,
        physics_steps,
    })
}

fn mm(m: f64) -> String {
    format!("{:.1}", m * 1000.0)
}

/// The plain-words comparison with the paper's claims.
pub fn verdict(m: &LocomotionMetrics, p: &PaperClaims) -> String {
    let pct = 100.0 * m.distance_m / p.distance_m;
    let mut s = format!(
        "The robot's centre of mass moved {:.3} m in {} s, {:.1}% of the paper's claimed {:.4} m: \
         {:.4} m/s instead of {:.4} m/s, {:.4} BL/s instead of {:.3}.",
        m.distance_m,
        // to the millisecond, without trailing zeros: 60, 2.5, 0.001
        (m.duration_s * 1e3).round() / 1e3,
        pct,
        p.distance_m,
        m.mean_speed_m_s,
        p.mean_speed_m_s,
        m.body_lengths_per_s,
        p.body_lengths_per_s
    );
    s += &format!(
        " The bars stroked {:.2} m (the paper counts {:.2} m), so the stroke per distance is {} instead of {:.3}.",
        m.total_stroke_m,
        p.total_stroke_m,
        spd_text(m.stroke_per_distance),
        p.stroke_per_distance
    );
    let tips = match m.tip_overs {
        0 => "does not tip the robot onto another face".to_string(),
        1 => "tips the robot once onto a neighbouring face".to_string(),
        n => format!("tips the robot {n} times between neighbouring faces and mostly back"),
    };
    s += &format!(
        " The paper's figures assume the robot rolls like a wheel of radius R (six revolutions of 2 pi R); \
         in this plant the schedule {tips}, \
         a path of {:.2} m for a net {:.3} m, drifting up to {:.3} m sideways from the straight line.",
        m.path_length_m, m.distance_m, m.lateral_drift_max_m
    );
    s
}

/// The rest face, and the face put down instead where the robot contracted to a form that
/// lacks it (the default face with strings prestressed in the self-stressed form).
fn rest_face_text(s: &SettleReport) -> String {
    let (mut asked, mut placed) = (s.rest_face, s.placed_face);
    asked.sort_unstable();
    placed.sort_unstable();
    if asked == placed {
        face_name(&s.rest_face)
    } else {
        format!(
            "{} (put down on {}: the nearest face of the self-stressed form the robot contracts to)",
            face_name(&s.rest_face),
            face_name(&s.placed_face)
        )
    }
}

fn print_table(o: &Outcome, setup: &Setup) {
    let s = &o.settle;
    let m = &o.metrics;
    let p = &o.paper;
    println!(
        "sixbar simulate: {} ({}), {:.1} s of gait, physics step {} ms, string law {}, rest face {}",
        o.gait,
        setup.profile.name().to_uppercase(),
        m.duration_s,
        setup.plant.dt_s * 1e3,
        setup.plant.string_law,
        rest_face_text(s)
    );
    println!(
        "settle: Table 2 is not an equilibrium with Table 3 (2d - l = {:.3} m; unbalanced node force up to {:.1} N).",
        s.table2_equilibrium_residual_m, s.table2_max_unbalanced_force_n
    );
    println!(
        "        relaxed weightless in {:.2} s to bar spacings {}/{}/{} mm; settled on {} in {:.2} s{}",
        s.relax_time_s,
        mm(s.relaxed_bar_pair_spacing_m[0]),
        mm(s.relaxed_bar_pair_spacing_m[1]),
        mm(s.relaxed_bar_pair_spacing_m[2]),
        if s.contact_nodes.is_empty() {
            "no node (nothing touches the ground: no gravity?)".to_string()
        } else {
            s.contact_nodes
                .iter()
                .map(|&i| sixbar_model::node_name(i))
                .collect::<Vec<_>>()
                .join(",")
        },
        s.settle_time_s,
        if s.converged {
            ""
        } else {
            " (a phase reached its time limit before the robot was still)"
        }
    );
    if s.faults_cleared > 0 {
        println!(
            "        {} actuator fault(s) latched while settling were cleared before the gait",
            s.faults_cleared
        );
    }
    let (tmin, tmax) = s
        .string_tensions_n
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    println!(
        "        COM height {} mm, string forces {:.2} .. {:.2} N ({} strings shorter than rest length)",
        mm(s.com_height_m),
        tmin,
        tmax,
        s.slack_strings
    );
    println!();
    print_metrics(m, p);
    if let Some(r) = &o.rolling {
        print_rolling(m, r, setup.profile);
    } else {
        println!();
        println!("{}", verdict(m, p));
    }
    if o.lockstep.commands_rejected > 0 {
        println!(
            "note: the plant refused {} commands",
            o.lockstep.commands_rejected
        );
    }
}

/// The rolling gait's lines after the metrics table (`demo` prints the same): progress along
/// the heading, the gait's limits, its counters and odometry, and every completed action.
pub fn print_rolling(m: &LocomotionMetrics, r: &RollingReport, profile: Profile) {
    row(
        &format!("along heading {:.0} deg (m)", r.heading_deg),
        format!("{:.3}", m.along_heading_m),
        "-".into(),
    );
    println!();
    println!(
        "rolling gait: {} window {:.2} s (peak bar speed {:.1} mm/s; actuator limit {:.0} mm/s, controller rate limit {:.0} mm/s){}",
        profile.name().to_uppercase(),
        r.window_s,
        r.peak_bar_speed_m_s * 1e3,
        r.actuator_speed_limit_m_s * 1e3,
        r.controller_rate_limit_m_s * 1e3,
        match (r.early_retract, r.overlap) {
            (true, true) => ", early retraction, overlapping actions",
            (true, false) => ", early retraction",
            (false, true) => ", overlapping actions",
            (false, false) => "",
        }
    );
    println!(
        "  {} action{}: {} tips confirmed onto the predicted face, {} onto another face, {} missed; odometry ({:.3}, {:.3}) m",
        r.actions,
        if r.actions == 1 { "" } else { "s" },
        r.confirmed,
        r.unexpected,
        r.missed,
        r.position_estimate_m[0],
        r.position_estimate_m[1]
    );
    for e in &r.events {
        println!(
            "  {:>6.1} s  {:<6} {} -> {} (predicted {}) {}",
            e.t_s, e.bars, e.start, e.sensed, e.expected, e.result
        );
    }
}

/// One row of the metrics table: name, measured value, the paper's value.
fn row(name: &str, v: String, paper: String) {
    println!("  {name:<34} {v:>12} {paper:>12}");
}

/// The metrics table (section 3.2, measured beside the paper's claims); `demo` prints the same.
pub fn print_metrics(m: &LocomotionMetrics, p: &PaperClaims) {
    println!(
        "  {:<34} {:>12} {:>12}",
        "metric (section 3.2)", "measured", "paper"
    );
    row(
        "net COM displacement (m)",
        format!("{:.4}", m.distance_m),
        format!("{:.4}", p.distance_m),
    );
    row(
        "direction (deg from +x)",
        format!("{:.1}", m.direction_deg),
        "-".into(),
    );
    row(
        "path length (m)",
        format!("{:.3}", m.path_length_m),
        format!("{:.4}", p.distance_m),
    );
    row(
        "mean speed (m/s)",
        format!("{:.5}", m.mean_speed_m_s),
        format!("{:.4}", p.mean_speed_m_s),
    );
    row(
        &format!("speed (BL/s, BL = 2R = {:.4} m)", m.body_length_m),
        format!("{:.4}", m.body_lengths_per_s),
        format!("{:.3}", p.body_lengths_per_s),
    );
    row(
        "speed (bar lengths/s)",
        format!("{:.4}", m.bar_lengths_per_s),
        format!("{:.4}", p.bar_lengths_per_s),
    );
    row(
        "total actuator stroke (m)",
        format!("{:.3}", m.total_stroke_m),
        format!("{:.2}", p.total_stroke_m),
    );
    row(
        "stroke per distance (m/m)",
        spd_text(m.stroke_per_distance),
        format!("{:.3}", p.stroke_per_distance),
    );
    row(
        "tip-overs (resting-face changes)",
        m.tip_overs.to_string(),
        "-".into(),
    );
    row(
        "peak contact force (N)",
        format!("{:.1}", m.peak_contact_force_n),
        "-".into(),
    );
    row(
        "peak string tension (N)",
        format!("{:.1}", m.peak_string_tension_n),
        "-".into(),
    );
    row(
        "peak actuator force (N)",
        format!("{:.1}", m.peak_actuator_force_n),
        "-".into(),
    );
    row(
        "lateral drift, max / final (m)",
        format!(
            "{:.3}/{:.3}",
            m.lateral_drift_max_m, m.lateral_drift_final_m
        ),
        "-".into(),
    );
}

/// Runs `sixbar simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let setup = Setup::from_args(&args)?;
    if args.ensemble {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let e = super::ensemble::run_ensemble(&setup, threads)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&e)?);
        } else {
            super::ensemble::print(&e, &setup);
        }
        let faults = e.faults();
        if !faults.is_empty() {
            return Err(super::demo::EndedFaulted {
                state: format!(
                    "Fault, in {} of {} members ({})",
                    faults.len(),
                    e.members.len(),
                    faults.join("; ")
                ),
            }
            .into());
        }
        return Ok(());
    }
    let o = simulate(
        &setup,
        if args.bench {
            None
        } else {
            args.out.as_deref()
        },
        args.record.as_deref(),
    )?;
    if args.bench {
        let sim_s = o.lockstep.periods as f64 * setup.plant.control_period_us as f64 * 1e-6;
        let steps_per_s = o.physics_steps as f64 / o.wall_s;
        let rtf = sim_s / o.wall_s;
        // the physics alone, same run, no controller, no recording
        let mut plant =
            Plant::new(setup.robot.clone(), setup.plant).map_err(|e| anyhow::anyhow!("{e}"))?;
        plant.settle();
        let gait = setup.gait;
        let t0 = Instant::now();
        let periods = o.lockstep.periods;
        for i in 0..periods {
            let t = i * setup.plant.control_period_us;
            let l = match gait.at(t) {
                sixbar_control::GaitStep::Continue {
                    target_length_m, ..
                }
                | sixbar_control::GaitStep::Finished { target_length_m } => target_length_m,
                sixbar_control::GaitStep::Fault(_) => break,
            };
            let _ = plant.apply_command(&sixbar_hal::BankCommand { target_length_m: l });
            plant.advance(setup.plant.control_period_us);
        }
        let phys_s = t0.elapsed().as_secs_f64();
        if args.json {
            println!(
                "{}",
                serde_json::to_string_pretty(&serde_json::json!({
                    "simulated_s": sim_s,
                    "physics_steps": o.physics_steps,
                    "wall_s": o.wall_s,
                    "steps_per_s": steps_per_s,
                    "real_time_factor": rtf,
                    "physics_only_wall_s": phys_s,
                    "physics_only_real_time_factor": sim_s / phys_s,
                    "dt_s": setup.plant.dt_s,
                }))?
            );
        } else {
            println!(
                "sixbar simulate --bench: {:.1} s of {} in lockstep, physics step {} ms ({} steps)",
                sim_s,
                o.gait,
                setup.plant.dt_s * 1e3,
                o.physics_steps
            );
            println!(
                "  full loop (readings, controller, plant, metrics): {:.3} s wall, {:.0} steps/s, {:.0}x real time",
                o.wall_s, steps_per_s, rtf
            );
            println!(
                "  physics alone (same commands, no sensors, no metrics): {:.3} s wall, {:.0}x real time",
                phys_s,
                sim_s / phys_s
            );
            println!(
                "  limit: the dense implicit solve of each step (24 string-damping rows, contacts and friction in"
            );
            println!(
                "  one ~33-row Cholesky factorization, sliding friction by Woodbury); one core, deterministic, no"
            );
            println!(
                "  threads (docs/benchmarks.md: what limits it, and MuJoCo on the same model)."
            );
        }
        return ended(&o);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&o)?);
    } else {
        print_table(&o, &setup);
        if let Some(p) = &args.out {
            println!(
                "trajectory: {} ({} rows, every {} ms)",
                p.display(),
                o.csv_rows,
                setup.every_us as f64 / 1e3
            );
        }
    }
    ended(&o)
}

/// A run whose controller faulted is reported like any other, and then ends as an error: exit
/// 3 ([`EndedFaulted`], as `sixbar demo` and the firmware), or 2 for a diverged plant, whose
/// results end where it diverged.
fn ended(o: &Outcome) -> anyhow::Result<()> {
    match &o.fault {
        None => Ok(()),
        Some(f) if o.diverged => bail!("{f}; the results above are of the run up to there"),
        Some(f) => Err(super::demo::EndedFaulted {
            state: format!("{} after the {f}", o.controller_state),
        }
        .into()),
    }
}

#[cfg(test)]
mod tests {
    use super::spd_text;

    #[test]
    fn a_robot_that_did_not_move_has_no_stroke_per_distance() {
        assert_eq!(spd_text(8.0123), "8.01");
        assert_eq!(spd_text(f64::INFINITY), "undefined (no net displacement)");
        assert_eq!(spd_text(f64::NAN), "undefined (no net displacement)");
    }
}
