//! PNG figures for the command line: panels of lines, ±σ bands, shaded spans and
//! reference lines, drawn with `plotters` on its bitmap backend. The text face (DejaVu
//! Sans) is compiled in, so figures render the same on a machine without fonts.
//!
//! A figure is described as data ([`Figure`] → [`Panel`]s → [`Line`]s, [`Band`]s, …)
//! and rendered once by [`Figure::save`]; series longer than a panel's pixel width are
//! reduced to their per-column minimum and maximum, which keeps every excursion visible.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

/// The colours figures use, in order of series.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Black, for truth and reference lines.
pub const INK: RGBColor = RGBColor(20, 20, 20);

/// A figure could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    /// The PNG being written.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

/// One polyline.
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend text; empty for none.
    pub label: String,
    /// (x, y) points in drawing order; non-finite points break nothing, they are skipped.
    pub points: Vec<(f64, f64)>,
    /// Stroke colour.
    pub color: RGBColor,
    /// Stroke width in pixels.
    pub width: u32,
}

impl Line {
    /// A 2-pixel line.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            label: label.into(),
            points,
            color,
            width: 2,
        }
    }

    /// The same line with another stroke width.
    pub fn width(mut self, width: u32) -> Self {
        self.width = width;
        self
    }
}

/// A filled band between a lower and an upper curve over the same abscissae (e.g. an
/// estimate ± σ).
#[derive(Debug, Clone)]
pub struct Band {
    /// Legend text; empty for none.
    pub label: String,
    /// (x, lower, upper) triples.
    pub points: Vec<(f64, f64, f64)>,
    /// Fill colour (drawn translucent).
    pub color: RGBColor,
}

/// A labelled point (start, end, …).
#[derive(Debug, Clone)]
pub struct Marker {
    /// Legend text.
    pub label: String,
    /// Where.
    pub at: (f64, f64),
    /// Colour.
    pub color: RGBColor,
}

/// One set of axes.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Caption above the axes.
    pub title: String,
    /// Abscissa label, with its unit.
    pub x_label: String,
    /// Ordinate label, with its unit.
    pub y_label: String,
    /// Polylines, drawn over the bands.
    pub lines: Vec<Line>,
    /// Filled bands, drawn first.
    pub bands: Vec<Band>,
    /// Shaded x intervals (e.g. stance), drawn behind everything.
    pub spans: Vec<(f64, f64)>,
    /// Horizontal reference lines (y, legend text).
    pub hlines: Vec<(f64, String)>,
    /// Labelled points.
    pub markers: Vec<Marker>,
    /// One metre is as long across as up (top views).
    pub equal_aspect: bool,
    /// A logarithmic ordinate (every plotted y must be positive; others are skipped).
    pub log_y: bool,
}

impl Panel {
    /// An empty panel with its caption and axis labels.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }

    /// Adds a line.
    pub fn line(mut self, line: Line) -> Self {
        self.lines.push(line);
        self
    }

    /// Adds a band.
    pub fn band(mut self, band: Band) -> Self {
        self.bands.push(band);
        self
    }

    /// Adds a horizontal reference line.
    pub fn hline(mut self, y: f64, label: impl Into<String>) -> Self {
        self.hlines.push((y, label.into()));
        self
    }

    /// Adds a marker.
    pub fn marker(mut self, label: impl Into<String>, at: (f64, f64), color: RGBColor) -> Self {
        self.markers.push(Marker {
            label: label.into(),
            at,
            color,
        });
        self
    }

    /// Shades these x intervals.
    pub fn spans(mut self, spans: Vec<(f64, f64)>) -> Self {
        self.spans = spans;
        self
    }

    /// Equal scales on both axes.
    pub fn equal_aspect(mut self) -> Self {
        self.equal_aspect = true;
        self
    }

    /// A logarithmic ordinate.
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }

    fn ranges(&self, pixels: (u32, u32)) -> ((f64, f64), (f64, f64)) {
        let mut xs = Extent::default();
        let mut ys = Extent::default();
        let keep_y = |y: f64| !self.log_y || y > 0.0;
        for l in &self.lines {
            for &(x, y) in &l.points {
                if keep_y(y) {
                    xs.add(x);
                    ys.add(y);
                }
            }
        }
        for b in &self.bands {
            for &(x, lo, hi) in &b.points {
                xs.add(x);
                for y in [lo, hi] {
                    if keep_y(y) {
                        ys.add(y);
                    }
                }
            }
        }
        for m in &self.markers {
            xs.add(m.at.0);
            if keep_y(m.at.1) {
                ys.add(m.at.1);
            }
        }
        for (y, _) in &self.hlines {
            if keep_y(*y) {
                ys.add(*y);
            }
        }
        let (mut x, mut y) = (xs.padded(false), ys.padded(self.log_y));
        if self.equal_aspect && pixels.0 > 0 && pixels.1 > 0 {
            let per_px = ((x.1 - x.0) / f64::from(pixels.0)).max((y.1 - y.0) / f64::from(pixels.1));
            let grow = |r: (f64, f64), px: u32| {
                let mid = 0.5 * (r.0 + r.1);
                let half = 0.5 * per_px * f64::from(px);
                (mid - half, mid + half)
            };
            x = grow(x, pixels.0);
            y = grow(y, pixels.1);
        }
        (x, y)
    }
}

/// A PNG of one or more panels in a grid.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Caption over the whole figure; empty for none.
    pub title: String,
    /// The panels, filled row by row.
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
    /// Pixel size of one panel.
    pub panel_size: (u32, u32),
}

impl Figure {
    /// A figure of these panels, one per row, 1000 × 420 pixels each.
    pub fn new(title: impl Into<String>, panels: Vec<Panel>) -> Self {
        Self {
            title: title.into(),
            panels,
            columns: 1,
            panel_size: (1000, 420),
        }
    }

    /// The same figure with another panel size.
    pub fn panel_size(mut self, width: u32, height: u32) -> Self {
        self.panel_size = (width, height);
        self
    }

    /// Renders the figure to a PNG at `path`.
    pub fn save(&self, path: &Path) -> Result<(), PlotError> {
        register_face();
        let fail = |e: &dyn std::fmt::Display| PlotError {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns).max(1);
        let title_px = if self.title.is_empty() { 0 } else { 40 };
        let width = self.panel_size.0 * columns as u32;
        let height = self.panel_size.1 * rows as u32 + title_px;
        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let body = if self.title.is_empty() {
            root.clone()
        } else {
            root.titled(&self.title, ("sans-serif", 26))
                .map_err(|e| fail(&e))?
        };
        let areas = body.split_evenly((rows, columns));
        for (panel, area) in self.panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, self.panel_size).map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
        Ok(())
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw_panel(panel: &Panel, area: &Area<'_>, size: (u32, u32)) -> DrawResult {
    // The plotting area is the panel less the caption and the axis label margins.
    let (x_range, y_range) = panel.ranges((size.0.saturating_sub(110), size.1.saturating_sub(110)));
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(70);
    if panel.log_y {
        let mut chart =
            builder.build_cartesian_2d(x_range.0..x_range.1, (y_range.0..y_range.1).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .draw()?;
        draw_contents(panel, &mut chart, (x_range, y_range), size.0)?;
        finish_legend(panel, &mut chart)
    } else {
        let mut chart = builder.build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .draw()?;
        draw_contents(panel, &mut chart, (x_range, y_range), size.0)?;
        finish_legend(panel, &mut chart)
    }
}

fn draw_contents<'a, Y>(
    panel: &Panel,
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    (x_range, y_range): ((f64, f64), (f64, f64)),
    pixels: u32,
) -> DrawResult
where
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let buckets = pixels.max(200) as usize;
    for &(from, to) in &panel.spans {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(from, y_range.0), (to, y_range.1)],
            RGBColor(120, 120, 120).mix(0.15).filled(),
        )))?;
    }
    for band in &panel.bands {
        let pts = reduce_band(&band.points, buckets);
        let color = band.color;
        let mut outline: Vec<(f64, f64)> = pts.iter().map(|&(x, _, hi)| (x, hi)).collect();
        outline.extend(pts.iter().rev().map(|&(x, lo, _)| (x, lo)));
        let drawn = chart.draw_series(std::iter::once(Polygon::new(outline, color.mix(0.2).filled())))?;
        if !band.label.is_empty() {
            drawn
                .label(&band.label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], color.mix(0.3).filled()));
        }
    }
    for (y, label) in &panel.hlines {
        let drawn = chart.draw_series(LineSeries::new([(x_range.0, *y), (x_range.1, *y)], INK.mix(0.6)))?;
        if !label.is_empty() {
            drawn
                .label(label)
                .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], INK.mix(0.6)));
        }
    }
    for line in &panel.lines {
        let style = ShapeStyle::from(line.color).stroke_width(line.width);
        // One legend entry per line, however many finite runs it has.
        for (k, run) in finite_runs(&reduce_line(&line.points, buckets))
            .into_iter()
            .enumerate()
        {
            let drawn = chart.draw_series(LineSeries::new(run, style))?;
            if k == 0 && !line.label.is_empty() {
                drawn
                    .label(&line.label)
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], style));
            }
        }
    }
    for m in &panel.markers {
        let color = m.color;
        chart
            .draw_series(std::iter::once(Circle::new(m.at, 6, color.filled())))?
            .label(&m.label)
            .legend(move |(x, y)| Circle::new((x + 9, y), 5, color.filled()));
    }
    Ok(())
}

fn finish_legend<'a, X, Y>(
    panel: &Panel,
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
) -> DrawResult
where
    X: Ranged,
    Y: Ranged,
{
    let labelled = panel.lines.iter().any(|l| !l.label.is_empty())
        || panel.bands.iter().any(|b| !b.label.is_empty())
        || panel.hlines.iter().any(|h| !h.1.is_empty())
        || !panel.markers.is_empty();
    if labelled {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(INK.mix(0.5))
            .label_font(("sans-serif", 15))
            .draw()?;
    }
    Ok(())
}

/// Registers the compiled-in face under the family name the figures use.
fn register_face() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The face is a valid TrueType file shipped by the `dejavu` crate; were it not,
        // text would fail to draw and `save` would report it.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

#[derive(Debug, Clone, Copy)]
struct Extent {
    lo: f64,
    hi: f64,
}

impl Default for Extent {
    fn default() -> Self {
        Self {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
}

impl Extent {
    fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        }
    }

    /// The extent with a 5 % margin (a factor on a log axis); a point or nothing becomes
    /// a unit-wide range.
    fn padded(self, log: bool) -> (f64, f64) {
        if !(self.lo.is_finite() && self.hi.is_finite()) {
            return if log { (0.1, 10.0) } else { (-1.0, 1.0) };
        }
        if log {
            let (lo, hi) = (self.lo, self.hi);
            return if hi / lo < 1.01 {
                (lo / 2.0, hi * 2.0)
            } else {
                (lo / 1.2, hi * 1.2)
            };
        }
        let span = self.hi - self.lo;
        if span <= f64::EPSILON * self.hi.abs().max(1.0) {
            let half = (self.hi.abs() * 0.1).max(0.5);
            return (self.lo - half, self.hi + half);
        }
        (self.lo - 0.05 * span, self.hi + 0.05 * span)
    }
}

/// Splits a polyline at non-finite points.
fn finite_runs(points: &[(f64, f64)]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            run.push((x, y));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// At most `2 × buckets` points: each bucket of consecutive points keeps its first
/// minimum and maximum in their original order.
fn reduce_line(points: &[(f64, f64)], buckets: usize) -> Vec<(f64, f64)> {
    if points.len() <= 2 * buckets {
        return points.to_vec();
    }
    let size = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 1);
    for chunk in points.chunks(size) {
        let finite = chunk.iter().enumerate().filter(|(_, p)| p.1.is_finite());
        let lo = finite.clone().min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        let hi = finite.max_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
        match (lo, hi) {
            (Some((i, &a)), Some((j, &b))) => {
                if i <= j {
                    out.push(a);
                    if j != i {
                        out.push(b);
                    }
                } else {
                    out.push(b);
                    out.push(a);
                }
            }
            _ => out.push((chunk[0].0, f64::NAN)),
        }
    }
    out
}

/// At most `buckets` triples: each keeps the bucket's lowest lower and highest upper.
fn reduce_band(points: &[(f64, f64, f64)], buckets: usize) -> Vec<(f64, f64, f64)> {
    let finite: Vec<_> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
        .collect();
    if finite.len() <= buckets {
        return finite;
    }
    let size = finite.len().div_ceil(buckets);
    finite
        .chunks(size)
        .map(|c| {
            let lo = c.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            let hi = c.iter().map(|p| p.2).fold(f64::NEG_INFINITY, f64::max);
            (c[c.len() / 2].0, lo, hi)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduction_keeps_every_extreme_in_order() {
        let points: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, ((i * 37) % 101) as f64)).collect();
        let reduced = reduce_line(&points, 100);
        assert!(reduced.len() <= 200, "{}", reduced.len());
        let max = reduced.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        let min = reduced.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert_eq!((min, max), (0.0, 100.0));
        assert!(reduced.windows(2).all(|w| w[0].0 < w[1].0), "x order kept");
    }

    #[test]
    fn non_finite_points_split_a_line() {
        let runs = finite_runs(&[(0.0, 1.0), (1.0, f64::NAN), (2.0, 2.0), (3.0, 3.0)]);
        assert_eq!(runs, vec![vec![(0.0, 1.0)], vec![(2.0, 2.0), (3.0, 3.0)]]);
    }

    #[test]
    fn equal_aspect_gives_one_scale() {
        let panel = Panel::new("", "", "")
            .line(Line::new("", vec![(0.0, 0.0), (10.0, 1.0)], INK))
            .equal_aspect();
        let ((x0, x1), (y0, y1)) = panel.ranges((800, 400));
        approx::assert_relative_eq!((x1 - x0) / 800.0, (y1 - y0) / 400.0, max_relative = 1e-12);
        assert!(x1 - x0 >= 10.0 && y1 - y0 >= 1.0);
    }

    #[test]
    fn a_figure_renders_to_a_png() {
        let dir = tempfile::tempdir().unwrap();
        let path =
            std::env::var_os("ESTIM_PLOT_DEMO").map_or_else(|| dir.path().join("f.png"), PathBuf::from);
        let t: Vec<f64> = (0..5000).map(|i| i as f64 * 0.01).collect();
        let panel = Panel::new("test", "t (s)", "y (m)")
            .band(Band {
                label: "±σ".into(),
                points: t.iter().map(|&x| (x, x.sin() - 0.2, x.sin() + 0.2)).collect(),
                color: PALETTE[0],
            })
            .line(Line::new(
                "sin",
                t.iter().map(|&x| (x, x.sin())).collect(),
                PALETTE[1],
            ))
            .hline(0.5, "threshold")
            .spans(vec![(1.0, 2.0)])
            .marker("start", (0.0, 0.0), PALETTE[2]);
        let log = Panel::new("log", "t", "σ")
            .line(Line::new("", t.iter().map(|&x| (x, 1.0 + x)).collect(), INK))
            .log_y();
        Figure::new("figure", vec![panel, log]).save(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    }

    #[test]
    fn an_unwritable_path_is_an_error_naming_it() {
        let e = Figure::new("", vec![Panel::new("", "", "")])
            .save(Path::new("/nonexistent-dir/x.png"))
            .unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.png"), "{e}");
    }
}
