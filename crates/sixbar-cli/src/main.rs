//! `sixbar`: the command line of the sixbar SIL stack. One module per subcommand in `cmd/`.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Software-in-the-loop stack for a six-bar tensegrity robot driven by bar-length modulation.
#[derive(Parser)]
#[command(name = "sixbar", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the robot model: nodes, bars, strings, parameters (paper section 2, Tables 1-3).
    Model(cmd::model::Args),
    /// Run the gait controller against ideal mock actuators and print/write commanded lengths.
    Gait(cmd::gait::Args),
    /// Run controller and plant in one process (lockstep) and report locomotion metrics.
    Simulate(cmd::simulate::Args),
    /// Run the plant process: the simulator behind iceoryx2 services.
    Plant(cmd::plant::Args),
    /// Run the firmware process: the controller against the plant over iceoryx2 (the same as
    /// the `sixbar-firmware` binary; `sixbar demo` runs it).
    Firmware(sixbar_firmware::Args),
    /// The SIL demo: start plant and firmware processes over iceoryx2 and run the gait.
    ///
    /// It takes `sixbar simulate`'s run options except `--bench` and `--ensemble`, which
    /// measure or repeat the in-process loop (refused here, hidden from this help).
    #[command(
        mut_arg("bench", |a| a.hide(true)),
        mut_arg("ensemble", |a| a.hide(true))
    )]
    Demo(cmd::demo::Args),
    /// Send an operator command to a running instance.
    Ctl(cmd::ctl::Args),
    /// Latency benchmarks: controller cost, round trips, baselines, real-time loop.
    Bench(cmd::bench::Args),
    /// Replay a recorded run through the controller and check its commands bit for bit.
    Replay(cmd::replay::Args),
    /// Export a recorded run as CSV tables.
    Export(cmd::export::Args),
    /// Render the paper's figures and metrics from a recorded run.
    Report(cmd::report::Args),
}

fn main() -> ExitCode {
    sixbar_firmware::exit_cleanly_on_stdout_failure(2, || run(Cli::parse()))
}

fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Model(a) => cmd::model::run(a),
        Command::Gait(a) => cmd::gait::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Plant(a) => cmd::plant::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Ctl(a) => cmd::ctl::run(a),
        Command::Firmware(a) => return sixbar_firmware::main_with(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Report(a) => cmd::report::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.is::<cmd::demo::EndedFaulted>() {
                ExitCode::from(sixbar_firmware::EXIT_FAULTED)
            } else if e.is::<cmd::IncompleteLog>() {
                ExitCode::from(cmd::EXIT_INCOMPLETE_LOG)
            } else if e.is::<cmd::ctl::Unconfirmed>() {
                // the firmware may well be fine, only slow: not a refusal (2)
                ExitCode::FAILURE
            } else {
                ExitCode::from(2)
            }
        }
    }
}
