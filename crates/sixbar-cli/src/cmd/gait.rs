//! `sixbar gait`: the gait controller against ideal mock actuators, one row per control tick.
//!
//! Runs [`sixbar_control::run_on_mock`] (the same reference run as the Cortex-M firmware):
//! `Start` at t = 0, one tick every `--dt` until the controller is `Ready` again, and records
//! every tick of the gait (t = 0 .. end inclusive) as `t,L1,...,L6` (seconds, metres).

use anyhow::{Context, bail};
use serde::ser::{Serialize, SerializeSeq, Serializer};
use sixbar_control::{Controller, ControllerConfig, RunReport, run_on_mock};
use sixbar_firmware::options::{GaitArgs, Stroke, controller_config, micros};
use sixbar_hal::BAR_COUNT;
use sixbar_hal::mock::MockBank;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

/// Arguments of `sixbar gait`.
#[derive(clap::Args)]
#[command(mut_arg("gait", |a| a.help(
    "Gait table in the paper's `+ - 0` form (rows `L1 + - 0 ...`); default: Table 4. (The \
     closed-loop rolling gait needs a plant: `sixbar simulate --gait rolling`.)"
)))]
pub struct Args {
    /// Control period (seconds, a whole number of microseconds).
    #[arg(long, default_value_t = 0.001, value_name = "SECONDS")]
    dt: f64,
    /// Write `t,L1,L2,L3,L4,L5,L6` per tick to this CSV file (header line first).
    #[arg(long, value_name = "PATH")]
    csv: Option<PathBuf>,
    /// Print the same table as JSON to stdout.
    #[arg(long, conflicts_with = "digest")]
    json: bool,
    /// Print the FNV-1a digest of all commanded lengths and the number of ticks
    /// (`fnv1a64=0x... ticks=N`), to compare with the Cortex-M build.
    #[arg(long)]
    digest: bool,
    /// The gait table (a file, or Table 4), its windows, profile and rate limit: the options
    /// of `sixbar simulate` and the firmware (`sixbar_firmware::options`).
    #[command(flatten)]
    gait: GaitArgs,
}

/// `t` as exact decimal seconds from integer microseconds.
fn seconds(us: u64) -> String {
    format!("{}.{:06}", us / 1_000_000, us % 1_000_000)
}

struct Row {
    t_us: u64,
    lengths_m: [f32; BAR_COUNT],
}

impl Serialize for Row {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(1 + BAR_COUNT))?;
        seq.serialize_element(&(self.t_us as f64 / 1e6))?;
        for l in &self.lengths_m {
            seq.serialize_element(l)?;
        }
        seq.end()
    }
}

#[derive(serde::Serialize)]
struct JsonOut<'a> {
    gait: &'a str,
    profile: &'static str,
    dt_s: f64,
    window_s: f64,
    columns: [&'static str; 1 + BAR_COUNT],
    rows: &'a [Row],
    ticks: u64,
    digest: String,
}

const HEADER: &str = "t,L1,L2,L3,L4,L5,L6";
const COLUMNS: [&str; 1 + BAR_COUNT] = ["t", "L1", "L2", "L3", "L4", "L5", "L6"];

/// Runs `sixbar gait`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dt_us = micros("dt", args.dt)?;
    if args.gait.is_rolling() {
        bail!(
            "`sixbar gait` plays timetables on ideal actuators; the rolling gait needs a plant \
             that rolls: `sixbar simulate --gait rolling` or `sixbar demo --gait rolling`"
        );
    }
    let defaults = ControllerConfig::default();
    let stroke = Stroke {
        retracted_m: defaults.min_length_m,
        extended_m: defaults.max_length_m,
    };
    let window_us = args.gait.window_us()?;
    if dt_us > window_us {
        bail!(
            "--dt {} s is longer than one gait window ({} s): the STEP profile would not be \
             sampled even once per window",
            args.dt,
            window_us as f64 * 1e-6
        );
    }
    let (gait, gait_name) = args.gait.timetable(stroke)?;
    let schedule = *gait.schedule();
    let config = ControllerConfig {
        sensor_timeout_us: defaults.sensor_timeout_us.max(dt_us.saturating_mul(3)),
        ..controller_config(stroke, dt_us, args.gait.max_rate)
    };
    let mut ctrl = Controller::new(config, gait)
        .map_err(|e| anyhow::anyhow!("controller configuration: {e}"))?;
    let mut bank = MockBank::new(config.min_length_m, config.max_length_m);

    let mut csv = match &args.csv {
        Some(p) => {
            let f =
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
            let mut w = BufWriter::new(f);
            writeln!(w, "{HEADER}")?;
            Some(w)
        }
        None => None,
    };
    let mut rows: Vec<Row> = Vec::new();
    let mut io_error: Option<std::io::Error> = None;
    let mut peak_speed_m_per_s = 0.0f64;
    let mut prev: Option<[f32; BAR_COUNT]> = None;
    // homing + gait + stop with margin: the run ends when the controller is Ready again
    let gait_ticks = schedule.duration_us() / dt_us + 1;
    let max_ticks = gait_ticks.saturating_mul(2).saturating_add(100_000);
    let report: RunReport = run_on_mock(&mut ctrl, &mut bank, dt_us, max_ticks, |t_us, cmd| {
        let l = cmd.target_length_m;
        if let Some(p) = prev {
            for (a, b) in l.iter().zip(p) {
                peak_speed_m_per_s =
                    peak_speed_m_per_s.max(f64::from((a - b).abs()) / (dt_us as f64 * 1e-6));
            }
        }
        prev = Some(l);
        if let Some(w) = csv.as_mut()
            && io_error.is_none()
        {
            let r = writeln!(
                w,
                "{},{},{},{},{},{},{}",
                seconds(t_us),
                l[0],
                l[1],
                l[2],
                l[3],
                l[4],
                l[5]
            );
            if let Err(e) = r {
                io_error = Some(e);
            }
        }
        if args.json {
            rows.push(Row { t_us, lengths_m: l });
        }
    })
    .map_err(|e| anyhow::anyhow!("gait run failed: {e}"))?;
    let csv_path = || {
        args.csv
            .as_deref()
            .map_or("the CSV".into(), |p| p.display().to_string())
    };
    if let Some(e) = io_error {
        return Err(e).with_context(|| format!("writing {}", csv_path()));
    }
    if let Some(mut w) = csv {
        w.flush()
            .with_context(|| format!("writing {}", csv_path()))?;
    }

    let digest = format!("{:#018x}", report.digest.digest());
    let ticks = report.digest.count();
    if args.json {
        let out = JsonOut {
            gait: &gait_name,
            profile: args.gait.profile.name(),
            dt_s: dt_us as f64 / 1e6,
            window_s: window_us as f64 / 1e6,
            columns: COLUMNS,
            rows: &rows,
            ticks,
            digest,
        };
        let stdout = std::io::stdout();
        let mut w = BufWriter::new(stdout.lock());
        serde_json::to_writer(&mut w, &out)?;
        writeln!(w)?;
        w.flush()?;
    } else if args.digest {
        println!("fnv1a64={digest} ticks={ticks}");
    } else {
        println!(
            "{gait_name}: {} windows x {} s, profile {}, dt {} s",
            schedule.len(),
            window_us as f64 / 1e6,
            args.gait.profile,
            dt_us as f64 / 1e6
        );
        println!(
            "  gait ticks        {ticks} (t = 0 .. {} s)",
            seconds(schedule.duration_us())
        );
        println!(
            "  controller ticks  {} (homing and stop included), final state {}",
            report.ticks, report.state
        );
        println!(
            "  peak speed        {:.2} mm/s (rate limit {:.1} mm/s)",
            peak_speed_m_per_s * 1e3,
            config.max_rate_m_per_s * 1e3
        );
        println!(
            "  limited ticks     {} by rate, {} by stroke",
            report.rate_limited_ticks, report.stroke_limited_ticks
        );
        println!("  digest            fnv1a64={digest}");
        if let Some(p) = &args.csv {
            println!("  wrote             {}", p.display());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_are_exact() {
        assert_eq!(seconds(0), "0.000000");
        assert_eq!(seconds(1_000), "0.001000");
        assert_eq!(seconds(60_000_000), "60.000000");
        assert_eq!(seconds(12_345_678), "12.345678");
    }
}
