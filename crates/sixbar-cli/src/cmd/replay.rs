//! `sixbar replay RUN.log`: feeds the recorded readings back into the controller and checks
//! that it produces the recorded commands bit for bit (a determinism regression check).

use anyhow::{Context, bail};
use sixbar_record::replay::replay;
use sixbar_record::run::Record;
use sixbar_record::{OnDamage, read_log};
use std::path::PathBuf;

/// Arguments of `sixbar replay`.
#[derive(clap::Args)]
pub struct Args {
    /// A log written by `sixbar simulate --record` or `sixbar demo --record`.
    #[arg(value_name = "RUN.log")]
    log: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `sixbar replay`: exit status 0 when every command of a whole log is reproduced, 2 at a
/// difference (or any error), 4 when every command it holds is reproduced but the log is
/// damaged, lost records or does not end cleanly (`super::EXIT_INCOMPLETE_LOG`).
pub fn run(args: Args) -> anyhow::Result<()> {
    let log = read_log::<Record>(&args.log, OnDamage::Stop)
        .with_context(|| format!("reading {}", args.log.display()))?;
    let problems = log.problems();
    if let Some(p) = &problems {
        eprintln!(
            "warning: {}: {p}; replaying the {} records it holds",
            args.log.display(),
            log.records.len()
        );
    }
    let report = replay(&log)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("replaying {}", args.log.display()))?;
    if args.json {
        let v = serde_json::json!({
            "log": args.log,
            "commands": report.commands,
            "identical": report.identical,
            "divergent_commands": report.divergent_commands,
            "operators": report.operators,
            "paired_by_sequence": report.paired_by_sequence,
            "without_readings": report.without_readings,
            "recorded_digest": format!("{:#018x}", report.recorded_digest),
            "replayed_digest": format!("{:#018x}", report.replayed_digest),
            "first_divergence": report.first_divergence.as_ref().map(ToString::to_string),
            "log_problems": problems,
            // the whole run: read to a clean end, nothing damaged or lost (else exit status 4)
            "complete": log.is_complete(),
            "bit_identical": report.identical(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "replayed {} commands and {} operator commands from {} ({} {})",
            report.commands,
            report.operators,
            args.log.display(),
            log.header.source,
            log.header.tool
        );
        println!(
            "  identical: {} of {}; command digest recorded {:#018x}, replayed {:#018x}",
            report.identical, report.commands, report.recorded_digest, report.replayed_digest
        );
        if report.paired_by_sequence > 0 || report.without_readings > 0 {
            println!(
                "  readings paired by sequence number: {}; commands without recorded readings: {}",
                report.paired_by_sequence, report.without_readings
            );
        }
    }
    if report.commands == 0 {
        bail!("{} has no recorded commands to replay", args.log.display());
    }
    match &report.first_divergence {
        None => {
            if !args.json {
                println!(
                    "  bit-identical: the controller reproduces the {}recording exactly",
                    if log.is_complete() {
                        ""
                    } else {
                        "readable part of the "
                    }
                );
            }
            super::IncompleteLog::check(&args.log, &log, || {
                format!(
                    "the {} commands it holds replay bit for bit",
                    report.commands
                )
            })
        }
        Some(d) => bail!(
            "replay diverged ({} of {} commands differ); first at {d}",
            report.divergent_commands,
            report.commands
        ),
    }
}
