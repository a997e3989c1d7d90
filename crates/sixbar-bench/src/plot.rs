//! The round-trip latency distributions as a PNG: the CDF (left) and its tail `1 - CDF` on a
//! log scale (right), one curve per transport, latency on a log axis.

use crate::BenchError;
use crate::stats::cdf_points;
use hdrhistogram::Histogram;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Plotters draws text with the font registered under this family name.
const FONT: &str = "sans-serif";
/// Image size (pixels).
pub const SIZE: (u32, u32) = (1400, 620);

/// Registers the embedded DejaVu Sans once, so text renders without system fonts.
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Fails only for bytes that are not a font; these are a known-good TTF.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// A colour per transport; the sleeping variant (WaitSet, blocking) of each is dashed.
fn colour(name: &str) -> RGBColor {
    match name.split('-').next().unwrap_or("") {
        "sixbar" => RGBColor(210, 25, 25),
        "iceoryx2" => RGBColor(235, 140, 0),
        "uds" => RGBColor(30, 90, 210),
        "udp" => RGBColor(20, 150, 60),
        "crossbeam" => RGBColor(130, 60, 180),
        _ => RGBColor(80, 80, 80),
    }
}

fn dashed(name: &str) -> bool {
    !name.ends_with("busy-poll")
}

/// Latency axis labels: `0.5`, `1`, `10`, `1000` microseconds.
fn us_label(v: &f64) -> String {
    if *v >= 1.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

fn plot_err(e: impl std::fmt::Display) -> BenchError {
    BenchError::Plot(e.to_string())
}

/// Writes the PNG of `curves` (name, round-trip histogram in ns) to `path`, with `title`.
pub fn latency_cdf(
    path: &Path,
    title: &str,
    curves: &[(String, &Histogram<u64>)],
) -> Result<(), BenchError> {
    register_font();
    let series: Vec<(String, Vec<(f64, f64)>)> = curves
        .iter()
        .filter(|(_, h)| !h.is_empty())
        .map(|(n, h)| {
            (
                n.clone(),
                cdf_points(h)
                    .into_iter()
                    .map(|(ns, f)| (ns / 1000.0, f))
                    .collect(),
            )
        })
        .collect();
    if series.is_empty() {
        return Err(BenchError::Plot("no round-trip samples to plot".into()));
    }
    let (lo, hi) = series
        .iter()
        .flat_map(|(_, pts)| pts.iter().map(|p| p.0))
        .fold((f64::MAX, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
    // whole decades around the data
    let x_range =
        10f64.powf(lo.max(1e-3).log10().floor())..10f64.powf(hi.max(lo * 10.0).log10().ceil());
    // the tail axis reaches down to one sample of the largest curve
    let n = curves
        .iter()
        .map(|(_, h)| h.len())
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let tail_floor = 10f64.powf((1.0 / n).log10().floor());

    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(title, (FONT, 22)).map_err(plot_err)?;
    let (left, right) = root.split_horizontally(SIZE.0 / 2);

    let mut cdf = ChartBuilder::on(&left)
        .caption("CDF", (FONT, 18))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(x_range.clone().log_scale(), 0.0..1.0)
        .map_err(plot_err)?;
    cdf.configure_mesh()
        .x_desc("round trip (us, log scale)")
        .y_desc("fraction of round trips <= x")
        .x_label_formatter(&us_label)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;

    let mut tail = ChartBuilder::on(&right)
        .caption("tail: 1 - CDF", (FONT, 18))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(x_range.log_scale(), (tail_floor..1.0).log_scale())
        .map_err(plot_err)?;
    tail.configure_mesh()
        .x_desc("round trip (us, log scale)")
        .y_desc("fraction of round trips > x")
        .x_label_formatter(&us_label)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;

    for (name, pts) in &series {
        let c = colour(name);
        let width = if name.starts_with("sixbar") { 3 } else { 2 };
        let style = ShapeStyle {
            color: c.to_rgba(),
            filled: false,
            stroke_width: width,
        };
        // the step function's upper edge: P(X > x) just after each recorded value
        let tail_pts: Vec<_> = pts
            .iter()
            .filter(|p| p.1 < 1.0)
            .map(|&(x, f)| (x, (1.0 - f).max(tail_floor)))
            .collect();
        if dashed(name) {
            cdf.draw_series(DashedLineSeries::new(pts.iter().copied(), 7, 4, style))
                .map_err(plot_err)?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 24, y)], 5, 3, style)
                });
            tail.draw_series(DashedLineSeries::new(tail_pts, 7, 4, style))
                .map_err(plot_err)?;
        } else {
            cdf.draw_series(LineSeries::new(pts.iter().copied(), style))
                .map_err(plot_err)?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            tail.draw_series(LineSeries::new(tail_pts, style))
                .map_err(plot_err)?;
        }
    }
    cdf.configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, 13))
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::{latency_histogram, record};

    #[test]
    fn writes_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cdf.png");
        let mut a = latency_histogram();
        let mut b = latency_histogram();
        for i in 0..5_000u64 {
            record(&mut a, 1_000 + (i * 37) % 800);
            record(
                &mut b,
                4_000 + (i * 91) % 9_000 + if i % 1000 == 0 { 200_000 } else { 0 },
            );
        }
        latency_cdf(
            &path,
            "test",
            &[("sixbar-busy-poll".into(), &a), ("udp-blocking".into(), &b)],
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    }

    #[test]
    fn nothing_to_plot_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let empty = latency_histogram();
        let r = latency_cdf(&dir.path().join("x.png"), "t", &[("a".into(), &empty)]);
        assert!(matches!(r, Err(BenchError::Plot(_))));
    }

    #[test]
    fn styles_pair_the_modes() {
        assert_eq!(colour("uds-busy-poll"), colour("uds-blocking"));
        assert!(!dashed("uds-busy-poll") && dashed("uds-blocking") && dashed("sixbar-waitset"));
        assert_ne!(colour("sixbar-waitset"), colour("iceoryx2-raw-waitset"));
        assert_eq!(
            (us_label(&10.0), us_label(&0.5)),
            ("10".to_string(), "0.5".to_string())
        );
    }
}
