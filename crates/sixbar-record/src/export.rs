//! CSV tables of a run log (`sixbar export RUN.log --csv DIR`).
//!
//! One table per frame kind, one row per frame, with a header row. Times are seconds from the
//! start of the gait (`t_s`, negative before it) and the raw clock (`time_us`); every other
//! column carries its SI unit in its name. Floats are written in their shortest exact decimal
//! form, so the tables lose nothing (`f32` values read back as the same `f32`).

use crate::series::RunSeries;
use sixbar_msgs::{BAR_COUNT, NODE_COUNT, OperatorFrame, STRING_COUNT};
use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One written table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Table {
    /// The file.
    pub path: PathBuf,
    /// Data rows (header row excluded).
    pub rows: usize,
}

fn bars(suffix: &str) -> impl Iterator<Item = String> + '_ {
    (1..=BAR_COUNT).map(move |i| format!("L{i}_{suffix}"))
}

fn nodes<'a>(fields: &'a [&'a str]) -> impl Iterator<Item = String> + 'a {
    (1..=NODE_COUNT).flat_map(move |i| fields.iter().map(move |f| format!("n{i}_{f}")))
}

struct CsvFile {
    out: BufWriter<File>,
    path: PathBuf,
    rows: usize,
    line: String,
}

impl CsvFile {
    fn create(
        dir: &Path,
        name: &str,
        columns: impl IntoIterator<Item = String>,
    ) -> io::Result<Self> {
        let path = dir.join(name);
        let mut out = BufWriter::new(File::create(&path)?);
        let header: Vec<String> = columns.into_iter().collect();
        writeln!(out, "{}", header.join(","))?;
        Ok(Self {
            out,
            path,
            rows: 0,
            line: String::new(),
        })
    }

    fn cell(&mut self, v: impl std::fmt::Display) -> &mut Self {
        if !self.line.is_empty() {
            self.line.push(',');
        }
        // Writing into a String cannot fail.
        let _ = write!(self.line, "{v}");
        self
    }

    fn cells<T: std::fmt::Display>(&mut self, vs: impl IntoIterator<Item = T>) -> &mut Self {
        for v in vs {
            self.cell(v);
        }
        self
    }

    fn end_row(&mut self) -> io::Result<()> {
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes())?;
        self.line.clear();
        self.rows += 1;
        Ok(())
    }

    fn finish(mut self) -> io::Result<Table> {
        self.out.flush()?;
        Ok(Table {
            path: self.path,
            rows: self.rows,
        })
    }
}

fn operator_name(f: &OperatorFrame) -> &'static str {
    f.command().map_or("unknown", |c| c.name())
}

/// Writes `header.json`, `commands.csv`, `sensors.csv`, `telemetry.csv`, `operators.csv` and
/// `sensor_faults.csv` and `command_faults.csv` into `dir` (created if missing).
pub fn export_csv(s: &RunSeries, dir: &Path) -> io::Result<Vec<Table>> {
    std::fs::create_dir_all(dir)?;
    let mut tables = Vec::new();

    let header_path = dir.join("header.json");
    let json = serde_json::to_string_pretty(&s.header).map_err(io::Error::other)?;
    std::fs::write(&header_path, json + "\n")?;
    tables.push(Table {
        path: header_path,
        rows: 1,
    });

    let cols = [
        "t_s",
        "time_us",
        "tick",
        "sequence",
        "session",
        "mode",
        "state",
        "fault",
        "period_us",
    ]
    .map(String::from)
    .into_iter()
    .chain(bars("target_m"));
    let mut f = CsvFile::create(dir, "commands.csv", cols)?;
    for c in &s.commands {
        f.cell(s.controller_s(c.time_us))
            .cell(c.time_us)
            .cell(c.tick)
            .cell(c.header.sequence)
            .cell(c.header.session)
            .cell(match c.mode() {
                Some(sixbar_msgs::CommandMode::Track) => "track",
                Some(sixbar_msgs::CommandMode::Hold) => "hold",
                None => "unknown",
            })
            .cell(c.controller_state().name())
            .cell(c.controller_fault().name())
            .cell(c.period_us)
            .cells(c.target_length_m);
        f.end_row()?;
    }
    tables.push(f.finish()?);

    let cols = ["t_s", "time_us", "sequence", "answers_sequence", "session"]
        .map(String::from)
        .into_iter()
        .chain(bars("length_m"))
        .chain(bars("force_n"))
        .chain(bars("status"))
        .chain(nodes(&["contact"]))
        .chain(
            [
                "qw",
                "qx",
                "qy",
                "qz",
                "rate_x_rad_s",
                "rate_y_rad_s",
                "rate_z_rad_s",
            ]
            .into_iter()
            .chain([
                "accel_x_m_s2",
                "accel_y_m_s2",
                "accel_z_m_s2",
                "flags",
                "rejected_commands",
            ])
            .map(String::from),
        );
    let mut f = CsvFile::create(dir, "sensors.csv", cols)?;
    for r in &s.sensors {
        f.cell(s.plant_s(r.time_us))
            .cell(r.time_us)
            .cell(r.header.sequence)
            .cell(r.answers_sequence)
            .cell(r.header.session)
            .cells(r.length_m)
            .cells(r.force_n)
            .cells(r.status)
            .cells((0..NODE_COUNT).map(|i| (r.ground_contact >> i) & 1))
            .cells(r.orientation_wxyz)
            .cells(r.angular_rate_rad_s)
            .cells(r.specific_force_m_s2)
            .cell(r.flags)
            .cell(r.rejected_commands);
        f.end_row()?;
    }
    tables.push(f.finish()?);

    let cols = [
        "t_s",
        "time_us",
        "answers_sequence",
        "com_x_m",
        "com_y_m",
        "com_z_m",
        "com_vx_m_s",
        "com_vy_m_s",
        "com_vz_m_s",
    ]
    .map(String::from)
    .into_iter()
    .chain(nodes(&["x_m", "y_m", "z_m"]))
    .chain(nodes(&["vx_m_s", "vy_m_s", "vz_m_s"]))
    .chain(bars("length_m"))
    .chain(bars("force_n"))
    .chain((1..=STRING_COUNT).map(|k| format!("S{k}_tension_n")))
    .chain(nodes(&["normal_n"]))
    .chain(nodes(&["friction_x_n", "friction_y_n", "friction_z_n"]))
    .chain(nodes(&["contact"]))
    .chain(["kinetic_energy_j", "potential_energy_j", "flags"].map(String::from));
    let mut f = CsvFile::create(dir, "telemetry.csv", cols)?;
    for t in &s.telemetry {
        f.cell(s.plant_s(t.time_us))
            .cell(t.time_us)
            .cell(t.answers_sequence)
            .cells(t.center_of_mass_m)
            .cells(t.center_of_mass_velocity_m_s)
            .cells(t.node_position_m.iter().flatten())
            .cells(t.node_velocity_m_s.iter().flatten())
            .cells(t.bar_length_m)
            .cells(t.actuator_force_n)
            .cells(t.string_tension_n)
            .cells(t.contact_normal_n)
            .cells(t.contact_friction_n.iter().flatten())
            .cells((0..NODE_COUNT).map(|i| (t.ground_contact >> i) & 1))
            .cell(t.kinetic_energy_j)
            .cell(t.potential_energy_j)
            .cell(t.flags);
        f.end_row()?;
    }
    tables.push(f.finish()?);

    let mut f = CsvFile::create(
        dir,
        "operators.csv",
        ["t_s", "time_us", "command", "accepted"].map(String::from),
    )?;
    for (time_us, frame, accepted) in &s.operators {
        f.cell(s.controller_s(*time_us))
            .cell(time_us)
            .cell(operator_name(frame))
            .cell(accepted);
        f.end_row()?;
    }
    tables.push(f.finish()?);

    for (name, faults) in [
        ("sensor_faults.csv", &s.sensor_faults),
        ("command_faults.csv", &s.command_faults),
    ] {
        let mut f = CsvFile::create(dir, name, ["t_s", "time_us", "kind"].map(String::from))?;
        for (time_us, kind) in faults {
            f.cell(s.controller_s(*time_us)).cell(time_us).cell(kind);
            f.end_row()?;
        }
        tables.push(f.finish()?);
    }
    Ok(tables)
}
