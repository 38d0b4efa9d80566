//! Figures as PNG and SVG, drawn with plotters and the embedded DejaVu Sans font.
//!
//! [`save_chart`] draws one [`Chart`] (lines over a shared x axis, optional log-scale y, optional equal aspect);
//! [`run_figures`] draws the standard set of a run; [`compare_figures`] overlays several runs.

use crate::files::write_atomic;
use crate::ReportError;
use armctl_sim::metrics::SETTLING_THRESHOLDS;
use armctl_sim::trajectory::Trajectory;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded font is valid; a failure would only make text invisible, never break a run.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// The first line colours, in order; [`series_color`] continues past them without repeating.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(90, 90, 90),
];

/// The colour of line `i`: [`PALETTE`] for the first 8, then fully saturated hues stepped by the golden angle
/// (137.5 degrees, from red) at three alternating lightnesses, so that a 20- or 100-joint
/// arm's lines never repeat a colour (the sequence of hues never returns to a previous one).
pub fn series_color(i: usize) -> RGBColor {
    if let Some(&c) = PALETTE.get(i) {
        return c;
    }
    let k = (i - PALETTE.len()) as f64;
    let hue = (137.507_764 * k).rem_euclid(360.0);
    let lightness = [0.25, 0.45, 0.65][(i - PALETTE.len()) % 3];
    hsl_to_rgb(hue, 1.0, lightness)
}

/// [`series_color`] as `#rrggbb`, for pages that draw the same lines (the HTML report, the studio).
pub fn series_hex(i: usize) -> String {
    let c = series_color(i);
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// HSL (hue in degrees, saturation and lightness in [0, 1]) to 8-bit RGB.
fn hsl_to_rgb(h: f64, s: f64, l: f64) -> RGBColor {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = h / 60.0;
    let x = c * (1.0 - (hp.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    let byte = |v: f64| ((v + m) * 255.0).round().clamp(0.0, 255.0) as u8;
    RGBColor(byte(r), byte(g), byte(b))
}

/// The pattern of a line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Dash {
    /// A solid line.
    #[default]
    Solid,
    /// Dashes (references, desired paths).
    Dashed,
    /// Dots.
    Dotted,
    /// Long dashes.
    LongDash,
}

impl Dash {
    /// `(dash, gap)` lengths in pixels; `None` for a solid line.
    pub fn pattern(self) -> Option<(u32, u32)> {
        match self {
            Dash::Solid => None,
            Dash::Dashed => Some((8, 5)),
            Dash::Dotted => Some((2, 4)),
            Dash::LongDash => Some((16, 6)),
        }
    }

    /// The `k`-th pattern of a cycle of four (for overlays whose curves may coincide).
    pub fn cycle(k: usize) -> Self {
        [Dash::Solid, Dash::Dashed, Dash::Dotted, Dash::LongDash][k % 4]
    }
}

/// A marker shape drawn at a few points of a line, so that overlaid lines stay apart where they coincide.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// A circle.
    Circle,
    /// A triangle.
    Triangle,
    /// A square.
    Square,
    /// A diamond.
    Diamond,
}

impl Marker {
    /// The `k`-th shape of a cycle of four.
    pub fn cycle(k: usize) -> Self {
        [
            Marker::Circle,
            Marker::Triangle,
            Marker::Square,
            Marker::Diamond,
        ][k % 4]
    }
}

/// How many markers a line with markers carries.
pub const MARKERS_PER_LINE: usize = 10;

/// One line of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates (same length).
    pub y: Vec<f64>,
    /// Colour index ([`series_color`]).
    pub color: usize,
    /// Line pattern.
    pub dash: Dash,
    /// Markers at [`MARKERS_PER_LINE`] evenly spaced samples (shifted by the colour index, so that the markers
    /// of coinciding lines do not cover each other).
    pub marker: Option<Marker>,
}

impl Series {
    /// The indices of the samples that carry a marker.
    pub fn marker_indices(&self) -> Vec<usize> {
        let n = self.x.len().min(self.y.len());
        if self.marker.is_none() || n == 0 {
            return Vec::new();
        }
        let step = (n / MARKERS_PER_LINE).max(1);
        let shift = (self.color * step / 5) % step;
        (0..MARKERS_PER_LINE)
            .map(|k| shift + k * step)
            .filter(|&i| i < n)
            .collect()
    }
}

/// A chart: several lines, labelled axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Log-scale y axis (non-positive values are left out).
    pub log_y: bool,
    /// Log-scale x axis (non-positive values are left out).
    pub log_x: bool,
    /// Same scale on both axes (paths in a plane).
    pub equal_aspect: bool,
    /// Horizontal guide lines `(value, label)` drawn dotted grey; an empty label keeps a guide out of the legend
    /// (several thresholds under one legend entry).
    pub guides: Vec<(f64, String)>,
    /// Vertical guide lines `(abscissa, label)` drawn dash-dotted grey (the start of a steady window).
    pub vguides: Vec<(f64, String)>,
}

impl Chart {
    /// A time chart with linear axes.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            log_y: false,
            log_x: false,
            equal_aspect: false,
            guides: Vec::new(),
            vguides: Vec::new(),
        }
    }

    /// Adds a line, dashed or solid.
    pub fn line(
        mut self,
        label: &str,
        x: Vec<f64>,
        y: Vec<f64>,
        color: usize,
        dashed: bool,
    ) -> Self {
        self.series.push(Series {
            label: label.into(),
            x,
            y,
            color,
            dash: if dashed { Dash::Dashed } else { Dash::Solid },
            marker: None,
        });
        self
    }

    /// Gives the last line added this pattern and marker.
    pub fn styled(mut self, dash: Dash, marker: Option<Marker>) -> Self {
        if let Some(s) = self.series.last_mut() {
            s.dash = dash;
            s.marker = marker;
        }
        self
    }

    /// The legend's entries, in order: the lines, then the labelled horizontal and vertical guides.
    pub fn legend_labels(&self) -> Vec<&str> {
        self.series
            .iter()
            .map(|s| s.label.as_str())
            .chain(self.guides.iter().map(|g| g.1.as_str()))
            .chain(self.vguides.iter().map(|g| g.1.as_str()))
            .filter(|l| !l.is_empty())
            .collect()
    }

    /// The axes' ranges in plotted units and the legend's place, for a plot area of `plot` pixels whose legend
    /// rows are `row` pixels high and whose characters are about `char_w` pixels wide (see [`Frame`]).
    pub fn frame(&self, plot: (f64, f64), row: f64, char_w: f64) -> Frame {
        frame(self, plot, row, char_w)
    }
}

/// A value in plotted units: `log10 v` on a log axis (`None` for a value a log axis cannot show), `v` otherwise.
pub fn plotted(v: f64, log: bool) -> Option<f64> {
    if !v.is_finite() || (log && v <= 0.0) {
        None
    } else if log {
        Some(v.log10())
    } else {
        Some(v)
    }
}

/// A corner of the plot area.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    /// Top right.
    UpperRight,
    /// Top left.
    UpperLeft,
    /// Bottom right.
    LowerRight,
    /// Bottom left.
    LowerLeft,
}

/// Where a chart's data and legend go: the axes' ranges in plotted units (`log10` of the values on a log axis),
/// and the corner of the legend box, whose size is `legend` (fractions of the plot area's width and height).
/// The corner is one with no plotted sample under the box; when every corner has data, the y range is extended
/// upwards so that the box sits above the data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// x range (plotted units).
    pub x: (f64, f64),
    /// y range (plotted units).
    pub y: (f64, f64),
    /// The legend's corner.
    pub corner: Corner,
    /// The legend box's width and height as fractions of the plot area.
    pub legend: (f64, f64),
}

/// Gap between the legend box and the plot area's edge (pixels).
pub const LEGEND_INSET: f64 = 6.0;

impl Frame {
    /// The legend box in plot-area fractions `(left, bottom, right, top)`, 0..1 from the bottom left corner.
    pub fn legend_box(&self, plot: (f64, f64)) -> (f64, f64, f64, f64) {
        let (w, h) = self.legend;
        let (mx, my) = (LEGEND_INSET / plot.0, LEGEND_INSET / plot.1);
        match self.corner {
            Corner::UpperRight => (1.0 - mx - w, 1.0 - my - h, 1.0 - mx, 1.0 - my),
            Corner::UpperLeft => (mx, 1.0 - my - h, mx + w, 1.0 - my),
            Corner::LowerRight => (1.0 - mx - w, my, 1.0 - mx, my + h),
            Corner::LowerLeft => (mx, my, mx + w, my + h),
        }
    }

    /// A point in plotted units as plot-area fractions.
    pub fn unit(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.x.0) / (self.x.1 - self.x.0),
            (y - self.y.0) / (self.y.1 - self.y.0),
        )
    }
}

fn frame(chart: &Chart, plot: (f64, f64), row: f64, char_w: f64) -> Frame {
    let (lx, ly) = (chart.log_x, chart.log_y);
    let points = || {
        chart.series.iter().flat_map(move |s| {
            s.x.iter()
                .zip(&s.y)
                .filter_map(move |(&x, &y)| Some((plotted(x, lx)?, plotted(y, ly)?)))
        })
    };
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in points() {
        xr = (xr.0.min(x), xr.1.max(x));
        yr = (yr.0.min(y), yr.1.max(y));
    }
    for y in chart.guides.iter().filter_map(|g| plotted(g.0, ly)) {
        yr = (yr.0.min(y), yr.1.max(y));
    }
    for x in chart.vguides.iter().filter_map(|g| plotted(g.0, lx)) {
        xr = (xr.0.min(x), xr.1.max(x));
    }
    if !xr.0.is_finite() {
        xr = (0.0, 1.0);
    }
    if !yr.0.is_finite() {
        yr = if ly { (-3.0, 0.0) } else { (-1.0, 1.0) };
    }
    let widen = |(a, b): (f64, f64), log: bool| -> (f64, f64) {
        if log {
            let (a, b) = if b - a < 0.1 {
                (a - 0.3, b + 0.3)
            } else {
                (a, b)
            };
            let pad = 0.04 * (b - a);
            (a - pad, b + pad)
        } else {
            let span = if b > a { b - a } else { a.abs().max(1e-9) };
            (a - 0.05 * span, b + 0.05 * span)
        }
    };
    let mut x = if chart.equal_aspect || lx {
        widen(xr, lx)
    } else if xr.1 > xr.0 {
        xr
    } else {
        (xr.0 - 0.5, xr.0 + 0.5)
    };
    let mut y = widen(yr, ly);
    if chart.equal_aspect {
        let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
        let half = (x.1 - x.0).max(y.1 - y.0) / 2.0;
        x = (cx - half, cx + half);
        y = (cy - half, cy + half);
    }
    let labels = chart.legend_labels();
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as f64;
    let legend = if labels.is_empty() {
        (0.0, 0.0)
    } else {
        (
            ((chars * char_w + 44.0) / plot.0).min(0.9),
            ((labels.len() as f64 * row + 10.0) / plot.1).min(0.9),
        )
    };
    let mut f = Frame {
        x,
        y,
        corner: Corner::UpperRight,
        legend,
    };
    if labels.is_empty() {
        return f;
    }
    let clear = |f: &Frame| {
        let (l, b, r, t) = f.legend_box(plot);
        !points().any(|(px, py)| {
            let (u, v) = f.unit(px, py);
            u >= l && u <= r && v >= b && v <= t
        })
    };
    for corner in [
        Corner::UpperRight,
        Corner::UpperLeft,
        Corner::LowerRight,
        Corner::LowerLeft,
    ] {
        f.corner = corner;
        if clear(&f) {
            return f;
        }
    }
    // Every corner has data: make room above it (the data keep the lower part of the plot).
    f.corner = Corner::UpperRight;
    let room = 1.0 - legend.1 - 2.0 * LEGEND_INSET / plot.1;
    let span = (f.y.1 - f.y.0) / room.max(0.2);
    f.y.1 = f.y.0 + span;
    if chart.equal_aspect {
        let grow = span - (f.x.1 - f.x.0);
        f.x = (f.x.0 - grow / 2.0, f.x.1 + grow / 2.0);
    }
    f
}

/// Tick positions (plotted units) for the range `lo..hi`: round steps on a linear axis; decades on a log axis,
/// with 2x and 5x in between when the range spans less than two decades (so that such an axis still has labels).
pub fn ticks(lo: f64, hi: f64, log: bool) -> Vec<f64> {
    if log {
        let (a, b) = (lo.floor() as i32, hi.ceil() as i32);
        let in_range = |e: &f64| *e >= lo - 1e-9 && *e <= hi + 1e-9;
        if hi - lo < 0.8 {
            // Less than a decade: round steps of the values themselves.
            return ticks(10f64.powf(lo), 10f64.powf(hi), false)
                .into_iter()
                .filter(|v| *v > 0.0)
                .map(f64::log10)
                .filter(in_range)
                .collect();
        }
        if hi - lo < 2.0 {
            let mut v = Vec::new();
            for d in a..=b {
                for m in [1.0f64, 2.0, 5.0] {
                    v.push(f64::from(d) + m.log10());
                }
            }
            return v.into_iter().filter(in_range).collect();
        }
        let step = ((b - a) / 6).max(1);
        return (a..=b)
            .step_by(step as usize)
            .map(f64::from)
            .filter(in_range)
            .collect();
    }
    let span = hi - lo;
    if span <= 0.0 || !span.is_finite() {
        return vec![lo];
    }
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut v = Vec::new();
    let mut x = (lo / step).ceil() * step;
    while x <= hi + 1e-9 * span {
        v.push(if x.abs() < 1e-12 * span { 0.0 } else { x });
        x += step;
    }
    v
}

/// The text of a tick at `v` (plotted units): `1e-3`, `2e-3` on a log axis, up to 6 significant digits (and a
/// clean `0`) on a linear one whose range spans `span`.
pub fn tick_text(v: f64, log: bool, span: f64) -> String {
    if log {
        let x = 10f64.powf(v);
        let e = v.floor();
        let m = x / 10f64.powf(e);
        let (m, e) = if m >= 9.995 { (1.0, e + 1.0) } else { (m, e) };
        let mantissa = armctl_sim::format::sig_trimmed(m, 3);
        return if (-3.0..=3.0).contains(&e) {
            armctl_sim::format::sig_trimmed(x, 3)
        } else if mantissa == "1" {
            format!("1e{}", e as i32)
        } else {
            format!("{mantissa}e{}", e as i32)
        };
    }
    if v.abs() <= 1e-9 * span.abs().max(f64::MIN_POSITIVE) {
        return "0".into();
    }
    if v.abs() >= 1e5 || v.abs() < 1e-4 {
        return format!("{v:.2e}");
    }
    let s = format!("{v:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

impl Marker {
    /// The shape's outline around `c`, `size` pixels from the centre to the edge.
    fn outline(self, c: (i32, i32), size: i32) -> Vec<(i32, i32)> {
        let r = f64::from(size);
        let at = |x: f64, y: f64| (c.0 + x.round() as i32, c.1 + y.round() as i32);
        match self {
            Marker::Circle => (0..12)
                .map(|k| {
                    let a = f64::from(k) * std::f64::consts::TAU / 12.0;
                    at(r * a.cos(), r * a.sin())
                })
                .collect(),
            Marker::Triangle => vec![
                at(0.0, -1.2 * r),
                at(1.1 * r, 0.8 * r),
                at(-1.1 * r, 0.8 * r),
            ],
            Marker::Square => vec![at(-r, -r), at(r, -r), at(r, r), at(-r, r)],
            Marker::Diamond => vec![
                at(0.0, -1.3 * r),
                at(1.3 * r, 0.0),
                at(0.0, 1.3 * r),
                at(-1.3 * r, 0.0),
            ],
        }
    }
}

/// A legend swatch's four segments and its marker's outline.
type Swatch = ([PathElement<(i32, i32)>; 4], Vec<(i32, i32)>);

/// The parts of a legend swatch: four segments of a 24 px line in the pattern `dash` (always four, so that the
/// composed element has one type), 3 px thick so that its colour reads, and the outline of the series' marker in
/// its middle (empty without one). Coordinates are relative to the swatch's anchor.
fn swatch(style: ShapeStyle, dash: Dash, marker: Option<Marker>, k: f64, size: i32) -> Swatch {
    let len = (24.0 * k) as i32;
    let thick = style.stroke_width((3.0 * k).round() as u32);
    let (d, g) = dash.pattern().map_or((len, 0), |(d, g)| {
        ((f64::from(d) * k) as i32, (f64::from(g) * k) as i32)
    });
    let seg = |i: i32| {
        let a = (i * (d + g)).min(len);
        let b = if dash == Dash::Solid {
            len
        } else {
            (a + d).min(len)
        };
        PathElement::new(vec![(a, 0), (b, 0)], thick)
    };
    let shape = marker.map_or(Vec::new(), |m| m.outline((len / 2, 0), size));
    ([seg(0), seg(1), seg(2), seg(3)], shape)
}

/// The legend element of [`swatch`] at `at`.
macro_rules! swatch_at {
    ($at:expr, $style:expr, $dash:expr, $marker:expr, $k:expr, $size:expr) => {{
        let ([a, b, c, d], shape) = swatch($style, $dash, $marker, $k, $size);
        EmptyElement::at($at) + a + b + c + d + Polygon::new(shape, $style.filled())
    }};
}

/// A linear plotters axis over `lo..hi` (plotted units) whose grid lines and labels are at `ticks` (see [`ticks`]),
/// so that both renderers label the same values.
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

impl Ranged for Axis {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let f = (value - self.lo) / (self.hi - self.lo);
        (f64::from(limit.0) + f * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// The legend corner as plotters names it.
fn label_position(c: Corner) -> SeriesLabelPosition {
    match c {
        Corner::UpperRight => SeriesLabelPosition::UpperRight,
        Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
        Corner::LowerRight => SeriesLabelPosition::LowerRight,
        Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
    }
}

/// Pixel sizes of the PNG/SVG figures at scale 1 (the PNG is drawn at [`SUPERSAMPLE`] times and averaged down).
const FONT_PX: f64 = 14.0;

fn draw_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
    scale: u32,
) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    let k = f64::from(scale);
    let px = |v: f64| (v * k).round() as u32;
    let font = |v: f64| ("sans-serif", v * k);
    root.fill(&WHITE).map_err(e)?;
    let (w, h) = root.dim_in_pixel();
    // The plot area: the figure less the margins, caption and label areas below.
    let plot = (
        f64::from(w) / k - 2.0 * 12.0 - 72.0,
        f64::from(h) / k - 2.0 * 12.0 - 44.0 - 30.0,
    );
    let f = chart.frame(plot, 19.0, 0.56 * FONT_PX);
    let (lx, ly) = (chart.log_x, chart.log_y);
    let xt = ticks(f.x.0, f.x.1, lx);
    let yt = ticks(f.y.0, f.y.1, ly);
    let mut ctx = ChartBuilder::on(root)
        .caption(&chart.title, font(22.0))
        .margin(px(12.0))
        .x_label_area_size(px(44.0))
        .y_label_area_size(px(72.0))
        .build_cartesian_2d(
            Axis {
                lo: f.x.0,
                hi: f.x.1,
                ticks: xt,
            },
            Axis {
                lo: f.y.0,
                hi: f.y.1,
                ticks: yt,
            },
        )
        .map_err(e)?;
    let (xspan, yspan) = (f.x.1 - f.x.0, f.y.1 - f.y.0);
    ctx.configure_mesh()
        .x_label_formatter(&|v| tick_text(*v, lx, xspan))
        .y_label_formatter(&|v| tick_text(*v, ly, yspan))
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style(font(FONT_PX))
        .axis_desc_style(font(16.0))
        .bold_line_style(RGBColor(225, 225, 225).stroke_width(px(1.0)))
        .axis_style(RGBColor(90, 90, 90).stroke_width(px(1.0)))
        .set_all_tick_mark_size(px(4.0))
        .draw()
        .map_err(e)?;
    let grey = RGBColor(110, 110, 110);
    let guide_style = ShapeStyle::from(&grey).stroke_width(px(1.5));
    let scaled = |(d, g): (u32, u32)| (px(f64::from(d)), px(f64::from(g)));
    // Horizontal guides dotted, vertical ones (the steady window's start) long-dashed.
    let horizontal = (chart.guides.iter()).filter_map(|(v, l)| Some((plotted(*v, ly)?, l, false)));
    let vertical = (chart.vguides.iter()).filter_map(|(v, l)| Some((plotted(*v, lx)?, l, true)));
    for (g, label, vertical) in horizontal.chain(vertical) {
        let (line, pattern, legend) = if vertical {
            (vec![(g, f.y.0), (g, f.y.1)], (10, 4), Dash::LongDash)
        } else {
            (vec![(f.x.0, g), (f.x.1, g)], (3, 4), Dash::Dotted)
        };
        let (d, gap) = scaled(pattern);
        let anno = ctx
            .draw_series(DashedLineSeries::new(line, d, gap, guide_style))
            .map_err(e)?;
        if !label.is_empty() {
            anno.label(label.as_str())
                .legend(move |at| swatch_at!(at, guide_style, legend, None, k, 0));
        }
    }
    for s in &chart.series {
        let color = series_color(s.color);
        let style = ShapeStyle::from(&color).stroke_width(px(2.0));
        let pts: Vec<(f64, f64)> =
            s.x.iter()
                .zip(&s.y)
                .filter_map(|(&a, &b)| Some((plotted(a, lx)?, plotted(b, ly)?)))
                .collect();
        let anno = match s.dash.pattern() {
            Some(p) => {
                let (d, g) = scaled(p);
                ctx.draw_series(DashedLineSeries::new(pts, d, g, style))
                    .map_err(e)?
            }
            None => ctx.draw_series(LineSeries::new(pts, style)).map_err(e)?,
        };
        let (marker, size, dash) = (s.marker, (4.0 * k) as i32, s.dash);
        anno.label(s.label.as_str())
            .legend(move |at| swatch_at!(at, style, dash, marker, k, size));
        if let Some(m) = s.marker {
            let at: Vec<(f64, f64)> = s
                .marker_indices()
                .into_iter()
                .filter_map(|i| Some((plotted(s.x[i], lx)?, plotted(s.y[i], ly)?)))
                .collect();
            let fill = style.filled();
            ctx.draw_series(
                at.into_iter()
                    .map(|p| EmptyElement::at(p) + Polygon::new(m.outline((0, 0), size), fill)),
            )
            .map_err(e)?;
        }
    }
    if !chart.legend_labels().is_empty() {
        ctx.configure_series_labels()
            .position(label_position(f.corner))
            .margin(px(LEGEND_INSET))
            .legend_area_size(px(30.0))
            .label_font(font(FONT_PX))
            .border_style(RGBColor(180, 180, 180))
            .background_style(WHITE.mix(0.85))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)
}

/// A figure that draws itself on any plotters backend (so that one writer makes its PNG and its SVG).
pub(crate) trait Figure {
    /// Draws on `root`, every pixel size (fonts, margins, line widths) multiplied by `scale`; the error is a
    /// message.
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        scale: u32,
    ) -> Result<(), String>;
}

impl Figure for Chart {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        scale: u32,
    ) -> Result<(), String> {
        draw_chart(&root, self, scale)
    }
}

/// The PNG is drawn this many times larger and averaged down (each pixel the mean of a block of this size
/// squared), which anti-aliases its lines.
pub const SUPERSAMPLE: u32 = 3;

/// `fig` as a PNG file's bytes: drawn at [`SUPERSAMPLE`] times `size`, averaged down to `size`.
fn png_bytes(fig: &impl Figure, size: (u32, u32)) -> Result<Vec<u8>, String> {
    let k = SUPERSAMPLE;
    let (w, h) = (size.0 as usize, size.1 as usize);
    let (bw, bh) = (w * k as usize, h * k as usize);
    let mut big = vec![255u8; bw * bh * 3];
    {
        let root =
            BitMapBackend::with_buffer(&mut big, (size.0 * k, size.1 * k)).into_drawing_area();
        fig.draw(root, k)?;
    }
    let mut small = vec![0u8; w * h * 3];
    let n = k * k;
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let mut sum = 0u32;
                for dy in 0..k as usize {
                    let row = (y * k as usize + dy) * bw;
                    for dx in 0..k as usize {
                        sum += u32::from(big[(row + x * k as usize + dx) * 3 + c]);
                    }
                }
                small[(y * w + x) * 3 + c] = ((sum + n / 2) / n) as u8;
            }
        }
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(&small).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Draws `fig` to `<stem>.png` and `<stem>.svg` (each written atomically) at `size` and returns both paths.
///
/// # Errors
/// [`ReportError::Plot`] or [`ReportError::Io`] naming the file.
pub(crate) fn save_figure(
    fig: &impl Figure,
    stem: &Path,
    size: (u32, u32),
) -> Result<Vec<PathBuf>, ReportError> {
    register_font();
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    if let Some(dir) = png.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let plot_err = |path: &Path, message: String| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    };
    let bytes = png_bytes(fig, size).map_err(|m| plot_err(&png, m))?;
    write_atomic(&png, &bytes)?;
    let mut text = String::new();
    fig.draw(
        SVGBackend::with_string(&mut text, size).into_drawing_area(),
        1,
    )
    .map_err(|m| plot_err(&svg, m))?;
    write_atomic(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

/// Draws `chart` to `<stem>.png` and `<stem>.svg` (each written atomically) and returns both paths.
///
/// # Errors
/// [`ReportError::Plot`] or [`ReportError::Io`] naming the file.
pub fn save_chart(
    chart: &Chart,
    stem: &Path,
    size: (u32, u32),
) -> Result<Vec<PathBuf>, ReportError> {
    save_figure(chart, stem, size)
}

/// Size of time charts (px).
pub const TIME_CHART: (u32, u32) = (960, 480);
/// Size of path charts (px).
pub const PATH_CHART: (u32, u32) = (640, 640);

fn column(traj: &Trajectory, f: impl Fn(usize) -> f64) -> Vec<f64> {
    (0..traj.len()).map(f).collect()
}

/// The standard charts of a run as `(file stem, chart, size)`: `tracking_errors`, `error_norm` (log: |e| and
/// max_j |e_j| against the settling thresholds), `q<j>` (q_j against q_dj), `speed_errors`, `dq<j>`, `path` (planar
/// arms: the tip in the y-z plane over the desired path), `torques` and `lyapunov` (log). With the start of the
/// steady window `steady_from` (s), the time charts mark it, and `tracking_errors_steady` and `torques_steady`
/// show the window alone (its band is invisible next to the start-up transient on a shared scale).
pub fn run_charts(
    traj: &Trajectory,
    planar: bool,
    steady_from: Option<f64>,
) -> Vec<(String, Chart, (u32, u32))> {
    let t = &traj.t;
    let mut charts = joint_charts(traj);
    charts.push(("error_norm".to_string(), error_norm_chart(traj), TIME_CHART));
    let mut v = Chart::new("Lyapunov function V(t) (log scale)", "time (s)", "V (J)").line(
        "V (eq. 4.3.7)",
        t.clone(),
        traj.lyapunov.clone(),
        4,
        false,
    );
    v.log_y = true;
    charts.push(("lyapunov".to_string(), v, TIME_CHART));
    if planar {
        charts.push(("path".to_string(), path_chart(traj), PATH_CHART));
    }
    if let Some(t0) = steady_from.filter(|t0| t.first().is_some_and(|a| t0 > a)) {
        mark_steady_window(&mut charts, t0);
    }
    charts
}

/// Per joint `q<j>` and `dq<j>` (against the reference), then `tracking_errors`, `speed_errors` and `torques`
/// with one line per joint.
fn joint_charts(traj: &Trajectory) -> Vec<(String, Chart, (u32, u32))> {
    let n = traj.n;
    let t = traj.t.clone();
    let mut charts = Vec::new();
    let mut errors = Chart::new("Tracking errors e = q - q_d", "time (s)", "error (rad)");
    let mut speed = Chart::new(
        "Speed errors e' = q' - q_d'",
        "time (s)",
        "speed error (rad/s)",
    );
    let mut torques = Chart::new("Joint torques", "time (s)", "torque (N m)");
    for j in 0..n {
        errors = errors.line(
            &format!("e{}", j + 1),
            t.clone(),
            column(traj, |i| traj.error(i, j)),
            j,
            false,
        );
        speed = speed.line(
            &format!("e'{}", j + 1),
            t.clone(),
            column(traj, |i| traj.velocity_error(i, j)),
            j,
            false,
        );
        torques = torques.line(
            &format!("tau{}", j + 1),
            t.clone(),
            column(traj, |i| traj.tau_at(i)[j]),
            j,
            false,
        );
        let q = Chart::new(
            &format!("Joint {} position", j + 1),
            "time (s)",
            &format!("q{} (rad)", j + 1),
        )
        .line(
            &format!("q{}", j + 1),
            t.clone(),
            column(traj, |i| traj.q_at(i)[j]),
            0,
            false,
        )
        .line(
            &format!("q_d{}", j + 1),
            t.clone(),
            column(traj, |i| traj.q_ref_at(i)[j]),
            1,
            true,
        );
        charts.push((format!("q{}", j + 1), q, TIME_CHART));
        let dq = Chart::new(
            &format!("Joint {} velocity", j + 1),
            "time (s)",
            &format!("q{}' (rad/s)", j + 1),
        )
        .line(
            &format!("q{}'", j + 1),
            t.clone(),
            column(traj, |i| traj.v_at(i)[j]),
            0,
            false,
        )
        .line(
            &format!("q_d{}'", j + 1),
            t.clone(),
            column(traj, |i| traj.v_ref_at(i)[j]),
            1,
            true,
        );
        charts.push((format!("dq{}", j + 1), dq, TIME_CHART));
    }
    charts.push(("tracking_errors".to_string(), errors, TIME_CHART));
    charts.push(("speed_errors".to_string(), speed, TIME_CHART));
    charts.push(("torques".to_string(), torques, TIME_CHART));
    charts
}

/// `error_norm` on a log axis: |e| and max_j |e_j| against the settling thresholds they cross (one legend entry).
fn error_norm_chart(traj: &Trajectory) -> Chart {
    let n = traj.n;
    let t = traj.t.clone();
    let mut norm = Chart::new("Error norm |e| (log scale)", "time (s)", "error (rad)")
        .line(
            "|e|",
            t.clone(),
            column(traj, |i| traj.error_norm(i)),
            0,
            false,
        )
        .line(
            "max_j |e_j| (settling is measured on it)",
            t.clone(),
            column(traj, |i| {
                (0..n).map(|j| traj.error(i, j).abs()).fold(0.0, f64::max)
            }),
            3,
            false,
        );
    norm.log_y = true;
    // The settling thresholds the errors reach: one legend entry for all of them.
    let top = norm.series[1].y.iter().copied().fold(0.0, f64::max);
    let low = norm.series[1]
        .y
        .iter()
        .copied()
        .filter(|v| *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let shown: Vec<f64> = SETTLING_THRESHOLDS
        .iter()
        .copied()
        .filter(|h| *h <= top && *h >= low)
        .collect();
    for (k, h) in shown.iter().enumerate() {
        let label = if k == 0 {
            let list: Vec<String> = shown
                .iter()
                .map(|h| armctl_sim::format::sig_trimmed(*h, 3))
                .collect();
            format!("settling thresholds {} rad", list.join(", "))
        } else {
            String::new()
        };
        norm.guides.push((*h, label));
    }
    norm
}

/// The tip's path in the y-z plane over the desired one, to scale.
fn path_chart(traj: &Trajectory) -> Chart {
    let mut path = Chart::new("End-effector path in the y-z plane", "y (m)", "z (m)")
        .line(
            "desired",
            column(traj, |i| traj.tip_ref[i][1]),
            column(traj, |i| traj.tip_ref[i][2]),
            1,
            true,
        )
        .line(
            "actual",
            column(traj, |i| traj.tip[i][1]),
            column(traj, |i| traj.tip[i][2]),
            0,
            false,
        );
    path.equal_aspect = true;
    path
}

/// Marks the steady window's start `t0` (s) on the time charts (not on `q<j>`, `dq<j>`) and adds the
/// `tracking_errors_steady` and `torques_steady` views of the window alone.
fn mark_steady_window(charts: &mut Vec<(String, Chart, (u32, u32))>, t0: f64) {
    let mark = format!(
        "steady window from {} s",
        armctl_sim::format::sig_trimmed(t0, 3)
    );
    for (stem, c, _) in charts.iter_mut() {
        if c.x_label == "time (s)" && !stem.starts_with('q') && !stem.starts_with("dq") {
            c.vguides.push((t0, mark.clone()));
        }
    }
    for (stem, title) in [
        ("tracking_errors", "Tracking errors in the steady window"),
        ("torques", "Joint torques in the steady window"),
    ] {
        let Some(full) = charts
            .iter()
            .find(|(s, _, _)| s == stem)
            .map(|c| c.1.clone())
        else {
            continue;
        };
        let mut zoom = Chart::new(title, &full.x_label, &full.y_label);
        for s in &full.series {
            let keep: Vec<usize> = (0..s.x.len()).filter(|&i| s.x[i] >= t0).collect();
            zoom = zoom.line(
                &s.label,
                keep.iter().map(|&i| s.x[i]).collect(),
                keep.iter().map(|&i| s.y[i]).collect(),
                s.color,
                false,
            );
        }
        charts.push((format!("{stem}_steady"), zoom, TIME_CHART));
    }
}

/// Draws the standard figures of a run ([`run_charts`]) into `dir`; returns every file written.
///
/// # Errors
/// [`ReportError`] naming the first file that fails.
pub fn run_figures(
    traj: &Trajectory,
    dir: &Path,
    planar: bool,
    steady_from: Option<f64>,
) -> Result<Vec<PathBuf>, ReportError> {
    save_all(&run_charts(traj, planar, steady_from), dir)
}

/// Draws overlaid figures of several runs ([`compare_charts`]) into `dir`; returns every file written.
///
/// # Errors
/// [`ReportError`] naming the first file that fails.
pub fn compare_figures(
    runs: &[(String, &Trajectory)],
    dir: &Path,
    planar: bool,
) -> Result<Vec<PathBuf>, ReportError> {
    save_all(&compare_charts(runs, planar), dir)
}

fn save_all(
    charts: &[(String, Chart, (u32, u32))],
    dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    for (stem, chart, size) in charts {
        files.extend(save_chart(chart, &dir.join(stem), *size)?);
    }
    Ok(files)
}

/// Overlaid charts of several runs of one scenario (one colour per run) as `(file stem, chart, size)`:
/// `compare_error_norm` (log), `compare_torques` (|tau| norm), `compare_path` (planar arms).
pub fn compare_charts(
    runs: &[(String, &Trajectory)],
    planar: bool,
) -> Vec<(String, Chart, (u32, u32))> {
    let mut charts = Vec::new();
    let mut norm = Chart::new(
        "Tracking error norm |e| (log scale)",
        "time (s)",
        "|e| (rad)",
    );
    norm.log_y = true;
    let mut tau = Chart::new("Torque norm |tau|", "time (s)", "|tau| (N m)");
    let mut path = Chart::new("End-effector paths in the y-z plane", "y (m)", "z (m)");
    path.equal_aspect = true;
    if let Some((_, first)) = runs.first() {
        path = path.line(
            "desired",
            column(first, |i| first.tip_ref[i][1]),
            column(first, |i| first.tip_ref[i][2]),
            7,
            true,
        );
    }
    // Runs can coincide (two laws that differ only in a feedforward term): each gets its own colour, pattern and
    // marker, so that a curve hidden under another still shows.
    for (k, (name, traj)) in runs.iter().enumerate() {
        let (dash, marker) = (Dash::cycle(k), Some(Marker::cycle(k)));
        norm = norm
            .line(
                name,
                traj.t.clone(),
                column(traj, |i| traj.error_norm(i)),
                k,
                false,
            )
            .styled(dash, marker);
        let tn = column(traj, |i| {
            traj.tau_at(i).iter().map(|x| x * x).sum::<f64>().sqrt()
        });
        tau = tau
            .line(name, traj.t.clone(), tn, k, false)
            .styled(dash, marker);
        path = path
            .line(
                name,
                column(traj, |i| traj.tip[i][1]),
                column(traj, |i| traj.tip[i][2]),
                k,
                false,
            )
            .styled(dash, marker);
    }
    charts.push(("compare_error_norm".to_string(), norm, TIME_CHART));
    charts.push(("compare_torques".to_string(), tau, TIME_CHART));
    if planar {
        charts.push(("compare_path".to_string(), path, PATH_CHART));
    }
    charts
}
