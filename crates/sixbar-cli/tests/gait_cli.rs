//! `sixbar gait` end to end: the CSV is eq. (24) applied to Table 4, tick for tick; JSON and
//! digest agree with it; custom tables and bad input behave.
//!
//! The reference here is written independently of `sixbar-control`: Table 4 transcribed from
//! the paper, STEP from eq. (24), both in `f64`.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Table 4 of the paper, rows L1..L6, columns the twelve 5 s windows.
const TABLE4: [&str; 6] = [
    "+-000000+-00",
    "00+-00000000",
    "0000+-00+-00",
    "000000+-00+-",
    "0000000000+-",
    "+-0000000000",
];

/// Eq. (24).
fn step(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> f64 {
    if x <= x0 {
        h0
    } else if x >= x1 {
        h1
    } else {
        let u = (x - x0) / (x1 - x0);
        h0 + (h1 - h0) * u * u * (3.0 - 2.0 * u)
    }
}

/// ADAMS STEP5.
fn step5(x: f64, x0: f64, h0: f64, x1: f64, h1: f64) -> f64 {
    if x <= x0 {
        h0
    } else if x >= x1 {
        h1
    } else {
        let u = (x - x0) / (x1 - x0);
        h0 + (h1 - h0) * u.powi(3) * (10.0 - 15.0 * u + 6.0 * u * u)
    }
}

/// Expected length of each bar at `t_us` for a table (rows of `+ - 0`), in f64.
fn expected(
    table: &[&str],
    t_us: u64,
    window_us: u64,
    profile: fn(f64, f64, f64, f64, f64) -> f64,
) -> Vec<f64> {
    let (lo, hi) = (f64::from(0.18f32), f64::from(0.26f32));
    let windows = table[0].len() as u64;
    table
        .iter()
        .map(|row| {
            let syms: Vec<char> = row.chars().collect();
            let k = (t_us / window_us).min(windows) as usize;
            let tau = (t_us - k as u64 * window_us) as f64;
            // resting length at the start of window k
            let mut extended = false;
            for s in &syms[..k] {
                match s {
                    '+' => extended = true,
                    '-' => extended = false,
                    _ => {}
                }
            }
            match syms.get(k) {
                Some('+') => profile(tau, 0.0, lo, window_us as f64, hi),
                Some('-') => profile(tau, 0.0, hi, window_us as f64, lo),
                _ => {
                    if extended {
                        hi
                    } else {
                        lo
                    }
                }
            }
        })
        .collect()
}

/// Half an f32 ulp at `v` (the largest error of correct rounding), plus f64 slack.
fn half_ulp(v: f32) -> f64 {
    let next = f32::from_bits(v.to_bits() + 1);
    0.5 * (f64::from(next) - f64::from(v)) + 1e-15
}

fn sixbar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sixbar"))
        .arg("gait")
        .args(args)
        .output()
        .expect("run sixbar")
}

fn tmp(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

struct Csv {
    t_us: Vec<u64>,
    lengths: Vec<[f32; 6]>,
}

fn read_csv(path: &PathBuf) -> Csv {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,L1,L2,L3,L4,L5,L6"), "header first");
    let mut csv = Csv {
        t_us: Vec::new(),
        lengths: Vec::new(),
    };
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 7, "{line}");
        let (s, us) = f[0].split_once('.').unwrap();
        assert_eq!(us.len(), 6, "t has microsecond resolution: {line}");
        csv.t_us
            .push(s.parse::<u64>().unwrap() * 1_000_000 + us.parse::<u64>().unwrap());
        let mut l = [0f32; 6];
        for (x, v) in l.iter_mut().zip(&f[1..]) {
            *x = v.parse().unwrap();
        }
        csv.lengths.push(l);
    }
    csv
}

fn check_against_reference(
    csv: &Csv,
    table: &[&str],
    window_us: u64,
    dt_us: u64,
    profile: fn(f64, f64, f64, f64, f64) -> f64,
) {
    let duration = window_us * table[0].len() as u64;
    assert_eq!(
        csv.t_us.len() as u64,
        duration / dt_us + 1,
        "one row per tick, t = 0 .. end"
    );
    for (i, (&t, l)) in csv.t_us.iter().zip(&csv.lengths).enumerate() {
        assert_eq!(t, i as u64 * dt_us, "row {i}");
        let want = expected(table, t, window_us, profile);
        for (bar, (&got, want)) in l.iter().zip(want).enumerate() {
            assert!(
                (f64::from(got) - want).abs() <= half_ulp(got),
                "t = {t} us, L{}: {got} is not the f32 nearest to {want}",
                bar + 1
            );
        }
    }
}

#[test]
fn csv_is_eq_24_over_table_4_exactly() {
    let path = tmp("gait-table4.csv");
    let out = sixbar(&["--dt", "0.001", "--csv", path.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = read_csv(&path);
    check_against_reference(&csv, &TABLE4, 5_000_000, 1_000, step);
    // window boundaries are exactly the f32 stroke ends, never an ulp off
    for (t, l) in csv.t_us.iter().zip(&csv.lengths) {
        if t % 5_000_000 == 0 {
            assert!(l.iter().all(|&x| x == 0.18 || x == 0.26), "t = {t}: {l:?}");
        }
    }
    // e.g. 2.5 s: L1 and L6 half way (0.22 m), the others retracted
    assert_eq!(csv.lengths[2_500], [0.22, 0.18, 0.18, 0.18, 0.18, 0.22]);
    // 40-45 s: L1 and L3 extend together
    let mid = csv.lengths[42_500];
    assert_eq!((mid[0], mid[2]), (0.22, 0.22));
    // unclipped: the largest change per tick is the STEP peak, 1.5 x 80 mm / 5 s x 1 ms = 24 um
    let peak = csv
        .lengths
        .windows(2)
        .flat_map(|w| {
            w[0].iter()
                .zip(&w[1])
                .map(|(a, b)| f64::from((a - b).abs()))
        })
        .fold(0.0, f64::max);
    assert!((peak - 24e-6).abs() < 0.05e-6, "peak step {peak}");
}

/// FNV-1a 64 over the little-endian f32 bit patterns, written here from the definition.
fn fnv1a(rows: &[[f32; 6]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in rows
        .iter()
        .flatten()
        .flat_map(|l| l.to_bits().to_le_bytes())
    {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

#[test]
fn digest_and_json_agree_with_the_csv() {
    let path = tmp("gait-digest.csv");
    let out = sixbar(&["--csv", path.to_str().unwrap(), "--digest"]);
    assert!(out.status.success());
    let csv = read_csv(&path);
    let line = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        line,
        format!(
            "fnv1a64={:#018x} ticks={}\n",
            fnv1a(&csv.lengths),
            csv.lengths.len()
        )
    );

    let out = sixbar(&["--json"]);
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        j["columns"],
        serde_json::json!(["t", "L1", "L2", "L3", "L4", "L5", "L6"])
    );
    assert_eq!(j["ticks"], csv.lengths.len());
    assert_eq!(j["digest"], format!("{:#018x}", fnv1a(&csv.lengths)));
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), csv.lengths.len());
    for ((row, l), t) in rows.iter().zip(&csv.lengths).zip(&csv.t_us) {
        let r = row.as_array().unwrap();
        assert_eq!(r[0].as_f64().unwrap(), *t as f64 / 1e6);
        for (v, x) in r[1..].iter().zip(l) {
            assert_eq!(v.as_f64().unwrap() as f32, *x, "JSON carries the same f32");
        }
    }
}

#[test]
fn step5_profile() {
    let path = tmp("gait-step5.csv");
    let out = sixbar(&[
        "--profile",
        "step5",
        "--dt",
        "0.004",
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    check_against_reference(&read_csv(&path), &TABLE4, 5_000_000, 4_000, step5);
}

#[test]
fn the_papers_own_text_gives_the_same_run() {
    let table = tmp("table4-paper.txt");
    std::fs::write(&table, sixbar_control::PAPER_TABLE4_TEXT).unwrap();
    let a = sixbar(&["--digest"]);
    let b = sixbar(&["--digest", "--gait", table.to_str().unwrap()]);
    assert!(a.status.success() && b.status.success());
    assert_eq!(a.stdout, b.stdout);
}

#[test]
fn custom_table_window_and_period() {
    let table = tmp("custom.txt");
    let rows = ["+0-", "0+-", "000", "+-0", "000", "00+"];
    let text: String = rows
        .iter()
        .enumerate()
        .map(|(i, r)| format!("L{} {}\n", i + 1, r.replace('-', "\u{2013}")))
        .collect();
    // L1 extends in window 1 and retracts in 3 (with L2), L6 extends in 3 and stays extended
    std::fs::write(&table, text).unwrap();
    let path = tmp("custom.csv");
    let out = sixbar(&[
        "--gait",
        table.to_str().unwrap(),
        "--window",
        "4",
        "--dt",
        "0.002",
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = read_csv(&path);
    check_against_reference(&csv, &rows, 4_000_000, 2_000, step);
    assert_eq!(
        csv.lengths.last().unwrap(),
        &[0.18, 0.18, 0.18, 0.18, 0.18, 0.26],
        "L6 ends extended"
    );
}

#[test]
fn bad_input_is_an_error_with_its_place() {
    let table = tmp("bad.txt");
    std::fs::write(&table, "L1 + 0\nL2 0 -\nL3 0 0\nL4 0 0\nL5 0 0\nL6 0 0\n").unwrap();
    let out = sixbar(&["--gait", table.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("line 2, column 6: '-' for L2 in window 2: the bar is not extended"),
        "{err}"
    );

    std::fs::write(&table, "L1 + ?\n").unwrap();
    let err =
        String::from_utf8_lossy(&sixbar(&["--gait", table.to_str().unwrap()]).stderr).into_owned();
    assert!(
        err.contains("line 1, column 6: unknown symbol '?'"),
        "{err}"
    );

    for dt in ["0", "-0.001", "nan", "0.0000005"] {
        let out = sixbar(&["--dt", dt]);
        assert_eq!(out.status.code(), Some(2), "--dt {dt}");
    }
    let out = sixbar(&["--dt", "100"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("longer than one gait window"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = sixbar(&["--profile", "cubic"]);
    assert!(!out.status.success());
    // a faster window than the rate limit allows is refused, unless the limit is raised
    let out = sixbar(&["--window", "1"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("above the rate limit"));
    let out = sixbar(&["--window", "1", "--max-rate", "0.2", "--digest"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).ends_with("ticks=12001\n"));
    assert!(
        !sixbar(&["--gait", "/nonexistent/table.txt"])
            .status
            .success()
    );
}
