//! `plot`: small, domain-free plotting helpers on top of `plotters`.
//!
//! Three kinds of figure cover what Aerodash draws: line charts (learning curves, speed profiles),
//! path views (a 3-D path seen from the top, from the side and in perspective) and histograms
//! (time-ratio distributions). Several line charts can share one image as a grid of panels. The
//! output format follows the file extension: `.png` (bitmap) or `.svg`.
//!
//! Text is rendered with the bundled DejaVu Sans font (`assets/DejaVuSans.ttf`, Bitstream Vera /
//! DejaVu licence in `assets/DejaVuSans.LICENSE`) through plotters' pure-Rust `ab_glyph` backend, so
//! no system font library is needed.

#![forbid(unsafe_code)]

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// Errors from drawing or writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The file extension is neither `.png` nor `.svg`.
    #[error("unsupported plot format for `{0}` (use .png or .svg)")]
    Format(String),
    /// Nothing to draw (every series empty or non-finite).
    #[error("nothing to plot in `{0}`: every series is empty or non-finite")]
    Empty(String),
    /// plotters failed (backend or I/O error).
    #[error("drawing `{path}` failed: {msg}")]
    Draw {
        /// The image file.
        path: String,
        /// plotters' message.
        msg: String,
    },
}

/// One named line of (x, y) points.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend entry.
    pub name: String,
    /// (x, y) points in the chart's units; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
}

impl Series {
    /// A series named `name` through `points`.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { name: name.into(), points }
    }
}

/// A line chart: one panel with any number of series.
#[derive(Debug, Clone, Default)]
pub struct LineChart {
    /// Caption above the panel.
    pub title: String,
    /// x-axis description, with its unit.
    pub x_label: String,
    /// y-axis description, with its unit.
    pub y_label: String,
    /// The lines, drawn in order.
    pub series: Vec<Series>,
}

/// A named 3-D polyline (world frame, metres).
#[derive(Debug, Clone, Default)]
pub struct Path3 {
    /// Legend entry.
    pub name: String,
    /// Points [m, world frame].
    pub points: Vec<[f64; 3]>,
}

/// Paths to be drawn in top (x–y), side (x–z) and perspective views, plus marker points (waypoints).
#[derive(Debug, Clone, Default)]
pub struct PathPlot {
    /// Caption above the views.
    pub title: String,
    /// The paths, drawn in order.
    pub paths: Vec<Path3>,
    /// Points marked in every view (waypoints) [m, world frame].
    pub markers: Vec<[f64; 3]>,
}

/// Histograms of several samples over common bins.
#[derive(Debug, Clone, Default)]
pub struct Histogram {
    /// Caption above the panel.
    pub title: String,
    /// x-axis description, with its unit.
    pub x_label: String,
    /// (name, values) per sample.
    pub samples: Vec<(String, Vec<f64>)>,
    /// Number of bins over the common range.
    pub bins: usize,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The colour of series `i` (a fixed cycle, so figures are comparable).
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

static FONT: Once = Once::new();
const FONT_NAME: &str = "sans-serif";

fn ensure_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // The bundled font is known to be valid; a failure would only lose text, not the figure.
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Normal, bytes);
        let _ = plotters::style::register_font(FONT_NAME, FontStyle::Bold, bytes);
    });
}

fn draw_err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw { path: path.display().to_string(), msg: e.to_string() }
}

/// Runs `draw` on a PNG or SVG drawing area chosen by the extension of `path`.
// The two closure types name plotters' backends, whose lifetimes an alias would have to fix; they
// are written out so that each call borrows its backend only for the call.
#[allow(clippy::type_complexity)]
fn with_area(
    path: &Path,
    size: (u32, u32),
    draw: &dyn Fn(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
    draw_svg: &dyn Fn(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    ensure_font();
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| draw_err(path, e))?;
        }
    }
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "png" => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
            draw(&root).map_err(|e| draw_err(path, e))?;
            root.present().map_err(|e| draw_err(path, e))
        }
        "svg" => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| draw_err(path, e))?;
            draw_svg(&root).map_err(|e| draw_err(path, e))?;
            root.present().map_err(|e| draw_err(path, e))
        }
        _ => Err(PlotError::Format(path.display().to_string())),
    }
}

/// A readable axis tick label: large values with an SI suffix (`20M`, `1.5M`, `2.5k`; beyond
/// 10¹⁵ and below 10⁻³ scientific, `1.5e-4`), others with as few decimals as show them (`0.25`,
/// `3`, `-0.5`), never a trailing `.0`.
pub fn tick_label(v: f64) -> String {
    if !v.is_finite() {
        return v.to_string();
    }
    // Ticks computed as sums of steps can miss zero by rounding.
    if v.abs() < 1e-12 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e15).contains(&a) {
        let s = format!("{v:.2e}");
        let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{exp}", trim_decimals(mantissa));
    }
    for (scale, suffix) in [(1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k")] {
        if a >= scale {
            return format!("{}{suffix}", trim_decimals(&format!("{:.2}", v / scale)));
        }
    }
    // Enough decimals for three significant digits of values below 1, two for larger ones.
    let decimals = if a >= 1.0 { 2 } else { (2.0 - a.log10().floor()) as usize };
    let s = trim_decimals(&format!("{v:.decimals$}"));
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// `s` without trailing zeros after the decimal point (and without the point if nothing is left).
fn trim_decimals(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// [`tick_label`] in the shape plotters' label formatters take.
fn fmt_tick(v: &f64) -> String {
    tick_label(*v)
}

/// Finite range of values with a little padding; `None` when there are no finite values.
fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return None;
    }
    let span = hi - lo;
    let pad = if span > 0.0 { 0.05 * span } else { lo.abs().max(1.0) * 0.05 };
    Some((lo - pad, hi + pad))
}

/// Series with more points than this are drawn 1 px wide (see [`draw_line_chart`]).
const DENSE_POINTS: usize = 400;

fn draw_line_chart<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, c: &LineChart) -> Result<(), String> {
    let xs = range(c.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let ys = range(c.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let (Some((x0, x1)), Some((y0, y1))) = (xs, ys) else {
        return Err("empty chart".into());
    };
    let mut chart = ChartBuilder::on(area)
        .caption(&c.title, (FONT_NAME, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_label_formatter(&fmt_tick)
        .y_label_formatter(&fmt_tick)
        .x_desc(c.x_label.as_str())
        .y_desc(c.y_label.as_str())
        .label_style((FONT_NAME, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in c.series.iter().enumerate() {
        let col = color(i);
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
        // Dense, noisy series (training curves: thousands of iterations) are drawn 1 px wide:
        // plotters strokes wider lines with unlimited miter joins, and at the sharp turns of such
        // data the joins become spikes that run out of the chart, across the whole image
        // (an open plotters bug, #549 upstream; seen in reports/paper/fig2 and the runs' curves.png).
        let width = if pts.len() > DENSE_POINTS { 1 } else { 2 };
        chart
            .draw_series(LineSeries::new(pts, col.stroke_width(width)))
            .map_err(|e| e.to_string())?
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
    }
    if c.series.iter().any(|s| !s.name.is_empty()) {
        chart
            .configure_series_labels()
            .label_font((FONT_NAME, 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn check_nonempty(path: &Path, charts: &[LineChart]) -> Result<(), PlotError> {
    let any =
        charts.iter().any(|c| c.series.iter().any(|s| s.points.iter().any(|p| p.0.is_finite() && p.1.is_finite())));
    if any {
        Ok(())
    } else {
        Err(PlotError::Empty(path.display().to_string()))
    }
}

/// Draws one line chart to `path` (.png or .svg), 900×540 px.
pub fn line_chart(path: &Path, chart: &LineChart) -> Result<(), PlotError> {
    line_chart_grid(path, std::slice::from_ref(chart), 1)
}

/// Draws several line charts as a grid of panels with `cols` columns (each panel ~640×400 px).
/// A panel without finite data is left blank.
pub fn line_chart_grid(path: &Path, charts: &[LineChart], cols: usize) -> Result<(), PlotError> {
    check_nonempty(path, charts)?;
    let cols = cols.clamp(1, charts.len().max(1));
    let rows = charts.len().div_ceil(cols);
    let size = if charts.len() == 1 { (900, 540) } else { (640 * cols as u32, 400 * rows as u32) };
    with_area(
        path,
        size,
        &|root| {
            let panels = root.split_evenly((rows, cols));
            for (c, area) in charts.iter().zip(panels.iter()) {
                let _ = draw_line_chart(area, c); // blank panel when empty
            }
            Ok(())
        },
        &|root| {
            let panels = root.split_evenly((rows, cols));
            for (c, area) in charts.iter().zip(panels.iter()) {
                let _ = draw_line_chart(area, c);
            }
            Ok(())
        },
    )
}

fn draw_projection<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &PathPlot,
    title: &str,
    (ia, ib): (usize, usize),
    (la, lb): (&str, &str),
) -> Result<(), String> {
    let all = || p.paths.iter().flat_map(|q| q.points.iter()).chain(p.markers.iter());
    let (Some((a0, a1)), Some((b0, b1))) = (range(all().map(|v| v[ia])), range(all().map(|v| v[ib]))) else {
        return Err("empty".into());
    };
    // Equal scale on both axes, so shapes are not distorted.
    let (ca, cb) = (0.5 * (a0 + a1), 0.5 * (b0 + b1));
    let half = 0.5 * (a1 - a0).max(b1 - b0);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT_NAME, 16))
        .margin(8)
        .x_label_area_size(34)
        .y_label_area_size(48)
        .build_cartesian_2d((ca - half)..(ca + half), (cb - half)..(cb + half))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_label_formatter(&fmt_tick)
        .y_label_formatter(&fmt_tick)
        .x_desc(la)
        .y_desc(lb)
        .label_style((FONT_NAME, 12))
        .draw()
        .map_err(|e| e.to_string())?;
    // Many paths (e.g. 100 rollouts) are drawn thin; unnamed paths get no legend entry.
    let width = if p.paths.len() > 12 { 1 } else { 2 };
    for (i, q) in p.paths.iter().enumerate() {
        let col = color(i);
        let drawn = chart
            .draw_series(LineSeries::new(q.points.iter().map(|v| (v[ia], v[ib])), col.stroke_width(width)))
            .map_err(|e| e.to_string())?;
        if !q.name.is_empty() {
            drawn
                .label(q.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
        }
    }
    chart
        .draw_series(p.markers.iter().map(|v| Circle::new((v[ia], v[ib]), 4, BLACK.filled())))
        .map_err(|e| e.to_string())?;
    if p.paths.iter().any(|q| !q.name.is_empty()) {
        chart
            .configure_series_labels()
            .label_font((FONT_NAME, 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_3d<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &PathPlot) -> Result<(), String> {
    let all = || p.paths.iter().flat_map(|q| q.points.iter()).chain(p.markers.iter());
    let (Some(x), Some(y), Some(z)) =
        (range(all().map(|v| v[0])), range(all().map(|v| v[1])), range(all().map(|v| v[2])))
    else {
        return Err("empty".into());
    };
    // Equal scale on all three axes (a cube around the centre), so heights are not exaggerated.
    let half = 0.5 * (x.1 - x.0).max(y.1 - y.0).max(z.1 - z.0);
    let c = [0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1), 0.5 * (z.0 + z.1)];
    let (x, y, z) = ((c[0] - half, c[0] + half), (c[1] - half, c[1] + half), (c[2] - half, c[2] + half));
    let mut chart = ChartBuilder::on(area)
        .caption("3-D view (x right, y depth, z up)", (FONT_NAME, 16))
        .margin(8)
        .build_cartesian_3d(x.0..x.1, z.0..z.1, y.0..y.1)
        .map_err(|e| e.to_string())?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.6;
        pb.pitch = 0.35;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    chart
        .configure_axes()
        .x_formatter(&fmt_tick)
        .y_formatter(&fmt_tick)
        .z_formatter(&fmt_tick)
        .label_style((FONT_NAME, 11))
        .draw()
        .map_err(|e| e.to_string())?;
    let width = if p.paths.len() > 12 { 1 } else { 2 };
    for (i, q) in p.paths.iter().enumerate() {
        let col = color(i);
        chart
            .draw_series(LineSeries::new(q.points.iter().map(|v| (v[0], v[2], v[1])), col.stroke_width(width)))
            .map_err(|e| e.to_string())?;
    }
    chart
        .draw_series(p.markers.iter().map(|v| Circle::new((v[0], v[2], v[1]), 4, BLACK.filled())))
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Draws paths in three panels: top view (x–y), side view (x–z), and a 3-D perspective (z up).
/// 1800×600 px.
pub fn path_views(path: &Path, plot: &PathPlot) -> Result<(), PlotError> {
    if plot.paths.iter().all(|q| q.points.is_empty()) && plot.markers.is_empty() {
        return Err(PlotError::Empty(path.display().to_string()));
    }
    fn body<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, p: &PathPlot) -> Result<(), String> {
        let root = root.titled(&p.title, (FONT_NAME, 20)).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((1, 3));
        draw_projection(&panels[0], p, "top view", (0, 1), ("x [m]", "y [m]"))?;
        draw_projection(&panels[1], p, "side view", (0, 2), ("x [m]", "z [m]"))?;
        draw_3d(&panels[2], p)
    }
    with_area(path, (1800, 620), &|r| body(r, plot), &|r| body(r, plot))
}

/// Draws overlaid histograms (common bins over the pooled range) to `path`, 900×540 px.
pub fn histogram(path: &Path, h: &Histogram) -> Result<(), PlotError> {
    let Some((lo, hi)) = range(h.samples.iter().flat_map(|s| s.1.iter().copied())) else {
        return Err(PlotError::Empty(path.display().to_string()));
    };
    let bins = h.bins.max(1);
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<usize>> = h
        .samples
        .iter()
        .map(|(_, vals)| {
            let mut c = vec![0usize; bins];
            for v in vals.iter().filter(|v| v.is_finite()) {
                let k = (((v - lo) / width) as usize).min(bins - 1);
                c[k] += 1;
            }
            c
        })
        .collect();
    let ymax = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    fn body<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        h: &Histogram,
        counts: &[Vec<usize>],
        (lo, hi, width, ymax): (f64, f64, f64, f64),
    ) -> Result<(), String> {
        let mut chart = ChartBuilder::on(root)
            .caption(&h.title, (FONT_NAME, 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(lo..hi, 0.0..ymax)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_label_formatter(&fmt_tick)
            .y_label_formatter(&fmt_tick)
            .x_desc(h.x_label.as_str())
            .y_desc("count")
            .label_style((FONT_NAME, 12))
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, ((name, _), c)) in h.samples.iter().zip(counts).enumerate() {
            let col = color(i);
            chart
                .draw_series(c.iter().enumerate().map(|(k, &n)| {
                    let x0 = lo + k as f64 * width;
                    Rectangle::new([(x0, 0.0), (x0 + width, n as f64)], col.mix(0.45).filled())
                }))
                .map_err(|e| e.to_string())?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], col.mix(0.45).filled()));
        }
        chart
            .configure_series_labels()
            .label_font((FONT_NAME, 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
        Ok(())
    }
    let r = (lo, hi, width, ymax);
    with_area(path, (900, 540), &|a| body(a, h, &counts, r), &|a| body(a, h, &counts, r))
}

/// Path views (top, side, 3-D) in the upper part of the image and a line chart (e.g. speed over
/// time) below, in one figure (1800×1100 px).
pub fn paths_and_chart(path: &Path, paths: &PathPlot, chart: &LineChart) -> Result<(), PlotError> {
    if paths.paths.iter().all(|q| q.points.is_empty()) {
        return Err(PlotError::Empty(path.display().to_string()));
    }
    check_nonempty(path, std::slice::from_ref(chart))?;
    fn body<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, p: &PathPlot, c: &LineChart) -> Result<(), String> {
        let root = root.titled(&p.title, (FONT_NAME, 20)).map_err(|e| e.to_string())?;
        let (top, bottom) = root.split_vertically(600);
        let panels = top.split_evenly((1, 3));
        draw_projection(&panels[0], p, "top view", (0, 1), ("x [m]", "y [m]"))?;
        draw_projection(&panels[1], p, "side view", (0, 2), ("x [m]", "z [m]"))?;
        draw_3d(&panels[2], p)?;
        draw_line_chart(&bottom, c)
    }
    with_area(path, (1800, 1100), &|r| body(r, paths, chart), &|r| body(r, paths, chart))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("aerodash-plot-{}-{name}", std::process::id()))
    }

    #[test]
    fn tick_labels_are_short_and_without_trailing_zeros() {
        for (v, want) in [
            (20_000_000.0, "20M"),
            (1_500_000.0, "1.5M"),
            (200_000.0, "200k"),
            (2500.0, "2.5k"),
            (-3000.0, "-3k"),
            (2.0e9, "2G"),
            (0.25, "0.25"),
            (3.0, "3"),
            (-0.5, "-0.5"),
            (0.0, "0"),
            (1e-17, "0"),
            (0.30000000000000004, "0.3"),
            (12.5, "12.5"),
            (999.0, "999"),
            (0.0025, "0.0025"),
            (0.00015, "1.5e-4"),
            (3.0e16, "3e16"),
        ] {
            assert_eq!(tick_label(v), want, "{v}");
        }
    }

    #[test]
    fn writes_png_and_svg() {
        let c = LineChart {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series: vec![Series::new("a", (0..50).map(|i| (i as f64, (i as f64).sin())).collect())],
        };
        for ext in ["png", "svg"] {
            let p = tmp(&format!("line.{ext}"));
            line_chart(&p, &c).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.len() > 1000, "{ext}: {} bytes", bytes.len());
            if ext == "png" {
                assert_eq!(&bytes[1..4], b"PNG");
            } else {
                assert!(String::from_utf8_lossy(&bytes).contains("<svg"));
            }
            std::fs::remove_file(&p).ok();
        }
        let p = tmp("paths.png");
        path_views(
            &p,
            &PathPlot {
                title: "p".into(),
                paths: vec![Path3 {
                    name: "a".into(),
                    points: (0..20).map(|i| [i as f64, 0.5 * i as f64, 0.1 * i as f64]).collect(),
                }],
                markers: vec![[0.0, 0.0, 0.0]],
            },
        )
        .unwrap();
        let h = tmp("hist.png");
        histogram(
            &h,
            &Histogram {
                title: "h".into(),
                x_label: "r".into(),
                samples: vec![("a".into(), vec![1.0, 1.1, 1.2, 2.0])],
                bins: 10,
            },
        )
        .unwrap();
        assert!(std::fs::metadata(&h).unwrap().len() > 1000);
        for f in [p, h] {
            std::fs::remove_file(f).ok();
        }
    }

    #[test]
    fn rejects_empty_and_bad_extension() {
        let empty = LineChart { series: vec![Series::new("a", vec![(f64::NAN, 1.0)])], ..Default::default() };
        assert!(matches!(line_chart(&tmp("e.png"), &empty), Err(PlotError::Empty(_))));
        let c = LineChart { series: vec![Series::new("a", vec![(0.0, 1.0), (1.0, 2.0)])], ..Default::default() };
        assert!(matches!(line_chart(&tmp("e.gif"), &c), Err(PlotError::Format(_))));
    }
}
