//! `sixbar demo` (plant and firmware processes over iceoryx2, lockstep) is bit-identical to the
//! same run in one process: the trajectory CSV byte for byte, the metrics value for value, the
//! commanded lengths by digest. The in-process reference is built here from the library pieces
//! both use (`sixbar_plant::run_lockstep`, the controller, the CSV writer, the metrics).

use sixbar_control::{CommandDigest, Controller, ControllerConfig, OperatorCommand, TimetableGait};
use sixbar_e2e::{Proc, Scratch, sixbar};
use sixbar_plant::metrics::{LocomotionMetrics, MetricsRecorder};
use sixbar_plant::trajectory::TrajectoryWriter;
use sixbar_plant::{Plant, PlantConfig, run_lockstep};
use std::time::Duration;

const DURATION_S: f64 = 6.0;

/// The run in one process: what `sixbar demo` must reproduce.
fn in_process(periods: u64) -> (Vec<u8>, LocomotionMetrics, String) {
    let mut plant = Plant::new(sixbar_model::Robot::paper(), PlantConfig::default()).unwrap();
    plant.settle();
    // the firmware's configuration: defaults, 1 kHz, its 10 ms sensor timeout
    let config = ControllerConfig {
        sensor_timeout_us: 10_000,
        ..ControllerConfig::default()
    };
    let mut ctrl = Controller::new(config, TimetableGait::paper()).unwrap();
    ctrl.handle(plant.time_us(), OperatorCommand::Start)
        .unwrap();
    let mut csv = TrajectoryWriter::new(Vec::new(), 10_000).unwrap();
    let mut metrics = MetricsRecorder::new(plant.robot().params());
    let mut digest = CommandDigest::new();
    run_lockstep(
        &mut plant,
        periods,
        |t, r| -> Result<_, ()> {
            let out = ctrl.tick(t, Ok(r));
            if out.gait_time_us.is_some() {
                digest.push(&out.command);
            }
            Ok(Some(out.command))
        },
        |p| {
            let s = p.snapshot();
            metrics.record(&s);
            csv.record(&s).unwrap();
        },
    )
    .unwrap();
    (
        csv.finish().unwrap(),
        metrics.finish(),
        format!("{:#018x}", digest.digest()),
    )
}

#[test]
fn demo_is_bit_identical_to_the_in_process_run() {
    let s = Scratch::new("demo");
    let csv_path = s.path("demo.csv");
    let args: Vec<String> = [
        "demo",
        "--json",
        "--duration",
        &DURATION_S.to_string(),
        "--out",
        csv_path.to_str().unwrap(),
        "--instance",
        &s.ipc.instance().to_string(),
        "--prefix",
        s.ipc.prefix(),
    ]
    .map(String::from)
    .into();
    let mut demo = Proc::spawn(&s, "demo", &sixbar(), &args);
    let (csv, metrics, digest) = in_process((DURATION_S * 1000.0) as u64);
    demo.wait_success(Duration::from_secs(120));
    let out = demo.json();

    let demo_csv = std::fs::read(&csv_path).unwrap();
    assert_eq!(demo_csv.len(), csv.len(), "CSV sizes differ");
    assert!(
        demo_csv == csv,
        "the demo's trajectory differs from the in-process run"
    );
    let demo_metrics: LocomotionMetrics = serde_json::from_value(out["metrics"].clone()).unwrap();
    assert_eq!(demo_metrics, metrics, "metrics differ");
    assert_eq!(
        out["firmware"]["gait_digest"],
        digest.as_str(),
        "commanded lengths differ"
    );
    assert_eq!(out["firmware"]["ticks"], 6000);
    assert_eq!(out["plant"]["periods"], 6000);
    assert_eq!(out["firmware"]["bank"]["timeouts"], 0);
    assert!(metrics.distance_m > 0.0, "the robot moved: {metrics:?}");
    assert_eq!(
        s.leftovers(),
        Vec::<std::path::PathBuf>::new(),
        "the demo cleaned up after itself"
    );
}
