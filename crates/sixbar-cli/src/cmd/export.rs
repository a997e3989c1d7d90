//! `sixbar export RUN.log --csv DIR`: the frames of a recorded run as CSV tables.

use anyhow::Context;
use sixbar_record::export::export_csv;
use sixbar_record::run::Record;
use sixbar_record::series::RunSeries;
use sixbar_record::{OnDamage, read_log};
use std::path::PathBuf;

/// Arguments of `sixbar export`.
#[derive(clap::Args)]
pub struct Args {
    /// A log written by `sixbar simulate --record` or `sixbar demo --record`.
    #[arg(value_name = "RUN.log")]
    log: PathBuf,
    /// Directory for the tables (created if missing): header.json, commands.csv, sensors.csv,
    /// telemetry.csv, operators.csv, sensor_faults.csv, command_faults.csv.
    #[arg(long, value_name = "DIR")]
    csv: PathBuf,
    /// Skip damaged frames and export everything readable after them (default: stop at the
    /// first damage).
    #[arg(long)]
    skip_damaged: bool,
}

/// Runs `sixbar export`.
pub fn run(args: Args) -> anyhow::Result<()> {
    super::check_out_dir("--csv", &args.csv)?;
    let on_damage = if args.skip_damaged {
        OnDamage::Skip
    } else {
        OnDamage::Stop
    };
    let log = read_log::<Record>(&args.log, on_damage)
        .with_context(|| format!("reading {}", args.log.display()))?;
    if let Some(p) = log.problems() {
        eprintln!("warning: {}: {p}", args.log.display());
    }
    let series = RunSeries::from_log(&log);
    let tables = export_csv(&series, &args.csv)
        .with_context(|| format!("writing CSV tables to {}", args.csv.display()))?;
    for t in &tables {
        println!("{:>8} rows  {}", t.rows, t.path.display());
    }
    super::IncompleteLog::check(&args.log, &log, || {
        format!(
            "the tables in {} hold the {} records it has",
            args.csv.display(),
            log.records.len()
        )
    })
}
