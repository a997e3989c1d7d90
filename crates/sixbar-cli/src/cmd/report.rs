//! `sixbar report RUN.log --out DIR`: the paper's figures (PNG), the section 3.2 metrics
//! (`metrics.md`) and an animation of the robot rolling (`animation.gif`) from a recorded run.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use sixbar_record::report::{
    AnimationOptions, FIGURES, render_figures, render_gif, render_snapshots, slowest_speedup,
    write_metrics,
};
use sixbar_record::run::Record;
use sixbar_record::series::RunSeries;
use sixbar_record::{OnDamage, read_log};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `sixbar report`.
#[derive(clap::Args)]
pub struct Args {
    /// A log written by `sixbar simulate --record` or `sixbar demo --record`.
    #[arg(value_name = "RUN.log")]
    log: PathBuf,
    /// Directory for the figures, metrics.md and animation.gif (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Do not render the animation (the slowest part).
    #[arg(long)]
    no_animation: bool,
    /// Simulated seconds per second of animation; at least `--fps` x the telemetry interval
    /// (0.1 at 10 fps with telemetry every 10 ms), else there are no frames to show.
    #[arg(long, default_value_t = 2.0, value_name = "FACTOR")]
    speedup: f64,
    /// Frames per second of the animation (on average: GIF delays are whole centiseconds).
    #[arg(long, default_value_t = 10, value_name = "FPS")]
    fps: u32,
    /// Size of the animation (pixels).
    #[arg(long, default_value = "640x400", value_name = "WxH", value_parser = parse_size)]
    gif_size: (u32, u32),
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WIDTHxHEIGHT between 160x100 and 1920x1200, got `{s}`");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h) = (
        w.trim().parse::<u32>().map_err(|_| bad())?,
        h.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if !(160..=1920).contains(&w) || !(100..=1200).contains(&h) {
        return Err(bad());
    }
    Ok((w, h))
}

/// A number with three significant digits and no trailing zeros (`0.1`, `2`, `0.333`).
struct Sig3(f64);

impl std::fmt::Display for Sig3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() {
            return write!(f, "{v}");
        }
        let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        f.write_str(s)
    }
}

/// A progress bar on a terminal, nothing otherwise.
fn progress(total: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template("{msg:>12} [{bar:40}] {pos}/{len} {elapsed}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_owned());
    bar
}

/// Runs `sixbar report`.
pub fn run(args: Args) -> anyhow::Result<()> {
    super::check_out_dir("--out", &args.out)?;
    anyhow::ensure!(
        args.speedup.is_finite() && args.speedup > 0.0,
        "--speedup must be a positive number"
    );
    anyhow::ensure!(
        (1..=50).contains(&args.fps),
        "--fps must be between 1 and 50"
    );
    let log = read_log::<Record>(&args.log, OnDamage::Stop)
        .with_context(|| format!("reading {}", args.log.display()))?;
    if let Some(p) = log.problems() {
        eprintln!(
            "warning: {}: {p}; reporting the {} records it holds",
            args.log.display(),
            log.records.len()
        );
    }
    let series = RunSeries::from_log(&log);
    if let Some(note) = series.inconsistencies() {
        eprintln!(
            "warning: {}: {note}: the figures and metrics below are not to be trusted \
             (`sixbar export` shows the frames as they are)",
            args.log.display()
        );
    }
    if !args.no_animation
        && let Some(slowest) = slowest_speedup(&series.telemetry, args.fps)
        && args.speedup < slowest * (1.0 - 1e-9)
    {
        anyhow::bail!(
            "--speedup {} is slower than the recorded telemetry gives at {} fps: with a \
             telemetry frame every {} s of the run, the slowest is --speedup {} (or \
             lower --fps)",
            args.speedup,
            args.fps,
            Sig3(slowest / f64::from(args.fps)),
            Sig3(slowest)
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;

    let bar = progress(FIGURES.len() as u64, "figures");
    let mut files = render_figures(&series, &args.out, &mut |done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();

    let options = AnimationOptions {
        speedup: args.speedup,
        fps: args.fps,
        size: args.gif_size,
        ..AnimationOptions::default()
    };
    if !series.telemetry.is_empty() {
        let end_s = series.plant_s(series.telemetry.last().map_or(0, |f| f.time_us));
        let times: Vec<f64> = (0..12)
            .map(|k| 5.0 * f64::from(k))
            .filter(|&t| t <= end_s)
            .collect();
        if !times.is_empty() {
            let path = args.out.join("fig10_snapshots.png");
            render_snapshots(&series, &path, &times, 4, (800, 500), &options)?;
            files.push(path);
        }
    }
    let (metrics_path, metrics) = write_metrics(&series, &args.out)?;
    files.push(metrics_path);
    if !args.no_animation && !series.telemetry.is_empty() {
        let path = args.out.join("animation.gif");
        let bar = progress(0, "animation");
        let g = render_gif(&series, &path, &options, &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        })?;
        bar.finish_and_clear();
        // what the GIF holds: its delays are whole centiseconds
        println!(
            "animation: {} frames, {:.2} s at {:.1} fps, {}x speed",
            g.frames,
            g.duration_s,
            g.fps,
            Sig3(g.speedup)
        );
        files.push(path);
    }
    for f in &files {
        println!("wrote {}", f.display());
    }
    if let Some(m) = metrics {
        println!("{}", m.verdict());
    }
    super::IncompleteLog::check(&args.log, &log, || {
        format!(
            "the figures and metrics are of the {} records it has",
            log.records.len()
        )
    })
}
