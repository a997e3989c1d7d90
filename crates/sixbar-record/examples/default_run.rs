//! Records the default run (the paper's robot, plant and Table 4 gait in lockstep, the loop of
//! `sixbar simulate`) to a log, for `sixbar replay`, `export` and `report`:
//!
//! ```text
//! cargo run --release -p sixbar-record --example default_run -- run.log [SECONDS]
//! ```

use sixbar_control::{Controller, ControllerConfig, OperatorCommand, TimetableGait};
use sixbar_plant::{Plant, PlantConfig, run_lockstep};
use sixbar_record::capture::{RunCapture, run_header};
use std::convert::Infallible;
use std::process::ExitCode;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (Some(path), seconds) = (args.next(), args.next()) else {
        eprintln!("usage: default_run RUN.log [SECONDS (default 62: the 60 s gait and the stop)]");
        return ExitCode::from(2);
    };
    let seconds = match seconds.map(|s| s.parse::<f64>()) {
        None => 62.0,
        Some(Ok(s)) if s.is_finite() && s > 0.0 => s,
        Some(_) => {
            eprintln!("SECONDS must be a positive number");
            return ExitCode::from(2);
        }
    };
    match record(&path, seconds) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let mut msg = e.to_string();
            let mut source = e.source();
            while let Some(s) = source {
                msg = format!("{msg}: {s}");
                source = s.source();
            }
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn record(path: &str, seconds: f64) -> Result<(), Box<dyn std::error::Error>> {
    let robot = sixbar_model::Robot::paper();
    let (plant_cfg, ctrl_cfg, gait) = (
        PlantConfig::default(),
        ControllerConfig::default(),
        TimetableGait::paper(),
    );
    let mut plant = Plant::new(robot.clone(), plant_cfg)?;
    let settled = plant.settle();
    let mut ctrl = Controller::new(ctrl_cfg, gait).map_err(|e| format!("controller: {e}"))?;
    let header = run_header(
        "default_run example",
        robot.params(),
        &plant_cfg,
        &ctrl_cfg,
        &gait,
    );
    let capture = RunCapture::start(path, &header)?;
    let t0 = plant.time_us();
    let started = ctrl.handle(t0, OperatorCommand::Start);
    capture.operator(t0, OperatorCommand::Start, started.is_ok());
    let periods = (seconds * 1e6 / plant_cfg.control_period_us as f64).round() as u64;
    let wall = std::time::Instant::now();
    run_lockstep(
        &mut plant,
        periods,
        |t, r| {
            let out = ctrl.tick(t, Ok(r));
            capture.tick(t, Ok(r), &out);
            Ok::<_, Infallible>(Some(out.command))
        },
        |p| capture.plant(p),
    )?;
    let stats = capture.finish()?;
    eprintln!(
        "settled on face {:?} in {:.2} s (converged: {})",
        settled.rest_face.map(|n| n + 1),
        settled.settle_time_s,
        settled.converged
    );
    eprintln!(
        "{stats}; {seconds} s simulated in {:.2} s",
        wall.elapsed().as_secs_f64()
    );
    Ok(())
}
