//! `sixbar report`: the paper's figures, the section 3.2 metrics and an animation, from a log.
//!
//! | file | paper | content |
//! | --- | --- | --- |
//! | `fig06_07_bar_lengths.png` | Fig. 6, 7 | measured and commanded length of each bar against time |
//! | `fig08a_com_displacement.png` | Fig. 8a | centre-of-mass displacement (x, y, z) from the gait start |
//! | `fig08b_node_x.png` | Fig. 8b | x displacement of each node |
//! | `fig09_l1_velocity.png` | Fig. 9 | velocity of the centre of bar L1 (x component and magnitude) |
//! | `fig11_com_x.png` | Fig. 11 | centre-of-mass x against time, with the paper's mean speed |
//! | `fig12_com_path.png` | Fig. 12 | centre-of-mass path on the ground plane, start-end line, drift |
//! | `fig13_contact_force_L1.png`, `fig15_contact_force_L6.png` | Fig. 13, 15 | ground contact force at the bar's two end nodes |
//! | `fig14_element_force_L1.png`, `fig16_element_force_L6.png` | Fig. 14, 16 | axial (actuator) force of the bar |
//! | `string_tensions.png` | - | the 24 string tensions |
//! | `metrics.md` | section 3.2 | measured metrics beside the paper's claims |
//! | `fig10_snapshots.png` | Fig. 10 | the robot at the start of each 5 s window |
//! | `animation.gif` | Fig. 10 | the robot rolling, fixed oblique view |

mod animation;
mod figures;

pub use animation::{AnimationOptions, GifStats, render_gif, render_snapshots, slowest_speedup};
pub use figures::{FIGURES, render_figures};

use crate::metrics::Metrics;
use crate::series::RunSeries;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// Why a report could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Drawing failed (plotters).
    #[error("drawing {file}: {message}")]
    Draw {
        /// The figure being drawn.
        file: String,
        /// plotters' error.
        message: String,
    },
    /// Writing a file failed.
    #[error("writing {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The log has no data for the report.
    #[error("{0}")]
    NoData(String),
}

/// Plotters draws text with the font registered under this family name.
pub(crate) const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans with plotters once, so text renders without system
/// fonts (no fontconfig, nothing to install).
pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // Fails only for bytes that are not a font; these are a known-good TTF.
        let _ = plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font(
            FONT,
            plotters::style::FontStyle::Bold,
            dejavu::sans::bold(),
        );
    });
}

/// Writes an RGB buffer as PNG with the strongest deflate and adaptive row filters (figures
/// of thin lines on white compress about 2x better than with the defaults).
pub(crate) fn write_png(path: &Path, rgb: &[u8], (w, h): (u32, u32)) -> Result<(), ReportError> {
    use image::ImageEncoder as _;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let io = |source: std::io::Error| ReportError::Io {
        path: path.to_owned(),
        source,
    };
    let file = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    PngEncoder::new_with_quality(file, CompressionType::Best, FilterType::Adaptive)
        .write_image(rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| ReportError::Draw {
            file: path.display().to_string(),
            message: e.to_string(),
        })
}

/// Size of the PNG figures (pixels).
pub const FIGURE_SIZE: (u32, u32) = (800, 500);

/// Writes `metrics.md` for `series`; returns its path and the metrics (`None` if the log has no
/// telemetry after the gait start).
pub fn write_metrics(
    series: &RunSeries,
    dir: &Path,
) -> Result<(PathBuf, Option<Metrics>), ReportError> {
    let path = dir.join("metrics.md");
    let metrics = Metrics::measure(series);
    let h = &series.header;
    let mut text = format!(
        "# Locomotion metrics (paper section 3.2)\n\nRun: `{}` by {}; string law {}, physics step {} s, control period {} us.\n\n",
        if h.source.is_empty() { "?" } else { &h.source },
        if h.tool.is_empty() { "?" } else { &h.tool },
        if h.string_law.is_empty() {
            "?"
        } else {
            &h.string_law
        },
        h.dt_s,
        h.control_period_us
    );
    match &metrics {
        Some(m) => text.push_str(&m.markdown()),
        None => {
            text.push_str("The log has no telemetry after the gait start: nothing to measure.\n")
        }
    }
    std::fs::write(&path, text).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    Ok((path, metrics))
}
