//! Export, metrics, figures and animation of a (synthetic) recorded run, through a real log file.
#![cfg(feature = "report")]

use sixbar_plant::metrics::PAPER_CLAIMS;
use sixbar_record::export::export_csv;
use sixbar_record::metrics::{Metrics, rolling_radius_m};
use sixbar_record::report::{AnimationOptions, FIGURES, render_figures, render_gif, write_metrics};

use sixbar_record::run::{Record, RunLog};
use sixbar_record::series::RunSeries;
use sixbar_record::{LogWriter, OnDamage, read_log, synthetic};
use std::path::{Path, PathBuf};

fn recorded(dir: &Path, duration_s: f64) -> RunLog {
    recorded_every(dir, duration_s, 2)
}

/// A synthetic run with a telemetry frame every `telemetry_every` 10 ms ticks.
fn recorded_every(dir: &Path, duration_s: f64, telemetry_every: u64) -> RunLog {
    let (header, records) = synthetic::rolling_run(duration_s, 10_000, telemetry_every);
    let path = dir.join("run.log");
    let mut w = LogWriter::new(std::fs::File::create(&path).unwrap(), &header).unwrap();
    for r in &records {
        w.record(r).unwrap();
    }
    w.finish().unwrap();
    let log = read_log::<Record>(&path, OnDamage::Stop).unwrap();
    assert!(log.is_complete());
    log
}

/// Where to put the files: a temporary directory, or `SIXBAR_REPORT_TEST_OUT` to look at them.
fn out_dir(tmp: &Path) -> PathBuf {
    std::env::var_os("SIXBAR_REPORT_TEST_OUT").map_or_else(|| tmp.to_owned(), PathBuf::from)
}

#[test]
fn metrics_of_a_rigid_roll_match_the_kinematics() {
    let tmp = tempfile::tempdir().unwrap();
    let log = recorded(tmp.path(), 60.0);
    let s = RunSeries::from_log(&log);
    let m = Metrics::measure(&s).unwrap();
    let l = &m.locomotion;
    // The synthetic robot rolls at 0.1 rev/s on radius R without slip, plus 2 mm/s sideways.
    let r = rolling_radius_m(&s.header.robot);
    let dx = 2.0 * std::f64::consts::PI * 0.1 * r * l.duration_s;
    assert!((l.duration_s - 60.0).abs() < 1e-9, "{}", l.duration_s);
    assert!(
        (l.net_displacement_m[0] - dx).abs() < 0.02 * dx,
        "{} vs {dx}",
        l.net_displacement_m[0]
    );
    assert!((l.net_displacement_m[1] - 0.002 * 60.0).abs() < 1e-6);
    assert!(l.path_length_m >= l.distance_m);
    assert!(
        (m.rotations_per_s - 0.1).abs() < 0.003,
        "{}",
        m.rotations_per_s
    );
    // Table 4: 18 "+/-" events of 80 mm each, commanded and (ideal servo) measured.
    assert!(
        (m.stroke_commanded_m - PAPER_CLAIMS.total_stroke_m).abs() < 1e-4,
        "{}",
        m.stroke_commanded_m
    );
    assert!(
        (l.total_stroke_m - PAPER_CLAIMS.total_stroke_m).abs() < 1e-3,
        "{}",
        l.total_stroke_m
    );
    assert!(
        l.tip_overs >= 4,
        "six rotations roll over many faces: {}",
        l.tip_overs
    );
    let md = m.markdown();
    assert!(
        md.contains("| Net COM displacement D (m) |") && md.contains("5.0718"),
        "{md}"
    );
}

#[test]
fn csv_tables_have_one_row_per_frame_and_exact_floats() {
    let tmp = tempfile::tempdir().unwrap();
    let log = recorded(tmp.path(), 3.0);
    let s = RunSeries::from_log(&log);
    let dir = out_dir(tmp.path()).join("csv");
    let tables = export_csv(&s, &dir).unwrap();
    let rows = |name: &str| tables.iter().find(|t| t.path.ends_with(name)).unwrap().rows;
    assert_eq!(rows("commands.csv"), s.commands.len());
    assert_eq!(rows("sensors.csv"), s.sensors.len());
    assert_eq!(rows("telemetry.csv"), s.telemetry.len());
    assert_eq!(rows("operators.csv"), 1);

    let text = std::fs::read_to_string(dir.join("commands.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "t_s");
    let col = header.iter().position(|h| *h == "L1_target_m").unwrap();
    for (line, c) in lines.zip(&s.commands) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), header.len());
        assert_eq!(
            cells[col].parse::<f32>().unwrap().to_bits(),
            c.target_length_m[0].to_bits()
        );
    }
    let tel = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
    let head = tel.lines().next().unwrap();
    assert!(
        head.starts_with("t_s,time_us,answers_sequence,com_x_m,com_y_m,com_z_m,"),
        "{head}"
    );
    assert!(
        head.contains(",n1_x_m,n1_y_m,n1_z_m,")
            && head.contains("S24_tension_n")
            && head.contains("n12_normal_n"),
        "{head}"
    );
}

#[test]
fn figures_animation_and_metrics_are_written() {
    let tmp = tempfile::tempdir().unwrap();
    let log = recorded(tmp.path(), 20.0);
    let s = RunSeries::from_log(&log);
    let dir = out_dir(tmp.path());
    let mut calls = 0;
    let files = render_figures(&s, &dir, &mut |done, total| {
        calls += 1;
        assert!(done <= total);
    })
    .unwrap();
    assert_eq!(files.len(), FIGURES.len());
    assert_eq!(calls, FIGURES.len());
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
        assert!(
            bytes.len() > 10_000,
            "{} is suspiciously small",
            f.display()
        );
    }
    let gif = dir.join("animation.gif");
    let o = AnimationOptions {
        speedup: 4.0,
        ..AnimationOptions::default()
    };
    let g = render_gif(&s, &gif, &o, &mut |_, _| {}).unwrap();
    let n = g.frames;
    assert_eq!(n, 51, "20 s at 4x speed, 10 fps, plus the first frame");
    assert_eq!((g.fps, g.speedup, g.duration_s), (10.0, 4.0, 5.1));
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
    // It decodes, with every delta frame inside the picture.
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::io::Cursor::new(&bytes))
        .unwrap();
    assert_eq!((decoder.width(), decoder.height()), (640, 400));
    let mut decoded = 0;
    while let Some(f) = decoder.read_next_frame().unwrap() {
        assert!(
            u32::from(f.left) + u32::from(f.width) <= 640
                && u32::from(f.top) + u32::from(f.height) <= 400
        );
        assert_eq!(f.delay, 10, "10 fps");
        decoded += 1;
    }
    assert_eq!(decoded, n);
    let snaps = dir.join("fig10_snapshots.png");
    let times: Vec<f64> = (0..4).map(|k| 5.0 * k as f64).collect();
    sixbar_record::report::render_snapshots(&s, &snaps, &times, 2, (800, 500), &o).unwrap();
    assert!(std::fs::metadata(&snaps).unwrap().len() > 10_000);
    let (metrics_path, m) = write_metrics(&s, &dir).unwrap();
    assert!(m.is_some());
    let md = std::fs::read_to_string(metrics_path).unwrap();
    assert!(md.contains("Stroke per distance SPD"));
}

/// The frame delays of a GIF (centiseconds).
fn gif_delays(path: &Path) -> Vec<u16> {
    let bytes = std::fs::read(path).unwrap();
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::io::Cursor::new(&bytes))
        .unwrap();
    let mut out = Vec::new();
    while let Some(f) = decoder.read_next_frame().unwrap() {
        out.push(f.delay);
    }
    out
}

#[test]
fn the_animation_keeps_the_pace_it_reports_and_refuses_what_the_telemetry_cannot_give() {
    let tmp = tempfile::tempdir().unwrap();
    // telemetry every 10 ms
    let s = RunSeries::from_log(&recorded_every(tmp.path(), 3.0, 1));
    let gif = tmp.path().join("a.gif");
    let small = AnimationOptions {
        size: (160, 100),
        ..AnimationOptions::default()
    };
    // 30 fps: delays of 3 and 4 cs that keep the run's pace (3 s at 1x: 3 s of playback)
    let o = AnimationOptions {
        fps: 30,
        speedup: 1.0,
        ..small
    };
    let g = render_gif(&s, &gif, &o, &mut |_, _| {}).unwrap();
    let d = gif_delays(&gif);
    assert_eq!(d.len(), g.frames);
    assert!(d.iter().all(|&c| c == 3 || c == 4), "{d:?}");
    let shown: u32 = d[..d.len() - 1].iter().map(|&c| u32::from(c)).sum();
    // the first to the last frame span (nearly) the 3 s of the run, at 1x
    assert!((295..=300).contains(&shown), "{shown}");
    assert!((g.speedup - 1.0).abs() < 1e-9, "{g:?}");
    assert!((g.fps - 30.0).abs() < 0.5, "{g:?}");
    // telemetry every 20 ms: 10 fps needs a frame of it per playback frame at 0.2x; slower
    // is refused, naming 0.2x
    let s = RunSeries::from_log(&recorded(tmp.path(), 3.0));
    let slow = AnimationOptions {
        speedup: 0.1,
        ..small
    };
    let e = render_gif(&s, &gif, &slow, &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("the slowest is 0.2x"), "{e}");
    assert_eq!(
        sixbar_record::report::slowest_speedup(&s.telemetry, 10),
        Some(0.2)
    );
    let ok = AnimationOptions {
        speedup: 0.2,
        ..small
    };
    let g = render_gif(&s, &gif, &ok, &mut |_, _| {}).unwrap();
    assert!((g.speedup - 0.2).abs() < 1e-9, "{g:?}");
    assert!((g.duration_s - 15.1).abs() < 1e-9, "{g:?}");
}

#[test]
fn a_log_without_frames_is_refused_clearly() {
    let s = RunSeries::default();
    let tmp = tempfile::tempdir().unwrap();
    let e = render_figures(&s, tmp.path(), &mut |_, _| {}).unwrap_err();
    assert!(
        e.to_string().contains("neither sensor nor telemetry"),
        "{e}"
    );
    let e = render_gif(
        &s,
        &tmp.path().join("a.gif"),
        &AnimationOptions::default(),
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("no telemetry"), "{e}");
    assert!(Metrics::measure(&s).is_none());
}
