//! The robot rolling, as an animated GIF: bars thick, strings thin, ground contacts marked, from
//! a fixed oblique view (orthographic). The camera stays put when the whole run fits in the
//! picture at a readable scale, and otherwise follows the centre of mass along the ground with
//! the same view direction.
//!
//! Frames are drawn with plotters into an RGB buffer and mapped onto a fixed 256-colour palette
//! (the 6x6x6 colour cube plus a grey ramp: O(1) per pixel, no per-frame quantiser), and only
//! the rectangle that changed since the previous frame is written, with unchanged pixels inside
//! it transparent; that keeps a 60 s run to a few megabytes.

use super::figures::BAR_COLORS;
use super::{FONT, ReportError, register_font};
use crate::series::RunSeries;
use plotters::prelude::*;
use sixbar_model::{BARS, CORRECTED_STRINGS, NODE_COUNT};
use sixbar_msgs::TelemetryFrame;
use std::borrow::Cow;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// Animation settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnimationOptions {
    /// Picture size (pixels).
    pub size: (u32, u32),
    /// Frames per second of playback.
    pub fps: u32,
    /// Simulated seconds per second of playback.
    pub speedup: f64,
    /// View azimuth (degrees; 0 looks along +y, i.e. from the -y side).
    pub azimuth_deg: f64,
    /// View elevation above the ground plane (degrees).
    pub elevation_deg: f64,
    /// Smallest scale (pixels per metre, for a picture 400 px high; proportional to the
    /// height otherwise) at which the camera stays fixed for the whole run; below it the camera
    /// follows the robot at this scale.
    pub min_scale_px_per_m: f64,
}

impl Default for AnimationOptions {
    fn default() -> Self {
        Self {
            size: (640, 400),
            fps: 10,
            speedup: 2.0,
            azimuth_deg: 25.0,
            elevation_deg: 22.0,
            min_scale_px_per_m: 420.0,
        }
    }
}

/// Orthographic camera: `forward` into the scene, `right` and `up` span the picture.
#[derive(Clone, Copy, Debug)]
struct Camera {
    right: [f64; 3],
    up: [f64; 3],
    forward: [f64; 3],
    target: [f64; 3],
    scale: f64,
    center: (f64, f64),
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Camera {
    fn new(o: &AnimationOptions) -> Self {
        let (az, el) = (o.azimuth_deg.to_radians(), o.elevation_deg.to_radians());
        let forward = [el.cos() * az.sin(), el.cos() * az.cos(), -el.sin()];
        // right = forward x z, up = right x forward
        let right = [forward[1], -forward[0], 0.0];
        let n = (right[0] * right[0] + right[1] * right[1]).sqrt();
        let right = [right[0] / n, right[1] / n, 0.0];
        let up = [
            right[1] * forward[2] - right[2] * forward[1],
            right[2] * forward[0] - right[0] * forward[2],
            right[0] * forward[1] - right[1] * forward[0],
        ];
        Self {
            right,
            up,
            forward,
            target: [0.0; 3],
            scale: 1.0,
            center: (o.size.0 as f64 / 2.0, o.size.1 as f64 / 2.0),
        }
    }

    /// Picture coordinates of world point `p` (unscaled, relative to the target).
    fn plane(&self, p: [f64; 3]) -> (f64, f64) {
        let d = [
            p[0] - self.target[0],
            p[1] - self.target[1],
            p[2] - self.target[2],
        ];
        (dot(d, self.right), dot(d, self.up))
    }

    fn project_f(&self, p: [f64; 3]) -> (f64, f64) {
        let (u, v) = self.plane(p);
        (
            self.center.0 + self.scale * u,
            self.center.1 - self.scale * v,
        )
    }

    fn project(&self, p: [f64; 3]) -> (i32, i32) {
        let (x, y) = self.project_f(p);
        (x.round() as i32, y.round() as i32)
    }

    /// The visible part of the segment `a`-`b` in pixels, if any (plotters clamps points, not
    /// segments, so long lines must be clipped before drawing).
    fn clipped(&self, a: [f64; 3], b: [f64; 3], (w, h): (u32, u32)) -> Option<Vec<(i32, i32)>> {
        let (p, q) = (self.project_f(a), self.project_f(b));
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        // Liang-Barsky against [0, w-1] x [0, h-1]
        for (num, den) in [
            (p.0, -dx),
            (f64::from(w - 1) - p.0, dx),
            (p.1, -dy),
            (f64::from(h - 1) - p.1, dy),
        ] {
            if den == 0.0 {
                if num < 0.0 {
                    return None;
                }
            } else {
                let t = num / den;
                if den < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        (t0 <= t1).then(|| {
            let at = |t: f64| ((p.0 + t * dx).round() as i32, (p.1 + t * dy).round() as i32);
            vec![at(t0), at(t1)]
        })
    }

    fn depth(&self, p: [f64; 3]) -> f64 {
        dot(
            [
                p[0] - self.target[0],
                p[1] - self.target[1],
                p[2] - self.target[2],
            ],
            self.forward,
        )
    }
}

/// Palette index of an RGB colour: the 6x6x6 cube (0..216) or, for near-greys, a 39-step grey
/// ramp (216..255). Index 255 is kept for "unchanged" (transparent).
fn palette_index(r: u8, g: u8, b: u8) -> u8 {
    let (hi, lo) = (r.max(g).max(b), r.min(g).min(b));
    if hi - lo < 12 {
        let v = (u16::from(r) + u16::from(g) + u16::from(b)) / 3;
        return 216 + ((v * 38 + 127) / 255) as u8;
    }
    let q = |v: u8| (u16::from(v) + 25) / 51;
    (36 * q(r) + 6 * q(g) + q(b)) as u8
}

const TRANSPARENT: u8 = 255;

fn palette() -> Vec<u8> {
    let mut p = Vec::with_capacity(768);
    for r in 0..6u8 {
        for g in 0..6u8 {
            for b in 0..6u8 {
                p.extend_from_slice(&[r * 51, g * 51, b * 51]);
            }
        }
    }
    for k in 0..39u16 {
        let v = (k * 255 / 38) as u8;
        p.extend_from_slice(&[v, v, v]);
    }
    p.extend_from_slice(&[255, 0, 255]); // transparent slot, never shown
    p
}

fn nodes_of(f: &TelemetryFrame) -> [[f64; 3]; NODE_COUNT] {
    f.node_position_m
}

/// Picks the telemetry frames to show: one per playback frame, nearest in time.
fn sample(frames: &[TelemetryFrame], o: &AnimationOptions) -> Vec<usize> {
    if frames.is_empty() {
        return Vec::new();
    }
    let step_us = (o.speedup / f64::from(o.fps.max(1)) * 1e6).max(1.0);
    let mut picks = vec![0];
    let mut next = frames[0].time_us as f64 + step_us;
    for (i, f) in frames.iter().enumerate().skip(1) {
        if f.time_us as f64 >= next {
            picks.push(i);
            while next <= f.time_us as f64 {
                next += step_us;
            }
        }
    }
    picks
}

/// Median interval between the telemetry frames (us), `None` with fewer than two.
fn telemetry_interval_us(frames: &[TelemetryFrame]) -> Option<u64> {
    let mut d: Vec<u64> = frames
        .windows(2)
        .map(|w| w[1].time_us.saturating_sub(w[0].time_us))
        .collect();
    d.sort_unstable();
    d.get(d.len() / 2).copied()
}

/// The slowest `--speedup` the recorded telemetry gives at `fps` frames per second: one
/// telemetry frame per playback frame (`fps` x the median telemetry interval). `None` with
/// fewer than two telemetry frames.
pub fn slowest_speedup(frames: &[TelemetryFrame], fps: u32) -> Option<f64> {
    telemetry_interval_us(frames).map(|us| us as f64 * 1e-6 * f64::from(fps))
}

/// What [`render_gif`] produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GifStats {
    /// Frames in the GIF.
    pub frames: usize,
    /// Playback time (s): the sum of the frame delays.
    pub duration_s: f64,
    /// Frames per second of playback, on average (the delays are whole centiseconds).
    pub fps: f64,
    /// Simulated seconds per second of playback, from the first frame to the last.
    pub speedup: f64,
}

/// The delay of each frame (centiseconds): frame `k` is shown from its simulated time over
/// the speedup, rounded on the cumulative time so that the playback keeps the run's pace
/// (e.g. 3, 4, 3 cs at 30 fps); the last one for one playback period.
fn delays_cs(times_us: &[u64], o: &AnimationOptions) -> Vec<u16> {
    let Some(&t0) = times_us.first() else {
        return Vec::new();
    };
    let at_cs = |t: u64| ((t - t0) as f64 * 1e-4 / o.speedup).round();
    let mut out: Vec<u16> = times_us
        .windows(2)
        .map(|w| (at_cs(w[1]) - at_cs(w[0])).clamp(2.0, f64::from(u16::MAX)) as u16)
        .collect();
    out.push((100.0 / f64::from(o.fps.max(1))).round().max(2.0) as u16);
    out
}

/// Renders `animation.gif`-style output of the run to `path`; `progress(done, total)` per frame.
/// Refuses a speedup slower than the telemetry gives ([`slowest_speedup`]).
pub fn render_gif(
    s: &RunSeries,
    path: &Path,
    o: &AnimationOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<GifStats, ReportError> {
    let frames = &s.telemetry;
    if let Some(slowest) = slowest_speedup(frames, o.fps)
        && o.speedup < slowest * (1.0 - 1e-9)
    {
        return Err(ReportError::NoData(format!(
            "speedup {} is slower than the recorded telemetry gives at {} fps: with a frame \
             every {} s of the run the slowest is {slowest}x (a larger speedup or fewer fps)",
            o.speedup,
            o.fps,
            slowest / f64::from(o.fps)
        )));
    }
    let picks = sample(frames, o);
    if picks.is_empty() {
        return Err(ReportError::NoData(
            "the log has no telemetry frames to animate".into(),
        ));
    }
    let times: Vec<u64> = picks.iter().map(|&i| frames[i].time_us).collect();
    let delays = delays_cs(&times, o);
    register_font();
    let (w, h) = o.size;
    let err = |message: String| ReportError::Draw {
        file: path.display().to_string(),
        message,
    };
    let io_err = |source: std::io::Error| ReportError::Io {
        path: path.to_owned(),
        source,
    };

    // Fixed camera if the whole run fits at a readable scale, else follow the robot.
    let mut cam = Camera::new(o);
    let (mut umin, mut umax, mut vmin, mut vmax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for &i in &picks {
        for p in nodes_of(&frames[i]) {
            for q in [p, [p[0], p[1], 0.0]] {
                let (u, v) = cam.plane(q);
                umin = umin.min(u);
                umax = umax.max(u);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
    }
    let margin = 0.85;
    let fit = (margin * f64::from(w) / (umax - umin).max(1e-6))
        .min(margin * f64::from(h - 40) / (vmax - vmin).max(1e-6));
    let min_scale = o.min_scale_px_per_m * f64::from(h) / 400.0;
    let follow = fit < min_scale;
    // Fixed camera: fit the run, but never magnify the robot beyond ~60% of the height.
    cam.scale = if follow {
        min_scale
    } else {
        fit.min(1.6 * min_scale)
    };
    if !follow {
        // centre the bounding box of the whole run
        let (uc, vc) = (0.5 * (umin + umax), 0.5 * (vmin + vmax));
        cam.center = (
            f64::from(w) / 2.0 - cam.scale * uc,
            (f64::from(h) + 30.0) / 2.0 + cam.scale * vc,
        );
    }

    let file = File::create(path).map_err(io_err)?;
    let mut enc = gif::Encoder::new(BufWriter::new(file), w as u16, h as u16, &palette())
        .map_err(|e| err(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| err(e.to_string()))?;

    let mut rgb = vec![255u8; (w * h * 3) as usize];
    let mut prev: Option<Vec<u8>> = None;
    let mut idx = vec![0u8; (w * h) as usize];
    let com_trail: Vec<[f64; 3]> = picks.iter().map(|&i| frames[i].center_of_mass_m).collect();
    let radius = s.header.robot.bar_radius_m;
    for (k, &i) in picks.iter().enumerate() {
        let f = &frames[i];
        if follow {
            // Page-flipping camera: it stays put until the robot nears an edge, then jumps so
            // that the robot re-enters on the trailing side. Between jumps only the robot's
            // pixels change, which keeps the GIF small and the ground readable.
            let com = [f.center_of_mass_m[0], f.center_of_mass_m[1], 0.0];
            let (u, v) = cam.plane(com);
            let (du, dv) = (cam.scale * u, cam.scale * v);
            if k == 0 || du.abs() > 0.32 * f64::from(w) || dv.abs() > 0.25 * f64::from(h) {
                let lead = if k == 0 {
                    0.0
                } else {
                    0.25 * f64::from(w) / cam.scale * du.signum()
                };
                cam.target = [
                    com[0] + lead * cam.right[0],
                    com[1] + lead * cam.right[1],
                    0.0,
                ];
                cam.center = (
                    f64::from(w) / 2.0,
                    (f64::from(h) + 30.0) / 2.0 + 0.1 * cam.scale,
                );
            }
        }
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            draw_scene(
                &root,
                &cam,
                s,
                f,
                &com_trail[..=k],
                radius,
                Decor {
                    caption: true,
                    legend: true,
                },
            )
            .map_err(err)?;
            root.present().map_err(|e| err(e.to_string()))?;
        }
        for (p, px) in idx.iter_mut().zip(rgb.chunks_exact(3)) {
            *p = palette_index(px[0], px[1], px[2]);
        }
        write_delta(&mut enc, &idx, prev.as_deref(), (w, h), delays[k])
            .map_err(|e| err(e.to_string()))?;
        match &mut prev {
            Some(p) => p.copy_from_slice(&idx),
            None => prev = Some(idx.clone()),
        }
        progress(k + 1, picks.len());
    }
    enc.into_inner()
        .map_err(|e| err(e.to_string()))?
        .into_inner()
        .map_err(|e| io_err(e.into_error()))?;
    let total_cs: u64 = delays.iter().map(|&d| u64::from(d)).sum();
    let duration_s = total_cs as f64 / 100.0;
    let shown_cs = total_cs - u64::from(*delays.last().unwrap_or(&0));
    let run_s = (times[times.len() - 1] - times[0]) as f64 * 1e-6;
    Ok(GifStats {
        frames: picks.len(),
        duration_s,
        fps: picks.len() as f64 / duration_s,
        speedup: if shown_cs > 0 {
            run_s / (shown_cs as f64 / 100.0)
        } else {
            o.speedup
        },
    })
}

/// Writes the part of `idx` that differs from `prev` (the whole frame for the first).
fn write_delta<W: std::io::Write>(
    enc: &mut gif::Encoder<W>,
    idx: &[u8],
    prev: Option<&[u8]>,
    (w, h): (u32, u32),
    delay_cs: u16,
) -> Result<(), gif::EncodingError> {
    let (w, h) = (w as usize, h as usize);
    let (mut x0, mut y0, mut x1, mut y1) = (0, 0, w, h);
    if let Some(prev) = prev {
        let (mut a, mut b, mut c, mut d) = (w, h, 0, 0);
        for y in 0..h {
            let row = &idx[y * w..(y + 1) * w];
            let prow = &prev[y * w..(y + 1) * w];
            if row == prow {
                continue;
            }
            let first = row.iter().zip(prow).position(|(p, q)| p != q).unwrap_or(0);
            let last = w - row
                .iter()
                .rev()
                .zip(prow.iter().rev())
                .position(|(p, q)| p != q)
                .unwrap_or(0);
            a = a.min(first);
            c = c.max(last);
            b = b.min(y);
            d = d.max(y + 1);
        }
        if c <= a {
            // nothing changed: a 1x1 transparent frame keeps the timing
            (a, b, c, d) = (0, 0, 1, 1);
        }
        (x0, y0, x1, y1) = (a, b, c, d);
    }
    let mut buf = Vec::with_capacity((x1 - x0) * (y1 - y0));
    for y in y0..y1 {
        for x in x0..x1 {
            let v = idx[y * w + x];
            buf.push(match prev {
                Some(p) if p[y * w + x] == v => TRANSPARENT,
                _ => v,
            });
        }
    }
    let frame = gif::Frame {
        left: x0 as u16,
        top: y0 as u16,
        width: (x1 - x0) as u16,
        height: (y1 - y0) as u16,
        delay: delay_cs,
        dispose: gif::DisposalMethod::Keep,
        transparent: prev.map(|_| TRANSPARENT),
        buffer: Cow::Owned(buf),
        ..gif::Frame::default()
    };
    enc.write_frame(&frame)
}

/// What to draw besides the robot.
#[derive(Clone, Copy)]
struct Decor {
    /// The caption line (time and position) at the top.
    caption: bool,
    /// The colour legend at the bottom.
    legend: bool,
}

fn draw_scene<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    cam: &Camera,
    s: &RunSeries,
    f: &TelemetryFrame,
    trail: &[[f64; 3]],
    radius_m: f64,
    decor: Decor,
) -> Result<(), String> {
    let (w, h) = root.dim_in_pixel();
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;

    // Ground grid: 0.1 m squares around the view target.
    let grid = RGBColor(215, 215, 215);
    let span = (f64::from(w.max(h)) / cam.scale * 1.6 / 0.1).ceil() as i64;
    let (gx, gy) = (
        (cam.target[0] / 0.1).round() as i64,
        (cam.target[1] / 0.1).round() as i64,
    );
    for k in -span..=span {
        let a = (gx + k) as f64 * 0.1;
        let b = (gy + k) as f64 * 0.1;
        let (y_lo, y_hi) = ((gy - span) as f64 * 0.1, (gy + span) as f64 * 0.1);
        let (x_lo, x_hi) = ((gx - span) as f64 * 0.1, (gx + span) as f64 * 0.1);
        let style = if (gx + k) % 10 == 0 {
            ShapeStyle::from(&RGBColor(170, 170, 170))
        } else {
            ShapeStyle::from(&grid)
        };
        if let Some(seg) = cam.clipped([a, y_lo, 0.0], [a, y_hi, 0.0], (w, h)) {
            root.draw(&PathElement::new(seg, style)).map_err(e)?;
        }
        let style = if (gy + k) % 10 == 0 {
            ShapeStyle::from(&RGBColor(170, 170, 170))
        } else {
            ShapeStyle::from(&grid)
        };
        if let Some(seg) = cam.clipped([x_lo, b, 0.0], [x_hi, b, 0.0], (w, h)) {
            root.draw(&PathElement::new(seg, style)).map_err(e)?;
        }
    }

    // Centre-of-mass trail on the ground and the shadow of the COM.
    let trail_style = ShapeStyle::from(&RGBColor(255, 102, 102)).stroke_width(2);
    for pair in trail.windows(2) {
        if let Some(seg) = cam.clipped(
            [pair[0][0], pair[0][1], 0.0],
            [pair[1][0], pair[1][1], 0.0],
            (w, h),
        ) {
            root.draw(&PathElement::new(seg, trail_style)).map_err(e)?;
        }
    }

    // Strings thin, then bars thick from far to near, then nodes.
    let n = nodes_of(f);
    for &(a, b) in CORRECTED_STRINGS.iter() {
        root.draw(&PathElement::new(
            vec![cam.project(n[a]), cam.project(n[b])],
            ShapeStyle::from(&RGBColor(51, 102, 153)).stroke_width(1),
        ))
        .map_err(e)?;
    }
    let mut bars: Vec<usize> = (0..BARS.len()).collect();
    let mid = |i: usize| {
        let (a, b) = BARS[i];
        cam.depth([
            0.5 * (n[a][0] + n[b][0]),
            0.5 * (n[a][1] + n[b][1]),
            0.5 * (n[a][2] + n[b][2]),
        ])
    };
    bars.sort_by(|&i, &j| mid(j).total_cmp(&mid(i)));
    let bar_px = ((2.0 * radius_m * cam.scale).round() as u32).clamp(3, 12);
    for i in bars {
        let (a, b) = BARS[i];
        root.draw(&PathElement::new(
            vec![cam.project(n[a]), cam.project(n[b])],
            ShapeStyle::from(&BAR_COLORS[i]).stroke_width(bar_px),
        ))
        .map_err(e)?;
    }
    for (i, p) in n.iter().enumerate() {
        let touching = f.ground_contact & (1 << i) != 0;
        let c = cam.project(*p);
        if touching {
            let g = cam.project([p[0], p[1], 0.0]);
            root.draw(&Circle::new(
                g,
                bar_px as i32 + 3,
                ShapeStyle::from(&RGBColor(204, 0, 0)).stroke_width(2),
            ))
            .map_err(e)?;
            root.draw(&Circle::new(
                c,
                (bar_px / 2 + 2) as i32,
                ShapeStyle::from(&RGBColor(204, 0, 0)).filled(),
            ))
            .map_err(e)?;
        } else {
            root.draw(&Circle::new(
                c,
                (bar_px / 2 + 1) as i32,
                ShapeStyle::from(&BLACK).filled(),
            ))
            .map_err(e)?;
        }
    }

    // Caption and legend.
    let t = s.plant_s(f.time_us);
    let com = f.center_of_mass_m;
    if decor.caption {
        let text = format!(
            "t = {t:6.2} s    centre of mass x = {:+.3} m, y = {:+.3} m",
            com[0], com[1]
        );
        root.draw(&Text::new(
            text,
            (10, 8),
            (FONT, 15).into_font().color(&BLACK),
        ))
        .map_err(e)?;
    } else {
        root.draw(&Text::new(
            format!("t = {t:.1} s"),
            (6, 4),
            (FONT, 13).into_font().color(&BLACK),
        ))
        .map_err(e)?;
    }
    if !decor.legend {
        return Ok(());
    }
    let mut x = 10;
    for (i, c) in BAR_COLORS.iter().enumerate() {
        let y = h as i32 - 18;
        root.draw(&PathElement::new(
            vec![(x, y), (x + 18, y)],
            ShapeStyle::from(c).stroke_width(5),
        ))
        .map_err(e)?;
        root.draw(&Text::new(
            format!("L{}", i + 1),
            (x + 22, y - 7),
            (FONT, 13).into_font().color(&BLACK),
        ))
        .map_err(e)?;
        x += 52;
    }
    root.draw(&Circle::new(
        (x + 6, h as i32 - 18),
        5,
        ShapeStyle::from(&RGBColor(204, 0, 0)).filled(),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        "ground contact",
        (x + 16, h as i32 - 25),
        (FONT, 13).into_font().color(&BLACK),
    ))
    .map_err(e)?;
    Ok(())
}

/// Fig. 10 style: snapshots of the robot at `times_s` (seconds from the gait start), in a grid
/// of `cols` columns, each panel centred on the robot, all at the same scale. Written as PNG.
pub fn render_snapshots(
    s: &RunSeries,
    path: &Path,
    times_s: &[f64],
    cols: usize,
    size: (u32, u32),
    o: &AnimationOptions,
) -> Result<(), ReportError> {
    let frames = &s.telemetry;
    if frames.is_empty() || times_s.is_empty() {
        return Err(ReportError::NoData(
            "the log has no telemetry frames to draw".into(),
        ));
    }
    register_font();
    let err = |message: String| ReportError::Draw {
        file: path.display().to_string(),
        message,
    };
    let cols = cols.clamp(1, times_s.len());
    let rows = times_s.len().div_ceil(cols);
    let mut rgb = vec![255u8; (size.0 * size.1 * 3) as usize];
    let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let panels = root.split_evenly((rows, cols));
    let (pw, ph) = (
        f64::from(size.0) / cols as f64,
        f64::from(size.1) / rows as f64,
    );
    // One scale for all panels: the largest robot extent over the chosen frames.
    let mut cam = Camera::new(o);
    let picks: Vec<&TelemetryFrame> = times_s
        .iter()
        .map(|&t| {
            frames
                .iter()
                .min_by(|a, b| {
                    (s.plant_s(a.time_us) - t)
                        .abs()
                        .total_cmp(&(s.plant_s(b.time_us) - t).abs())
                })
                .unwrap_or(&frames[0])
        })
        .collect();
    let mut extent: f64 = 1e-3;
    for f in &picks {
        cam.target = [f.center_of_mass_m[0], f.center_of_mass_m[1], 0.0];
        for p in nodes_of(f) {
            let (u, v) = cam.plane(p);
            extent = extent.max(u.abs() / pw).max(v.abs() / ph);
        }
    }
    cam.scale = 0.42 / extent;
    let trail: Vec<[f64; 3]> = s
        .gait_telemetry()
        .iter()
        .map(|f| f.center_of_mass_m)
        .collect();
    for (panel, f) in panels.iter().zip(&picks) {
        cam.target = [f.center_of_mass_m[0], f.center_of_mass_m[1], 0.0];
        cam.center = (pw / 2.0, ph / 2.0 + 0.05 * ph);
        let upto = trail
            .iter()
            .position(|c| *c == f.center_of_mass_m)
            .map_or(0, |i| i + 1);
        draw_scene(
            panel,
            &cam,
            s,
            f,
            &trail[..upto],
            s.header.robot.bar_radius_m,
            Decor {
                caption: false,
                legend: false,
            },
        )
        .map_err(err)?;
        panel
            .draw(&Rectangle::new(
                [(0, 0), (pw as i32 - 1, ph as i32 - 1)],
                ShapeStyle::from(&RGBColor(200, 200, 200)),
            ))
            .map_err(|e| err(e.to_string()))?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    drop(panels);
    drop(root);
    super::write_png(path, &rgb, size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_maps_the_drawing_colours_exactly() {
        let pal = palette();
        assert_eq!(pal.len(), 768);
        for c in BAR_COLORS
            .iter()
            .chain([&RGBColor(204, 0, 0), &RGBColor(51, 102, 153)])
        {
            let i = palette_index(c.0, c.1, c.2) as usize;
            assert_eq!(&pal[3 * i..3 * i + 3], &[c.0, c.1, c.2], "{c:?}");
        }
        for v in [0u8, 255, 215, 170] {
            let i = palette_index(v, v, v) as usize;
            assert!((216..255).contains(&i));
            assert!(
                (i32::from(pal[3 * i]) - i32::from(v)).abs() <= 4,
                "grey {v}"
            );
        }
    }

    #[test]
    fn segments_are_clipped_to_the_picture() {
        let mut cam = Camera::new(&AnimationOptions {
            azimuth_deg: 0.0,
            elevation_deg: 90.0,
            ..Default::default()
        });
        cam.scale = 100.0;
        cam.center = (50.0, 50.0);
        // a long horizontal line through the middle of a 101 x 101 picture
        let seg = cam
            .clipped([-10.0, 0.0, 0.0], [10.0, 0.0, 0.0], (101, 101))
            .unwrap();
        assert_eq!(seg, vec![(0, 50), (100, 50)]);
        // entirely outside
        assert!(
            cam.clipped([-10.0, 5.0, 0.0], [10.0, 5.0, 0.0], (101, 101))
                .is_none()
        );
        // inside stays as it is
        assert_eq!(
            cam.clipped([-0.1, 0.0, 0.0], [0.2, 0.0, 0.0], (101, 101))
                .unwrap(),
            vec![(40, 50), (70, 50)]
        );
    }

    #[test]
    fn camera_looks_down_on_the_ground_from_the_minus_y_side() {
        let cam = Camera::new(&AnimationOptions {
            azimuth_deg: 0.0,
            elevation_deg: 30.0,
            ..Default::default()
        });
        let (u, v) = cam.plane([1.0, 0.0, 0.0]);
        assert!(
            (u - 1.0).abs() < 1e-12 && v.abs() < 1e-12,
            "x is to the right"
        );
        let (_, v_up) = cam.plane([0.0, 0.0, 1.0]);
        let (_, v_far) = cam.plane([0.0, 1.0, 0.0]);
        assert!(
            v_up > 0.8 && v_far > 0.0 && v_far < v_up,
            "z up, far ground higher"
        );
        assert!(cam.depth([0.0, 1.0, 0.0]) > cam.depth([0.0, -1.0, 0.0]));
    }
}
