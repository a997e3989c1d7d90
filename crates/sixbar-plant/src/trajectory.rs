//! The trajectory CSV of `sixbar simulate --out` (and `sixbar demo --out`).
//!
//! One header row, then one row per sample (every 10 ms by default, always including `t = 0`):
//! `t` (s from the gait start), `com_x, com_y, com_z`, `n1_x, n1_y, n1_z, ..., n12_z` (m, world
//! frame, z up), `len_L1..len_L6` (bar lengths, m), `force_L1..force_L6` (actuator forces, N,
//! positive pushes apart), `fn_n1..fn_n12` (ground normal force per node, N), `ft_n1..ft_n12`
//! (ground friction force magnitude per node, N). Numbers are written in Rust's shortest
//! round-trip form, so the file carries the simulation's exact bits.

use std::fmt::Write as _;
use std::io::{self, Write};

use crate::Snapshot;

/// The header row (without newline).
pub fn header() -> String {
    let mut h = String::from("t,com_x,com_y,com_z");
    for i in 1..=12 {
        for ax in ["x", "y", "z"] {
            let _ = write!(h, ",n{i}_{ax}");
        }
    }
    for prefix in ["len_L", "force_L"] {
        for k in 1..=6 {
            let _ = write!(h, ",{prefix}{k}");
        }
    }
    for prefix in ["fn_n", "ft_n"] {
        for i in 1..=12 {
            let _ = write!(h, ",{prefix}{i}");
        }
    }
    h
}

/// One CSV row (without newline) for a snapshot.
pub fn row(s: &Snapshot) -> String {
    let mut r = String::with_capacity(2048);
    // divided, not multiplied by 1e-6: the nearest double to the decimal, so 50 ms prints
    // as 0.05 rather than 0.049999999999999996
    let _ = write!(r, "{}", s.time_us as f64 / 1e6);
    for c in s.com_m {
        let _ = write!(r, ",{c}");
    }
    for n in &s.nodes_m {
        for c in n {
            let _ = write!(r, ",{c}");
        }
    }
    for v in s
        .bar_lengths_m
        .iter()
        .chain(&s.actuator_forces_n)
        .chain(&s.contact_normal_n)
    {
        let _ = write!(r, ",{v}");
    }
    for f in &s.contact_friction_n {
        let _ = write!(r, ",{}", (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt());
    }
    r
}

/// Writes sampled snapshots as CSV.
pub struct TrajectoryWriter<W: Write> {
    out: W,
    every_us: u64,
    next_us: Option<u64>,
    rows: u64,
}

impl<W: Write> TrajectoryWriter<W> {
    /// Writes the header; rows follow every `every_us` (at most 10 ms is what `simulate` uses).
    pub fn new(mut out: W, every_us: u64) -> io::Result<Self> {
        writeln!(out, "{}", header())?;
        Ok(Self {
            out,
            every_us: every_us.max(1),
            next_us: None,
            rows: 0,
        })
    }

    /// Writes a row if the snapshot is due (the first one always is).
    pub fn record(&mut self, s: &Snapshot) -> io::Result<()> {
        let due = self.next_us.is_none_or(|n| s.time_us >= n);
        if due {
            writeln!(self.out, "{}", row(s))?;
            self.rows += 1;
            let base = self.next_us.unwrap_or(s.time_us);
            self.next_us = Some(base.max(s.time_us - s.time_us % self.every_us) + self.every_us);
        }
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes the rows written so far to the underlying writer (a run that ends later in a
    /// crash keeps them).
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Plant;

    #[test]
    fn header_has_the_required_columns_in_order() {
        let h = header();
        let cols: Vec<&str> = h.split(',').collect();
        assert_eq!(cols.len(), 4 + 36 + 6 + 6 + 12 + 12);
        assert_eq!(&cols[..5], &["t", "com_x", "com_y", "com_z", "n1_x"]);
        assert_eq!(cols[39], "n12_z");
        assert_eq!(cols[40], "len_L1");
        assert_eq!(cols[46], "force_L1");
        assert_eq!(cols[52], "fn_n1");
        assert_eq!(*cols.last().unwrap(), "ft_n12");
    }

    #[test]
    fn rows_are_sampled_and_carry_exact_values() {
        let mut p = Plant::paper();
        p.settle();
        let mut w = TrajectoryWriter::new(Vec::new(), 10_000).unwrap();
        let mut snaps = vec![p.snapshot()];
        w.record(&p.snapshot()).unwrap();
        for _ in 0..35 {
            p.advance(1000);
            let s = p.snapshot();
            w.record(&s).unwrap();
            snaps.push(s);
        }
        assert_eq!(w.rows(), 4, "t = 0, 10, 20, 30 ms");
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5);
        let fields: Vec<f64> = lines[2].split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(fields.len(), header().split(',').count());
        assert_eq!(fields[0], 0.01);
        // the time column reads as the decimal it is (0.03, not 0.030000000000000002)
        let times: Vec<&str> = lines[1..]
            .iter()
            .map(|l| l.split(',').next().unwrap())
            .collect();
        assert_eq!(times, ["0", "0.01", "0.02", "0.03"]);
        // round-trip formatting: the numbers are the snapshot's bits
        let s = &snaps[10];
        assert_eq!(fields[1], s.com_m[0]);
        assert_eq!(fields[4], s.nodes_m[0][0]);
        assert_eq!(fields[40], s.bar_lengths_m[0]);
        assert_eq!(fields[52 + 4], s.contact_normal_n[4]);
    }
}
