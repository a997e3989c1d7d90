//! Your own controller against the simulated robot: drives `sixbar plant` through the HAL bank
//! the firmware uses ([`IpcBank`](sixbar_ipc::bank::IpcBank)). It extends bar L6 by 40 mm in
//! 2 s, holds it for 1 s, retracts it in 2 s, and ends with a `Hold` command.
//!
//! ```text
//! sixbar plant --once --out run.csv                    # terminal 1 (lockstep: time waits)
//! cargo run -p sixbar-ipc --example own_controller     # terminal 2
//! ```
//! `--instance NAME` and `--prefix PREFIX` (default `$SIXBAR_IOX2_PREFIX`) choose the plant,
//! as for `sixbar plant`. `docs/protocol.md` has the rules the bank follows for you.

use sixbar_ipc::bank::{BankOptions, FirmwarePorts};
use sixbar_ipc::{ActuatorBank, BankCommand, IpcConfig, cleanup::termination_flag};
use sixbar_msgs::{ControllerFault, ControllerStateCode};
use std::sync::atomic::Ordering;
use std::time::Duration;

/// L6's target at `t_s` seconds into the run, from its length `home_m` at the start (metres).
fn l6_target_m(home_m: f32, t_s: f64) -> f32 {
    let out = match t_s {
        t if t < 2.0 => t / 2.0,
        t if t < 3.0 => 1.0,
        t if t < 5.0 => (5.0 - t) / 2.0,
        _ => 0.0,
    };
    home_m + (0.040 * out) as f32
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // the sentence, as the firmware writes it ("the plant's bars stroke ...")
            eprintln!("own_controller: error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut instance, mut prefix) = ("default".to_string(), None);
    while let Some(flag) = args.next() {
        match (flag.as_str(), args.next()) {
            ("--instance", Some(v)) => instance = v,
            ("--prefix", Some(v)) => prefix = Some(v),
            _ => return Err("usage: own_controller [--instance NAME] [--prefix PREFIX]".into()),
        }
    }
    let stop = termination_flag()?;
    // the command publisher (refused if another controller has one), the sensor subscriber
    let ports = FirmwarePorts::open(&IpcConfig::from_args(&instance, prefix.as_deref())?)?;
    // lockstep, 1 ms period, the paper's stroke (0.18-0.26 m): what `sixbar plant` runs
    let mut bank = ports.bank(BankOptions {
        answer_timeout: Duration::from_secs(1),
        ..BankOptions::default()
    })?;
    // the plant's newest frame; the sequence numbers continue from those it has seen. connect
    // also checks the period, stroke and clock above against the plant's configuration
    // (`IpcError::Mismatch` names what differs; `bank.plant_info()` has the plant's values)
    let first = bank.connect(Duration::from_secs(10), &stop)?;
    let home = first.length_m;
    let mut readings = bank.read()?;
    let start_us = readings.time_us;
    let mut target = home;
    for tick in 0..5_000 {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        target[5] = l6_target_m(home[5], (readings.time_us - start_us) as f64 / 1e6);
        // observers (`sixbar ctl status`) see this state; `gait: true` starts the plant's
        // recording (CSV, metrics) at the first such command
        bank.set_controller_state(ControllerStateCode::Running, ControllerFault::None, true);
        bank.set_stamp(tick, readings.time_us);
        bank.command(&BankCommand {
            target_length_m: target,
        })?;
        // lockstep: the plant advances one period and answers this command
        readings = bank.read()?;
    }
    // the plant brakes and (`--once`) ends; wait for it to have read the Hold before leaving
    let acknowledged = bank.send_hold_and_wait(Duration::from_millis(200))?;
    println!(
        "L6 {:.4} m after {:.3} s; Hold acknowledged: {acknowledged}; {:?}",
        readings.actuators[5].length_m,
        (readings.time_us - start_us) as f64 / 1e6,
        bank.stats()
    );
    Ok(())
}
