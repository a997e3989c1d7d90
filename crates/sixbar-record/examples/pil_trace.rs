//! Makes the processor-in-the-loop trace of the Cortex-M4F rolling-gait check
//! (`scripts/check-embedded.sh`, `docs/embedded.md`) from a recorded closed-loop host run.
//!
//! ```sh
//! sixbar simulate --gait rolling --heading 45 --duration 20 --record run.log
//! cargo run -p sixbar-record --example pil_trace -- run.log rolling.trace --gait rolling --heading 45 --duration 20
//! ```
//!
//! The run log holds, for every control tick, the readings the controller was given and the
//! command it sent (`sixbar_record::capture`). This tool
//!
//! 1. checks that the log is complete (nothing lost or damaged) and is a rolling-gait run of the
//!    paper's robot, with one `Start` and then readings -> command for every tick;
//! 2. rebuilds the controller and the rolling gait from the same options as `sixbar simulate`
//!    got (`--heading`, `--window`, `--overlap`, `--full-stroke`; `trace::Scenario`) and
//!    replays the log with `sixbar_record::replay::replay_with`: every command must be
//!    reproduced bit for bit, which shows the scenario is the run's;
//! 3. encodes the readings (`trace::Encoder`, lossless), with the digest of the recorded
//!    commands and checkpoints of it every `--checkpoint-every` ticks;
//! 4. decodes the result and replays it once more through `trace::replay`, the loop the
//!    firmware runs, with a fresh controller: same digest, and the gait's counters, which go
//!    into the trace for the target to match;
//! 5. refuses a trace with fewer than `--min-tips` confirmed tip-overs (the check must exercise
//!    face sensing, confirmation and re-planning, not an idle gait), and writes it.
//!
//! The trace format lives in `firmware-sim/cortex-m/src/trace.rs`, shared with the firmware.

#[path = "../../../firmware-sim/cortex-m/src/trace.rs"]
#[allow(dead_code)] // the firmware uses parts the host does not, and the reverse
mod trace;

use sixbar_control::{Controller, OperatorCommand, RollEvent, RollingGait, TipTable};
use sixbar_hal::BankCommand;
use sixbar_model::{Robot, RobotParams};
use sixbar_msgs::OperatorCode;
use sixbar_record::replay::replay_with;
use sixbar_record::run::{Record, RunLog};
use sixbar_record::{OnDamage, read_log};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use trace::{Encoder, Expected, Scenario, Tick, Trace};

const USAGE: &str = "usage: pil_trace RUN.log OUT.trace [SIMULATE OPTIONS] [--min-tips N] \
[--checkpoint-every TICKS]
  SIMULATE OPTIONS: the options `sixbar simulate` recorded RUN.log with: --gait rolling, \
--heading DEG (default 45), --window SECONDS (default 5), --overlap, --full-stroke, --duration \
SECONDS (checked against the log); the plant-only --string-law, --rest-face and --dt are \
accepted and change nothing here. --min-tips (default 3): confirmed tip-overs the run must have; \
--checkpoint-every (default 1000): ticks between digest checkpoints";

struct Args {
    log: PathBuf,
    out: PathBuf,
    heading_deg: f64,
    window_s: f64,
    overlap: bool,
    full_stroke: bool,
    duration_s: Option<f64>,
    min_tips: u32,
    checkpoint_every: u32,
}

fn parse_args() -> Result<Args, String> {
    let mut pos = Vec::new();
    let mut a = Args {
        log: PathBuf::new(),
        out: PathBuf::new(),
        heading_deg: 45.0,
        window_s: 5.0,
        overlap: false,
        full_stroke: false,
        duration_s: None,
        min_tips: 3,
        checkpoint_every: 1000,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{s} needs a value"));
        match s.as_str() {
            "--gait" => {
                let g = value()?;
                if g != "rolling" {
                    return Err(format!("--gait {g}: a trace is of the rolling gait"));
                }
            }
            "--heading" => a.heading_deg = num(&value()?)?,
            "--window" => a.window_s = num(&value()?)?,
            "--duration" => a.duration_s = Some(num(&value()?)?),
            "--overlap" => a.overlap = true,
            "--full-stroke" => a.full_stroke = true,
            // the plant's options: other readings, the same controller
            "--string-law" | "--rest-face" | "--dt" => {
                value()?;
            }
            "--min-tips" => a.min_tips = int(&value()?)?,
            "--checkpoint-every" => a.checkpoint_every = int(&value()?)?,
            "-h" | "--help" => return Err(USAGE.into()),
            _ if s.starts_with("--") => {
                return Err(format!(
                    "{s}: not an option a trace can reproduce (the target builds the paper \
                     robot and a heading goal)\n{USAGE}"
                ));
            }
            _ => pos.push(PathBuf::from(s)),
        }
    }
    let [log, out] = <[PathBuf; 2]>::try_from(pos).map_err(|_| USAGE.to_string())?;
    if a.checkpoint_every == 0 {
        return Err("--checkpoint-every must be > 0".into());
    }
    a.log = log;
    a.out = out;
    Ok(a)
}

fn num(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("`{s}` is not a finite number"))
}

fn int(s: &str) -> Result<u32, String> {
    s.parse()
        .map_err(|_| format!("`{s}` is not a whole number"))
}

/// Seconds to whole microseconds, as `sixbar simulate` takes `--window`.
fn micros(s: f64) -> Result<u64, String> {
    let us = (s * 1e6).round();
    if !(s > 0.0 && (1.0..=1e12).contains(&us) && (us - s * 1e6).abs() <= 1e-6 * us) {
        return Err(format!(
            "--window {s} is not a positive whole number of microseconds"
        ));
    }
    Ok(us as u64)
}

/// The tick sequence of a recorded lockstep run: `Start`, then readings -> command per tick.
struct Run {
    start_us: u64,
    ticks: Vec<Tick>,
    commands: Vec<BankCommand>,
}

fn ticks_of(log: &RunLog) -> Result<Run, String> {
    let mut start_us = None;
    let mut pending = None;
    let (mut ticks, mut commands) = (Vec::new(), Vec::new());
    for (i, rec) in log.records.iter().enumerate() {
        match rec {
            Record::Operator {
                time_us,
                frame,
                accepted,
            } => {
                let start = frame.command() == Some(OperatorCode::Start) && *accepted;
                if !start || start_us.is_some() || !ticks.is_empty() {
                    return Err(format!(
                        "record {i}: the trace holds one accepted Start before the first tick, \
                         found {:?} (accepted {accepted})",
                        frame.command()
                    ));
                }
                start_us = Some(*time_us);
            }
            Record::Sensor(f) => {
                if pending.replace(f.readings()).is_some() {
                    return Err(format!("record {i}: two sensor frames without a command"));
                }
            }
            Record::Command(c) => {
                let Some(readings) = pending.take() else {
                    return Err(format!("record {i}: a command without readings"));
                };
                ticks.push(Tick {
                    now_us: c.time_us,
                    readings,
                });
                commands.push(BankCommand {
                    target_length_m: c.target_length_m,
                });
            }
            Record::Telemetry(_) => {}
            other => {
                return Err(format!(
                    "record {i}: a {} record; the trace holds lockstep ticks only",
                    other.kind()
                ));
            }
        }
    }
    let start_us = start_us.ok_or("the log has no Start command")?;
    if ticks.is_empty() {
        return Err("the log has no ticks".into());
    }
    Ok(Run {
        start_us,
        ticks,
        commands,
    })
}

fn run() -> Result<(), String> {
    let args = parse_args()?;
    let log: RunLog = read_log(&args.log, OnDamage::Stop)
        .map_err(|e| format!("reading {}: {e}", args.log.display()))?;
    if let Some(p) = log.problems() {
        return Err(format!("{}: {p}", args.log.display()));
    }
    let h = &log.header;
    if !h.gait_table.starts_with("rolling") {
        return Err(format!(
            "{}: not a rolling-gait run (gait `{}`)",
            args.log.display(),
            h.gait_table
        ));
    }
    if h.robot != RobotParams::default() {
        return Err(
            "the run used other robot parameters than the paper's; the firmware derives the \
             paper robot's tip table"
                .into(),
        );
    }
    let run = ticks_of(&log)?;
    let n = u32::try_from(run.ticks.len()).map_err(|_| "too many ticks for a trace")?;
    let scenario = Scenario {
        heading_deg: args.heading_deg,
        window_us: micros(args.window_s)?,
        early_retract: !args.full_stroke,
        overlap: args.overlap,
        period_us: h.control_period_us,
    };
    let robot = Robot::paper();
    let p = *robot.params();
    let goal = scenario.goal().ok_or("invalid --heading")?;
    let t0 = Instant::now();
    let table = TipTable::derive(&robot).map_err(|e| format!("deriving the tip table: {e}"))?;
    let derive_s = t0.elapsed().as_secs_f64();
    let gait = || {
        RollingGait::new(&table, scenario.rolling_config(&p), goal)
            .map_err(|e| format!("rolling gait: {e}"))
    };

    // 2. the scenario reproduces the recorded run (sixbar-record's own replay of the log)
    let rep = replay_with(&log, scenario.controller_config(&p), gait()?)?;
    if !rep.identical() {
        return Err(format!(
            "the options do not reproduce the recorded run (pass those `sixbar simulate` got): \
             {} of {} commands differ, first: {}",
            rep.divergent_commands,
            rep.commands,
            rep.first_divergence
                .map_or_else(|| "none compared".to_string(), |d| d.to_string())
        ));
    }

    // 3. encode
    let mut digest = sixbar_control::CommandDigest::new();
    let mut checkpoints = Vec::new();
    for c in &run.commands {
        digest.push(c);
        if digest
            .count()
            .is_multiple_of(u64::from(args.checkpoint_every))
        {
            checkpoints.push(digest.digest());
        }
    }
    if digest.digest() != rep.recorded_digest {
        return Err("internal: digest of the recorded commands differs from the replay's".into());
    }
    let mut body = Vec::new();
    let mut enc = Encoder::new(run.start_us, scenario.period_us);
    enc.encode(run.ticks.iter().copied(), &mut body);
    let assemble = |expected: &Expected| {
        let header = trace::Header {
            scenario,
            start_us: run.start_us,
            ticks: n,
            checkpoint_every: args.checkpoint_every,
            expected: *expected,
        };
        let mut out = Vec::new();
        trace::assemble(&header, &checkpoints, &body, &mut out);
        out
    };
    let mut expected = Expected {
        digest: digest.digest(),
        stats: Default::default(),
    };
    let draft = assemble(&expected);

    // 4. decode and replay through the firmware's loop, with a fresh controller
    let tr = Trace::parse(&draft).map_err(|e| format!("internal: {e}"))?;
    for (k, (a, b)) in tr.ticks().zip(&run.ticks).enumerate() {
        let a = a.map_err(|e| format!("internal: tick {k}: {e}"))?;
        let bits = |t: &Tick| {
            let r = &t.readings;
            let mut v: Vec<u64> = vec![t.now_us, r.time_us, u64::from(r.ground_contact)];
            for x in &r.actuators {
                v.extend([x.length_m.to_bits(), x.force_n.to_bits()].map(u64::from));
                v.push(u64::from(x.status.0));
            }
            let imu = &r.imu;
            v.extend(imu.orientation_wxyz.map(|x| u64::from(x.to_bits())));
            v.extend(imu.angular_rate_rad_s.map(|x| u64::from(x.to_bits())));
            v.extend(imu.specific_force_m_s2.map(|x| u64::from(x.to_bits())));
            v
        };
        if bits(&a) != bits(b) {
            return Err(format!("internal: tick {k} does not round-trip"));
        }
    }
    let mut ctrl = Controller::new(scenario.controller_config(&p), gait()?)
        .map_err(|e| format!("controller: {e}"))?;
    ctrl.handle(tr.header.start_us, OperatorCommand::Start)
        .map_err(|e| format!("Start refused: {e}"))?;
    let mut events: Vec<RollEvent> = Vec::new();
    let replayed = trace::replay(&tr, |now, r| {
        let out = ctrl.tick(now, Ok(r));
        if let Some(e) = ctrl.gait().last_event()
            && events.last() != Some(&e)
        {
            events.push(e);
        }
        out.command
    })
    .map_err(|e| format!("host replay of the trace: {e}"))?;
    if replayed.digest.digest() != expected.digest || replayed.ticks != u64::from(n) {
        return Err("internal: the host replay of the trace differs from the run".into());
    }
    expected.stats = ctrl.gait().stats();
    let bytes = assemble(&expected);
    Trace::parse(&bytes).map_err(|e| format!("internal: {e}"))?;

    // 5. enough tips?
    let st = expected.stats;
    let t_s = |us: u64| us.saturating_sub(run.start_us) as f64 * 1e-6;
    let duration_s = t_s(run.ticks.last().map_or(0, |t| t.now_us));
    for e in &events {
        println!("pil-trace: event {}", trace::EventLine(e));
    }
    if let Some(d) = args.duration_s
        && duration_s + 1e-3 < d
    {
        return Err(format!(
            "the log covers {duration_s:.3} s from Start, less than --duration {d}"
        ));
    }
    if st.confirmed < args.min_tips {
        return Err(format!(
            "only {} confirmed tip-overs in {duration_s:.1} s of run (need {}): record a \
             longer run",
            st.confirmed, args.min_tips
        ));
    }
    std::fs::write(&args.out, &bytes)
        .map_err(|e| format!("writing {}: {e}", args.out.display()))?;
    // the fields of BankReadings packed (time 8, 22 f32, 6 status bytes, contact 2) + tick time
    let packed = 8 + 22 * 4 + 6 + 2 + 8;
    println!(
        "pil-trace: {} ticks ({duration_s:.3} s from Start at {} us), {} bytes ({} body, {:.1} \
         bytes/tick; packed readings {packed} bytes/tick = {} bytes)",
        n,
        run.start_us,
        bytes.len(),
        body.len(),
        body.len() as f64 / f64::from(n),
        packed * run.ticks.len()
    );
    println!(
        "pil-trace: scenario heading {} deg, window {} us, early retraction {}, overlap {}, \
         period {} us",
        scenario.heading_deg,
        scenario.window_us,
        scenario.early_retract,
        scenario.overlap,
        scenario.period_us
    );
    println!(
        "pil-trace: host digest fnv1a64={:#018x} ticks={} ({} checkpoints every {} ticks; \
         sixbar-record replay of the log: {} of {} commands identical)",
        expected.digest,
        n,
        checkpoints.len(),
        args.checkpoint_every,
        rep.identical,
        rep.commands
    );
    println!(
        "pil-trace: host gait actions={} confirmed={} unexpected={} missed={} \
         early-retractions={} overlaps={}",
        st.actions, st.confirmed, st.unexpected, st.missed, st.early_retractions, st.overlaps
    );
    println!(
        "pil-trace: host TipTable::derive {:.1} ms; wrote {}",
        derive_s * 1e3,
        args.out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pil_trace: {e}");
            ExitCode::FAILURE
        }
    }
}
