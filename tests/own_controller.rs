//! A controller of one's own (`sixbar-ipc`'s `own_controller` example) drives `sixbar plant
//! --once` through the HAL bank: the plant applies its ramp of L6, records it from the first
//! command flagged GAIT, and ends by itself at the controller's Hold.

use sixbar_e2e::{Proc, Scratch, own_controller, sixbar};
use std::path::PathBuf;
use std::time::Duration;

/// `sixbar plant EXTRA --out run.csv --report plant.json` on the scratch instance.
fn plant(s: &Scratch, extra: &[&str]) -> (Proc, PathBuf, PathBuf) {
    let (csv, report) = (s.path("run.csv"), s.path("plant.json"));
    let mut args = vec!["plant".to_string()];
    args.extend(extra.iter().map(|a| a.to_string()));
    args.extend(["--out".into(), csv.display().to_string(), "--report".into()]);
    args.push(report.display().to_string());
    args.extend(s.ipc_args());
    (Proc::spawn(s, "plant", &sixbar(), &args), csv, report)
}

#[test]
fn an_own_controller_drives_the_plant_which_ends_at_its_hold() {
    let s = Scratch::new("own-controller");
    let (mut plant, csv, report) = plant(&s, &["--once"]);
    let mut ctl = Proc::spawn(&s, "own", &own_controller(), &s.ipc_args());
    ctl.wait_success(Duration::from_secs(60));
    assert!(
        ctl.stdout().contains("Hold acknowledged: true"),
        "{}",
        ctl.output()
    );
    // --once: no signal needed
    plant.wait_success(Duration::from_secs(10));

    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["terminated_by_signal"], false, "{r}");
    assert_eq!(
        r["commands"]["accepted"], 5001,
        "5000 ticks and the Hold: {r}"
    );
    assert_eq!(r["commands"]["rejected"]["stale_sequence"], 0, "{r}");
    assert_eq!(r["gait_start_us"], 0, "{r}");
    assert_eq!(r["trajectory_rows"], 501, "5 s every 10 ms: {r}");

    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, l1, l6) = (col("t"), col("len_L1"), col("len_L6"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    let at = |t_s: f64| {
        rows.iter()
            .find(|r| (r[t] - t_s).abs() < 1e-9)
            .unwrap_or_else(|| panic!("no row at t = {t_s}"))
    };
    let home = at(0.0)[l6];
    assert!((home - 0.18).abs() < 1e-4, "L6 starts retracted: {home}");
    // the ramp, one period behind the command: 20 mm at 1 s, 40 mm held at 2.5 s, back at 5 s
    for (t_s, out_m) in [(1.0, 0.020), (2.5, 0.040), (4.0, 0.020), (5.0, 0.0)] {
        let l = at(t_s)[l6];
        assert!((l - home - out_m).abs() < 1e-4, "L6 at {t_s} s: {l}");
    }
    // the other bars are held where they were
    assert!((at(2.5)[l1] - at(0.0)[l1]).abs() < 1e-5);
    assert_eq!(s.leftovers(), Vec::<PathBuf>::new());
}

/// A plant that keeps serving after a controller's Hold has written that run's CSV rows and
/// its report by then: killed afterwards (no chance to clean up), it loses nothing of it.
#[test]
fn a_run_is_on_disk_at_its_hold_before_the_plant_ends() {
    let s = Scratch::new("own-controller-kill");
    let (mut plant, csv, report) = plant(&s, &[]);
    let mut ctl = Proc::spawn(&s, "own", &own_controller(), &s.ipc_args());
    ctl.wait_success(Duration::from_secs(60));
    // the plant serves on (no --once); the Hold has put the run on disk
    assert!(
        sixbar_e2e::wait_until(Duration::from_secs(10), || report.exists()),
        "no report after the Hold\n{}",
        plant.output()
    );
    plant.kill9();
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["trajectory_rows"], 501, "5 s every 10 ms: {r}");
    assert_eq!(r["commands"]["accepted"], 5001, "{r}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 502, "the header and every row");
    assert!(
        text.lines().last().unwrap().starts_with("5,"),
        "ends at t = 5 s"
    );
}
