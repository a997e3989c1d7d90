//! The PNG figures (see the table in the [module docs](super)).

use super::{FIGURE_SIZE, FONT, ReportError, register_font};
use crate::series::RunSeries;
use plotters::coord::Shift;
use plotters::prelude::*;
use sixbar_model::{BAR_COUNT, BARS, NODE_COUNT, node_name};
use sixbar_plant::metrics::PAPER_CLAIMS;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Colours of the bars `L1..L6` (on the 6x6x6 colour cube, so the GIF palette has them exactly).
pub(crate) const BAR_COLORS: [RGBColor; BAR_COUNT] = [
    RGBColor(204, 0, 0),
    RGBColor(0, 102, 204),
    RGBColor(0, 153, 51),
    RGBColor(255, 153, 0),
    RGBColor(153, 51, 204),
    RGBColor(102, 51, 0),
];

/// Twelve distinguishable colours for the nodes.
const NODE_COLORS: [RGBColor; NODE_COUNT] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 128),
    RGBColor(0, 0, 0),
];

const GRID: RGBColor = RGBColor(225, 225, 225);

/// File names of the figures, in drawing order.
pub const FIGURES: [&str; 11] = [
    "fig06_07_bar_lengths.png",
    "fig08a_com_displacement.png",
    "fig08b_node_x.png",
    "fig09_l1_velocity.png",
    "fig11_com_x.png",
    "fig12_com_path.png",
    "fig13_contact_force_L1.png",
    "fig14_element_force_L1.png",
    "fig15_contact_force_L6.png",
    "fig16_element_force_L6.png",
    "string_tensions.png",
];

type Points = Vec<(f64, f64)>;

/// One curve of a chart.
struct Curve {
    label: Option<String>,
    color: RGBColor,
    width: u32,
    points: Points,
}

impl Curve {
    fn new(label: impl Into<String>, color: RGBColor, points: Points) -> Self {
        Self {
            label: Some(label.into()),
            color,
            width: 2,
            points,
        }
    }
    fn unlabelled(color: RGBColor, width: u32, points: Points) -> Self {
        Self {
            label: None,
            color,
            width,
            points,
        }
    }
}

/// Keeps the first, the minimum and the maximum point of each of `buckets` equal time slices
/// (in time order), so that a 60 000-point series draws fast and its spikes stay visible.
pub(crate) fn decimate(points: &[(f64, f64)], buckets: usize) -> Points {
    if points.len() <= 3 * buckets || buckets == 0 {
        return points.to_vec();
    }
    let (t0, t1) = (points[0].0, points[points.len() - 1].0);
    let width = (t1 - t0) / buckets as f64;
    let mut out = Vec::with_capacity(3 * buckets + 1);
    let mut i = 0;
    for b in 0..buckets {
        let end_t = if b + 1 == buckets {
            f64::INFINITY
        } else {
            t0 + width * (b + 1) as f64
        };
        let start = i;
        while i < points.len() && points[i].0 < end_t {
            i += 1;
        }
        let slice = &points[start..i];
        if slice.is_empty() {
            continue;
        }
        let (mut lo, mut hi) = (0, 0);
        for (k, p) in slice.iter().enumerate() {
            if p.1 < slice[lo].1 {
                lo = k;
            }
            if p.1 > slice[hi].1 {
                hi = k;
            }
        }
        let mut picks = [0, lo, hi];
        picks.sort_unstable();
        let mut last = usize::MAX;
        for k in picks {
            if k != last {
                out.push(slice[k]);
                last = k;
            }
        }
    }
    out
}

/// A range covering every finite value, padded by 5% (or a small absolute amount for a
/// constant series).
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    range_with_pad(values, 0.05)
}

/// The range of the finite values, widened by `pad` of its span on each side.
pub(crate) fn range_with_pad(values: impl Iterator<Item = f64>, pad: f64) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let span = hi - lo;
    let pad = if span > 1e-12 {
        pad * span
    } else {
        0.05 * lo.abs().max(1e-3)
    };
    (lo - pad)..(hi + pad)
}

/// Decimals that tick labels over `span` need, for plotters' 1-2-5 steps of about `span / n`.
pub(crate) fn label_decimals(span: f64, n: usize) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 2;
    }
    let raw = span / n.max(1) as f64;
    let e = raw.log10().floor();
    let m = raw / 10f64.powf(e);
    let step = if m <= 1.0 {
        1.0
    } else if m <= 2.0 {
        2.0
    } else if m <= 5.0 {
        5.0
    } else {
        10.0
    } * 10f64.powf(e);
    (-step.log10().floor()).max(0.0) as usize
}

/// A tick label with `d` decimals, without a minus sign on zero.
pub(crate) fn tick_label(v: f64, d: usize) -> String {
    let t = format!("{v:.d$}");
    match t.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => t,
    }
}

fn draw_err(file: &str) -> impl Fn(String) -> ReportError + '_ {
    move |message| ReportError::Draw {
        file: file.to_owned(),
        message,
    }
}

/// Draws a line chart of `curves` into `area`.
fn line_chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    curves: &[Curve],
    y_range: Option<Range<f64>>,
) -> Result<(), String> {
    let x_range = range_with_pad(
        curves.iter().flat_map(|c| c.points.iter().map(|p| p.0)),
        0.0,
    );
    let y_range = y_range
        .unwrap_or_else(|| padded_range(curves.iter().flat_map(|c| c.points.iter().map(|p| p.1))));
    let labelled = curves.iter().filter(|c| c.label.is_some()).count();
    // Many curves: the legend goes into a strip on the right instead of over the data.
    let (plot, legend_area) = if labelled > 4 {
        let (w, _) = area.dim_in_pixel();
        let (a, b) = area.split_horizontally(w.saturating_sub(90));
        (a, Some(b))
    } else {
        (area.clone(), None)
    };
    let small = area.dim_in_pixel().1 < 300;
    let (xd, yd) = (
        label_decimals(x_range.end - x_range.start, 8),
        label_decimals(y_range.end - y_range.start, 6),
    );
    let mut chart = ChartBuilder::on(&plot)
        .caption(title, (FONT, if small { 14 } else { 18 }))
        .margin(if small { 4 } else { 8 })
        .x_label_area_size(if x_desc.is_empty() { 20 } else { 36 })
        .y_label_area_size(62)
        .build_cartesian_2d(x_range, y_range)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .x_labels(8)
        .y_labels(if small { 4 } else { 6 })
        .x_label_formatter(&|v| tick_label(*v, xd))
        .y_label_formatter(&|v| tick_label(*v, yd))
        .draw()
        .map_err(|e| e.to_string())?;
    for c in curves {
        let style = ShapeStyle::from(&c.color).stroke_width(c.width);
        let series = chart
            .draw_series(LineSeries::new(c.points.iter().copied(), style))
            .map_err(|e| e.to_string())?;
        if let (Some(label), None) = (&c.label, &legend_area) {
            series
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
    }
    if let Some(strip) = &legend_area {
        let mut y = 40;
        for c in curves {
            if let Some(label) = &c.label {
                let style = ShapeStyle::from(&c.color).stroke_width(2);
                strip
                    .draw(&PathElement::new(vec![(4, y), (22, y)], style))
                    .map_err(|e| e.to_string())?;
                strip
                    .draw(&Text::new(
                        label.clone(),
                        (28, y - 7),
                        (FONT, 12).into_font().color(&BLACK),
                    ))
                    .map_err(|e| e.to_string())?;
                y += 20;
            }
        }
    } else if labelled > 0 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn save(
    dir: &Path,
    file: &str,
    draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<PathBuf, ReportError> {
    let path = dir.join(file);
    let mut rgb = vec![255u8; (FIGURE_SIZE.0 * FIGURE_SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, FIGURE_SIZE).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| draw_err(file)(e.to_string()))?;
        draw(&root).map_err(draw_err(file))?;
        root.present().map_err(|e| draw_err(file)(e.to_string()))?;
    }
    super::write_png(&path, &rgb, FIGURE_SIZE)?;
    Ok(path)
}

/// Renders every figure of [`FIGURES`] into `dir`; `progress(done, total)` after each.
pub fn render_figures(
    s: &RunSeries,
    dir: &Path,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<PathBuf>, ReportError> {
    if s.telemetry.is_empty() && s.sensors.is_empty() {
        return Err(ReportError::NoData(
            "the log has neither sensor nor telemetry frames".into(),
        ));
    }
    register_font();
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let buckets = FIGURE_SIZE.0 as usize;
    let tel = &s.telemetry;
    let t_tel: Vec<f64> = tel.iter().map(|f| s.plant_s(f.time_us)).collect();
    let t_sen: Vec<f64> = s.sensors.iter().map(|f| s.plant_s(f.time_us)).collect();
    let com0 = s
        .gait_telemetry()
        .first()
        .or(tel.first())
        .map_or([0.0; 3], |f| f.center_of_mass_m);
    let series_tel = |f: &dyn Fn(&sixbar_msgs::TelemetryFrame) -> f64| -> Points {
        decimate(
            &t_tel
                .iter()
                .zip(tel)
                .map(|(&t, fr)| (t, f(fr)))
                .collect::<Vec<_>>(),
            buckets,
        )
    };
    let series_sen = |f: &dyn Fn(&sixbar_msgs::SensorFrame) -> f64| -> Points {
        decimate(
            &t_sen
                .iter()
                .zip(&s.sensors)
                .map(|(&t, fr)| (t, f(fr)))
                .collect::<Vec<_>>(),
            buckets,
        )
    };
    let t_desc = "time t from gait start (s)";
    let mut out = Vec::new();
    let total = FIGURES.len();
    let mut step = |out: &mut Vec<PathBuf>, p: PathBuf| {
        out.push(p);
        progress(out.len(), total);
    };

    // Fig. 6, 7: one panel per bar, measured (colour) and commanded (grey).
    let p = save(dir, FIGURES[0], |root| {
        let (title, body) = root.split_vertically(28);
        title
            .titled(
                "Bar lengths L1-L6: measured (colour) and commanded (grey)  [Fig. 6, 7]",
                (FONT, 17),
            )
            .map_err(|e| e.to_string())?;
        let y = (s.header.robot.bar_length_m - 0.01)..(s.header.robot.bar_max_length_m + 0.01);
        for (bar, panel) in body.split_evenly((3, 2)).iter().enumerate() {
            let commanded = decimate(
                &s.commands
                    .iter()
                    .map(|c| (s.controller_s(c.time_us), f64::from(c.target_length_m[bar])))
                    .collect::<Vec<_>>(),
                buckets / 2,
            );
            let measured = series_sen(&|f| f64::from(f.length_m[bar]));
            line_chart(
                panel,
                &format!("L{}", bar + 1),
                if bar >= 4 { t_desc } else { "" },
                "length (m)",
                &[
                    Curve::unlabelled(RGBColor(150, 150, 150), 1, commanded),
                    Curve::unlabelled(BAR_COLORS[bar], 2, measured),
                ],
                Some(y.clone()),
            )?;
        }
        Ok(())
    })?;
    step(&mut out, p);

    // Fig. 8a: centre-of-mass displacement.
    let p = save(dir, FIGURES[1], |root| {
        let curves = [
            Curve::new(
                "x",
                RGBColor(204, 0, 0),
                series_tel(&|f| f.center_of_mass_m[0] - com0[0]),
            ),
            Curve::new(
                "y",
                RGBColor(0, 102, 204),
                series_tel(&|f| f.center_of_mass_m[1] - com0[1]),
            ),
            Curve::new(
                "z",
                RGBColor(0, 153, 51),
                series_tel(&|f| f.center_of_mass_m[2] - com0[2]),
            ),
        ];
        line_chart(
            root,
            "Centre-of-mass displacement from the gait start  [Fig. 8a]",
            t_desc,
            "displacement (m)",
            &curves,
            None,
        )
    })?;
    step(&mut out, p);

    // Fig. 8b: node x displacement.
    let p = save(dir, FIGURES[2], |root| {
        let first = s
            .gait_telemetry()
            .first()
            .or(tel.first())
            .map(|f| f.node_position_m);
        let curves: Vec<Curve> = (0..NODE_COUNT)
            .map(|i| {
                let x0 = first.map_or(0.0, |n| n[i][0]);
                let mut c = Curve::new(
                    node_name(i),
                    NODE_COLORS[i],
                    series_tel(&|f| f.node_position_m[i][0] - x0),
                );
                c.width = 1;
                c
            })
            .collect();
        line_chart(
            root,
            "Node x displacement  [Fig. 8b]",
            t_desc,
            "x displacement (m)",
            &curves,
            None,
        )
    })?;
    step(&mut out, p);

    // Fig. 9: velocity of the centre of bar L1.
    let p = save(dir, FIGURES[3], |root| {
        let (a, b) = BARS[0];
        let v = |f: &sixbar_msgs::TelemetryFrame, k: usize| {
            0.5 * (f.node_velocity_m_s[a][k] + f.node_velocity_m_s[b][k])
        };
        let curves = [
            Curve::new("v_x", RGBColor(204, 0, 0), series_tel(&|f| v(f, 0))),
            Curve::new(
                "|v|",
                RGBColor(0, 0, 0),
                series_tel(&|f| (v(f, 0).powi(2) + v(f, 1).powi(2) + v(f, 2).powi(2)).sqrt()),
            ),
        ];
        line_chart(
            root,
            "Velocity of the centre of bar L1  [Fig. 9]",
            t_desc,
            "velocity (m/s)",
            &curves,
            None,
        )
    })?;
    step(&mut out, p);

    // Fig. 11: centre-of-mass x with the paper's mean speed.
    let p = save(dir, FIGURES[4], |root| {
        let measured = series_tel(&|f| f.center_of_mass_m[0] - com0[0]);
        let t_end = measured.last().map_or(60.0, |p| p.0).max(0.0);
        let v = PAPER_CLAIMS.mean_speed_m_s;
        let curves = [
            Curve::new("measured", RGBColor(204, 0, 0), measured),
            Curve::new(
                format!("paper: {v} m/s (D = {} m in 60 s)", PAPER_CLAIMS.distance_m),
                RGBColor(120, 120, 120),
                vec![(0.0, 0.0), (t_end, v * t_end)],
            ),
        ];
        line_chart(
            root,
            "Centre-of-mass x displacement  [Fig. 11]",
            t_desc,
            "x displacement (m)",
            &curves,
            None,
        )
    })?;
    step(&mut out, p);

    // Fig. 12: centre-of-mass path on the ground plane.
    let p = save(dir, FIGURES[5], |root| com_path(root, s))?;
    step(&mut out, p);

    // Fig. 13-16: contact and element forces of L1 and L6.
    for (k, bar) in [(6usize, 0usize), (8, 5)] {
        let (a, b) = BARS[bar];
        let p = save(dir, FIGURES[k], |root| {
            let mag = |f: &sixbar_msgs::TelemetryFrame, n: usize| {
                let [fx, fy, fz] = f.contact_friction_n[n];
                let normal = f.contact_normal_n[n];
                (fx * fx + fy * fy + (fz + normal) * (fz + normal)).sqrt()
            };
            let curves = [
                Curve::new(
                    format!("node {}", node_name(a)),
                    BAR_COLORS[bar],
                    series_tel(&|f| mag(f, a)),
                ),
                Curve::new(
                    format!("node {}", node_name(b)),
                    RGBColor(0, 0, 0),
                    series_tel(&|f| mag(f, b)),
                ),
            ];
            let fig = if bar == 0 { 13 } else { 15 };
            line_chart(
                root,
                &format!(
                    "Ground contact force at the ends of L{}  [Fig. {fig}]",
                    bar + 1
                ),
                t_desc,
                "contact force |normal + friction| (N)",
                &curves,
                None,
            )
        })?;
        step(&mut out, p);
        let p = save(dir, FIGURES[k + 1], |root| {
            let curves = [Curve::new(
                "axial force (+ pushes the ends apart)",
                BAR_COLORS[bar],
                series_sen(&|f| f64::from(f.force_n[bar])),
            )];
            let fig = if bar == 0 { 14 } else { 16 };
            line_chart(
                root,
                &format!("Element (actuator) force of L{}  [Fig. {fig}]", bar + 1),
                t_desc,
                "axial force (N)",
                &curves,
                None,
            )
        })?;
        step(&mut out, p);
    }

    // String tensions.
    let p = save(dir, FIGURES[10], |root| {
        let mut curves: Vec<Curve> = (0..sixbar_msgs::STRING_COUNT)
            .map(|k| {
                let shade = (60 + 6 * k) as u8;
                Curve::unlabelled(
                    RGBColor(shade, shade + 40, 200),
                    1,
                    series_tel(&|f| f.string_tension_n[k]),
                )
            })
            .collect();
        if let Some(c) = curves.first_mut() {
            c.label = Some("each of S1-S24".into());
        }
        let mean = series_tel(&|f| {
            f.string_tension_n.iter().sum::<f64>() / f.string_tension_n.len() as f64
        });
        curves.push(Curve::new("mean", RGBColor(0, 0, 0), mean));
        line_chart(
            root,
            "String tensions",
            t_desc,
            "tension (N)",
            &curves,
            None,
        )
    })?;
    step(&mut out, p);
    Ok(out)
}

/// Fig. 12: the path on the ground plane with equal scales, the start-end line and the drift.
fn com_path(root: &DrawingArea<BitMapBackend<'_>, Shift>, s: &RunSeries) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let tel = s.gait_telemetry();
    let tel = if tel.is_empty() {
        &s.telemetry[..]
    } else {
        tel
    };
    let pts: Points = tel
        .iter()
        .map(|f| (f.center_of_mass_m[0], f.center_of_mass_m[1]))
        .collect();
    let pts = if pts.len() > 4000 {
        pts.iter().step_by(pts.len() / 2000).copied().collect()
    } else {
        pts
    };
    let xr = padded_range(pts.iter().map(|p| p.0));
    let yr = padded_range(pts.iter().map(|p| p.1));
    // Equal scales: widen the smaller span so that 1 m is as long on both axes.
    let (plot_w, plot_h) = (FIGURE_SIZE.0 as f64 - 90.0, FIGURE_SIZE.1 as f64 - 90.0);
    let scale = ((xr.end - xr.start) / plot_w).max((yr.end - yr.start) / plot_h);
    let (cx, cy) = (0.5 * (xr.start + xr.end), 0.5 * (yr.start + yr.end));
    let xr = (cx - 0.5 * scale * plot_w)..(cx + 0.5 * scale * plot_w);
    let yr = (cy - 0.5 * scale * plot_h)..(cy + 0.5 * scale * plot_h);
    let x_desc = match crate::metrics::Metrics::measure(s) {
        Some(m) => {
            let l = &m.locomotion;
            format!(
                "x (m)      [D = {:.3} m at {:.1} deg; drift from the straight line: largest {:.3} m, final {:+.3} m]",
                l.distance_m, l.direction_deg, l.lateral_drift_max_m, l.lateral_drift_final_m
            )
        }
        None => "x (m)".to_owned(),
    };
    let (xd, yd) = (
        label_decimals(xr.end - xr.start, 10),
        label_decimals(yr.end - yr.start, 10),
    );
    let mut chart = ChartBuilder::on(root)
        .caption(
            "Centre-of-mass path on the ground plane  [Fig. 12]",
            (FONT, 18),
        )
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(62)
        .build_cartesian_2d(xr, yr)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("y (m)")
        .x_label_formatter(&|v| tick_label(*v, xd))
        .y_label_formatter(&|v| tick_label(*v, yd))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(WHITE)
        .bold_line_style(GRID)
        .draw()
        .map_err(e)?;
    let path_style = ShapeStyle::from(&RGBColor(204, 0, 0)).stroke_width(2);
    chart
        .draw_series(LineSeries::new(pts.iter().copied(), path_style))
        .map_err(e)?
        .label("centre of mass")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], path_style));
    if let (Some(&a), Some(&b)) = (pts.first(), pts.last()) {
        let chord = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
        chart
            .draw_series(LineSeries::new([a, b], chord))
            .map_err(e)?
            .label("straight start-end line")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], chord));
        chart
            .draw_series([
                Circle::new(a, 5, ShapeStyle::from(&BLACK).filled()),
                Circle::new(b, 5, ShapeStyle::from(&RGBColor(204, 0, 0)).filled()),
            ])
            .map_err(e)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_spikes_and_order() {
        let mut pts: Points = (0..100_000)
            .map(|i| (i as f64 * 1e-3, (i as f64 * 1e-3).sin()))
            .collect();
        pts[54_321].1 = 42.0;
        pts[70_000].1 = -42.0;
        let d = decimate(&pts, 500);
        assert!(d.len() <= 1500 && d.len() >= 500);
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        assert!(
            d.contains(&pts[54_321]) && d.contains(&pts[70_000]),
            "spikes kept"
        );
        assert_eq!(d[0], pts[0]);
        assert_eq!(decimate(&pts[..10], 500), pts[..10].to_vec());
    }

    #[test]
    fn tick_labels_get_the_decimals_their_step_needs() {
        assert_eq!(label_decimals(60.0, 8), 0); // steps of 10 s
        assert_eq!(label_decimals(0.1, 6), 2); // steps of 0.02 m
        assert_eq!(label_decimals(4.0, 8), 1); // steps of 0.5
        assert_eq!(label_decimals(f64::NAN, 8), 2);
        assert_eq!(tick_label(-0.0001, 1), "0.0");
        assert_eq!(tick_label(-0.05, 1), "-0.1");
        assert_eq!(tick_label(12.0, 0), "12");
    }

    #[test]
    fn ranges_are_padded_and_never_empty() {
        let r = padded_range([1.0, 3.0, f64::NAN].into_iter());
        assert!((r.start - 0.9).abs() < 1e-12 && (r.end - 3.1).abs() < 1e-12);
        let c = padded_range([0.18; 4].into_iter());
        assert!(c.start < 0.18 && c.end > 0.18);
        assert_eq!(padded_range(std::iter::empty()), 0.0..1.0);
    }
}
