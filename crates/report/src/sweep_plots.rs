//! Sweep figures: a heatmap of one metric over two grid axes, and empirical CDFs of metrics over runs.

use crate::plots::{save_chart, save_figure, Chart, Figure, TIME_CHART};
use crate::ReportError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// What a heatmap cell holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cell {
    /// The value (the worst over the cell's runs), coloured.
    Value(f64),
    /// Every run of the cell is ok but at least one never got there (an infinite settling time): light grey,
    /// the colour bar's `never` entry.
    Never,
    /// A run of the cell diverged or failed: hatched dark grey.
    Failed,
    /// No run landed in the cell.
    Empty,
}

impl Cell {
    /// The value, for a coloured cell.
    pub fn value(self) -> Option<f64> {
        match self {
            Cell::Value(v) => Some(v),
            _ => None,
        }
    }
}

/// The fill of a [`Cell::Never`] cell.
pub const NEVER_GREY: RGBColor = RGBColor(222, 222, 222);
/// The fill of a [`Cell::Failed`] cell (hatched in [`HATCH_GREY`]).
pub const FAILED_GREY: RGBColor = RGBColor(165, 165, 165);
/// The hatching of a [`Cell::Failed`] cell.
pub const HATCH_GREY: RGBColor = RGBColor(90, 90, 90);

/// A heatmap: `values[i][j]` at `x_values[i]`, `y_values[j]` (see [`Cell`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Title.
    pub title: String,
    /// x-axis name.
    pub x_label: String,
    /// y-axis name.
    pub y_label: String,
    /// Name of the coloured quantity, with unit.
    pub value_label: String,
    /// Tick values of the columns.
    pub x_values: Vec<String>,
    /// Tick values of the rows.
    pub y_values: Vec<String>,
    /// Cell values, `[x][y]`.
    pub values: Vec<Vec<Cell>>,
    /// Colour on a log scale.
    pub log: bool,
    /// A cell to outline in red (the worst run's), `(x, y)`.
    pub highlight: Option<(usize, usize)>,
}

/// Viridis-like colour at `s` in [0, 1] (piecewise linear through five anchors).
pub fn colormap(s: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let s = if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = s * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (A[i], A[i + 1]);
    let c = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

impl Heatmap {
    /// The colour range (log10 values when `log`), from the finite (and, on a log scale, positive) cells.
    fn range(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for v in self.values.iter().flatten().filter_map(|c| c.value()) {
            let t = if self.log { v.log10() } else { v };
            if t.is_finite() {
                lo = lo.min(t);
                hi = hi.max(t);
            }
        }
        if !lo.is_finite() {
            return (0.0, 1.0);
        }
        if hi - lo < 1e-12 {
            (lo - 0.5, hi + 0.5)
        } else {
            (lo, hi)
        }
    }

    /// The cell's position in the colour range, or `None` when it has no colour.
    pub fn level(&self, cell: Cell) -> Option<f64> {
        let v = cell.value()?;
        let (lo, hi) = self.range();
        let t = if self.log { v.log10() } else { v };
        t.is_finite().then(|| (t - lo) / (hi - lo))
    }
}

/// Tick labels of a cell axis: `values[i]` at the cell centre `i + 0.5`, nothing elsewhere.
fn cell_labels(values: &[String]) -> impl Fn(&f64) -> String + '_ {
    move |v: &f64| {
        let i = (v - 0.5).round();
        if (v - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
            values.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    }
}

/// The text of a colour-bar tick at `v` (log10 of the value on a log scale): 3 significant digits.
fn bar_label(v: f64, log: bool) -> String {
    armctl_sim::format::sig_trimmed(if log { 10f64.powf(v) } else { v }, 3)
}

fn draw_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    h: &Heatmap,
    scale: u32,
) -> Result<(), String> {
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    let k = f64::from(scale);
    let px = |v: f64| (v * k).round() as u32;
    let font = |v: f64| ("sans-serif", v * k);
    root.fill(&WHITE).map_err(e)?;
    let (w, hpx) = root.dim_in_pixel();
    let (upper, key) = root.split_vertically(hpx.saturating_sub(px(34.0)));
    let (main, bar) = upper.split_horizontally(w.saturating_sub(px(130.0)));
    let nx = h.x_values.len().max(1);
    let ny = h.y_values.len().max(1);
    let mut ctx = ChartBuilder::on(&main)
        .caption(&h.title, font(20.0))
        .margin(px(12.0))
        .x_label_area_size(px(50.0))
        .y_label_area_size(px(70.0))
        .build_cartesian_2d(0f64..nx as f64, 0f64..ny as f64)
        .map_err(e)?;
    let xl = cell_labels(&h.x_values);
    let yl = cell_labels(&h.y_values);
    ctx.configure_mesh()
        .disable_mesh()
        .x_labels(2 * nx + 1)
        .y_labels(2 * ny + 1)
        .x_label_formatter(&xl)
        .y_label_formatter(&yl)
        .x_desc(&h.x_label)
        .y_desc(&h.y_label)
        .label_style(font(12.0))
        .axis_desc_style(font(15.0))
        .set_all_tick_mark_size(px(4.0))
        .draw()
        .map_err(e)?;
    let hatch = ShapeStyle::from(&HATCH_GREY).stroke_width(px(1.0));
    for (i, col) in h.values.iter().enumerate() {
        for (j, v) in col.iter().enumerate() {
            let (x0, y0) = (i as f64, j as f64);
            let rect = [(x0, y0), (x0 + 1.0, y0 + 1.0)];
            let fill = match (h.level(*v), v) {
                (Some(s), _) => colormap(s),
                (None, Cell::Never) => NEVER_GREY,
                (None, Cell::Failed) => FAILED_GREY,
                (None, _) => WHITE,
            };
            ctx.draw_series(std::iter::once(Rectangle::new(rect, fill.filled())))
                .map_err(e)?;
            if *v == Cell::Failed {
                // Three diagonals across the cell.
                let lines = [0.0, 0.5, -0.5].map(|o: f64| {
                    let (a, b) = (
                        (o.max(0.0), (-o).max(0.0)),
                        (1.0 - (-o).max(0.0), 1.0 - o.max(0.0)),
                    );
                    PathElement::new(vec![(x0 + a.0, y0 + a.1), (x0 + b.0, y0 + b.1)], hatch)
                });
                ctx.draw_series(lines).map_err(e)?;
            }
        }
    }
    if let Some((i, j)) = h.highlight {
        let rect = [(i as f64, j as f64), (i as f64 + 1.0, j as f64 + 1.0)];
        ctx.draw_series(std::iter::once(Rectangle::new(
            rect,
            ShapeStyle::from(&RGBColor(220, 20, 20)).stroke_width(px(3.0)),
        )))
        .map_err(e)?;
    }
    // Colour bar, with a `never` box below it when a cell never got there.
    let has_never = h.values.iter().flatten().any(|c| *c == Cell::Never);
    let (lo, hi) = h.range();
    let mut bctx = ChartBuilder::on(&bar)
        .margin_top(px(44.0))
        .margin_bottom(px(if has_never { 90.0 } else { 62.0 }))
        .margin_right(px(10.0))
        .y_label_area_size(px(70.0))
        .build_cartesian_2d(0f64..1.0, lo..hi)
        .map_err(e)?;
    let log = h.log;
    bctx.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_formatter(&|v| bar_label(*v, log))
        .y_desc(&h.value_label)
        .label_style(font(11.0))
        .axis_desc_style(font(13.0))
        .set_all_tick_mark_size(px(4.0))
        .draw()
        .map_err(e)?;
    let steps = 64;
    for s in 0..steps {
        let a = lo + (hi - lo) * s as f64 / steps as f64;
        let b = lo + (hi - lo) * (s + 1) as f64 / steps as f64;
        bctx.draw_series(std::iter::once(Rectangle::new(
            [(0.0, a), (1.0, b)],
            colormap((s as f64 + 0.5) / steps as f64).filled(),
        )))
        .map_err(e)?;
    }
    if has_never {
        let (bw, bh) = bar.dim_in_pixel();
        let (x, y) = ((70.0 * k) as i32, bh as i32 - (70.0 * k) as i32);
        let side = (bw as i32 - x - (10.0 * k) as i32).max(1);
        bar.draw(&Rectangle::new(
            [(x, y), (x + side, y + (18.0 * k) as i32)],
            NEVER_GREY.filled(),
        ))
        .map_err(e)?;
        bar.draw(&Text::new(
            "never",
            (x - (40.0 * k) as i32, y + (3.0 * k) as i32),
            font(11.0),
        ))
        .map_err(e)?;
    }
    // Key: what grey and hatching mean, and the outline.
    let mut notes = Vec::new();
    if h.values.iter().flatten().any(|c| *c == Cell::Failed) {
        notes.push("hatched: a run of the cell diverged or failed");
    }
    if has_never {
        notes.push("light grey (never): a run never got below the threshold");
    }
    if h.highlight.is_some() {
        notes.push("red outline: the worst run");
    }
    if !notes.is_empty() {
        key.draw(&Text::new(
            notes.join(";  "),
            ((12.0 * k) as i32, (8.0 * k) as i32),
            font(13.0),
        ))
        .map_err(e)?;
    }
    root.present().map_err(e)
}

/// Size of heatmaps (px).
pub const HEATMAP_SIZE: (u32, u32) = (820, 640);

/// Draws `h` to `<stem>.png` and `<stem>.svg` (atomically) and returns both paths.
///
/// # Errors
/// [`ReportError::Plot`] or [`ReportError::Io`] naming the file.
pub fn save_heatmap(h: &Heatmap, stem: &Path) -> Result<Vec<PathBuf>, ReportError> {
    save_figure(h, stem, HEATMAP_SIZE)
}

impl Figure for Heatmap {
    fn draw<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, Shift>,
        scale: u32,
    ) -> Result<(), String> {
        draw_heatmap(root, self, scale)
    }
}

/// The empirical CDF of `values` as a step line: `(x, fraction of values <= x)`, non-finite values dropped;
/// more than `max_points` values are thinned to evenly spaced order statistics.
pub fn ecdf(values: &[f64], max_points: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    let take = n.min(max_points.max(2));
    let mut xs = Vec::with_capacity(2 * take);
    let mut ys = Vec::with_capacity(2 * take);
    for k in 0..take {
        let i = if take == n {
            k
        } else {
            k * (n - 1) / (take - 1)
        };
        let before = if xs.is_empty() {
            0.0
        } else {
            *ys.last().unwrap()
        };
        xs.push(v[i]);
        ys.push(before);
        xs.push(v[i]);
        ys.push((i + 1) as f64 / n as f64);
    }
    (xs, ys)
}

/// Draws the empirical CDF of `values` to `<stem>.png/.svg`; `log_x` puts the values on a log axis.
///
/// # Errors
/// As [`save_chart`].
pub fn save_ecdf(
    title: &str,
    x_label: &str,
    values: &[f64],
    log_x: bool,
    stem: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    save_chart(
        &ecdf_chart(title, x_label, values, log_x, 4000),
        stem,
        TIME_CHART,
    )
}

/// The chart of the empirical CDF of `values` ([`ecdf`] with at most `max_points` steps); `log_x` draws the
/// positive values on a log axis (labelled in the values' own unit).
pub fn ecdf_chart(
    title: &str,
    x_label: &str,
    values: &[f64],
    log_x: bool,
    max_points: usize,
) -> Chart {
    let shown: Vec<f64> = if log_x {
        values.iter().copied().filter(|v| *v > 0.0).collect()
    } else {
        values.to_vec()
    };
    let (x, y) = ecdf(&shown, max_points);
    let mut chart = Chart::new(title, x_label, "fraction of runs").line(
        &format!("{} runs", shown.len()),
        x,
        y,
        0,
        false,
    );
    chart.log_x = log_x;
    chart
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-12;

    #[test]
    fn ecdf_steps_reach_one_and_count_ties() {
        let (x, y) = ecdf(&[3.0, 1.0, 2.0, 2.0, f64::NAN], 100);
        assert_eq!(x, vec![1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0]);
        assert!((y[1] - 0.25).abs() < TOL);
        assert!((y[5] - 0.75).abs() < TOL);
        assert!((y[7] - 1.0).abs() < TOL);
    }

    #[test]
    fn colormap_ends_are_the_anchors() {
        assert_eq!(colormap(0.0), RGBColor(68, 1, 84));
        assert_eq!(colormap(1.0), RGBColor(253, 231, 37));
        assert_eq!(colormap(f64::NAN), RGBColor(68, 1, 84));
    }
}
