//! Figures as PNG and SVG, drawn with plotters and the embedded DejaVu Sans font.
//!
//! [`save_chart`] draws one [`Chart`] (lines over a shared x axis, optional log-scale y, optional equal aspect);
//! [`run_figures`] draws the standard set of a run; [`compare_figures`] overlays several runs.

use crate::files::{temp_path, write_atomic};
use crate::ReportError;
use armctl_sim::trajectory::Trajectory;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded font is valid; a failure would only make text invisible, never break a run.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Line colours, cycled.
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

/// One line of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates (same length).
    pub y: Vec<f64>,
    /// Index into [`PALETTE`].
    pub color: usize,
    /// Dashed (references) or solid.
    pub dashed: bool,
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
    /// Log-scale y axis (non-positive values are clipped to the smallest positive one).
    pub log_y: bool,
    /// Same scale on both axes (paths in a plane).
    pub equal_aspect: bool,
    /// Optional horizontal guide lines `(value, label)` drawn dotted grey.
    pub guides: Vec<(f64, String)>,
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
            equal_aspect: false,
            guides: Vec::new(),
        }
    }

    /// Adds a line.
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
            dashed,
        });
        self
    }
}

fn ranges(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &chart.series {
        for (&x, &y) in s.x.iter().zip(&s.y) {
            if x.is_finite() && y.is_finite() && (!chart.log_y || y > 0.0) {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    for (g, _) in &chart.guides {
        if g.is_finite() && (!chart.log_y || *g > 0.0) {
            yr = (yr.0.min(*g), yr.1.max(*g));
        }
    }
    if !xr.0.is_finite() {
        xr = (0.0, 1.0);
    }
    if !yr.0.is_finite() {
        yr = if chart.log_y {
            (1e-3, 1.0)
        } else {
            (-1.0, 1.0)
        };
    }
    let widen = |(a, b): (f64, f64), log: bool| -> (f64, f64) {
        if log {
            let (a, b) = if b <= a * 1.0001 {
                (a / 2.0, b * 2.0)
            } else {
                (a, b)
            };
            (a / 1.5, b * 1.5)
        } else {
            let span = if b > a { b - a } else { a.abs().max(1e-9) };
            (a - 0.05 * span, b + 0.05 * span)
        }
    };
    let mut x = if chart.equal_aspect {
        widen(xr, false)
    } else {
        xr
    };
    let mut y = widen(yr, chart.log_y);
    if chart.equal_aspect {
        let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
        let half = (x.1 - x.0).max(y.1 - y.0) / 2.0;
        x = (cx - half, cx + half);
        y = (cy - half, cy + half);
    }
    (x, y)
}

/// Axis tick text: `1e-5` style on log axes, up to 6 significant digits (and a clean `0`) on linear ones.
fn tick_label(v: f64, log: bool, span: f64) -> String {
    if log {
        let e = v.log10().round();
        if (v / 10f64.powf(e) - 1.0).abs() < 1e-6 {
            return format!("1e{}", e as i32);
        }
        return format!("{v:.1e}");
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

fn draw_on<DB, Y>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
    x: (f64, f64),
    y: Y,
) -> Result<(), String>
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut ctx = ChartBuilder::on(root)
        .caption(&chart.title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(x.0..x.1, y)
        .map_err(e)?;
    let (log, xspan) = (chart.log_y, x.1 - x.0);
    let yr = ranges(chart).1;
    let yspan = yr.1 - yr.0;
    ctx.configure_mesh()
        .x_label_formatter(&|v| tick_label(*v, false, xspan))
        .y_label_formatter(&|v| tick_label(*v, log, yspan))
        .x_desc(&chart.x_label)
        .y_desc(&chart.y_label)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (g, label) in &chart.guides {
        let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
        ctx.draw_series(DashedLineSeries::new(
            vec![(x.0, *g), (x.1, *g)],
            3,
            5,
            style,
        ))
        .map_err(e)?
        .label(label.as_str())
        .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 20, py)], style));
    }
    for s in &chart.series {
        let color = PALETTE[s.color % PALETTE.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let floor = if chart.log_y {
            s.y.iter()
                .copied()
                .filter(|v| *v > 0.0)
                .fold(f64::INFINITY, f64::min)
        } else {
            f64::NEG_INFINITY
        };
        let pts: Vec<(f64, f64)> =
            s.x.iter()
                .zip(&s.y)
                .filter(|(a, b)| a.is_finite() && b.is_finite())
                .map(|(&a, &b)| (a, if chart.log_y { b.max(floor) } else { b }))
                .collect();
        let anno = if s.dashed {
            ctx.draw_series(DashedLineSeries::new(pts, 8, 5, style))
                .map_err(e)?
        } else {
            ctx.draw_series(LineSeries::new(pts, style)).map_err(e)?
        };
        anno.label(s.label.as_str())
            .legend(move |(px, py)| PathElement::new(vec![(px, py), (px + 20, py)], style));
    }
    ctx.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .border_style(RGBColor(180, 180, 180))
        .background_style(WHITE.mix(0.7))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)
}

fn draw_chart<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    chart: &Chart,
) -> Result<(), String> {
    let (x, y) = ranges(chart);
    if chart.log_y {
        draw_on(&root, chart, x, (y.0..y.1).log_scale())
    } else {
        draw_on(&root, chart, x, y.0..y.1)
    }
}

/// A figure that draws itself on any plotters backend (so that one writer makes its PNG and its SVG).
pub(crate) trait Figure {
    /// Draws on `root`; the error is a message.
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

impl Figure for Chart {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        draw_chart(root, self)
    }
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
    // PNG: the bitmap backend infers the format from the extension, so the temporary file keeps it.
    let tmp_png = temp_path(&png, ".png");
    let drawn = fig.draw(BitMapBackend::new(&tmp_png, size).into_drawing_area());
    if let Err(m) = drawn {
        let _ = std::fs::remove_file(&tmp_png);
        return Err(plot_err(&png, m));
    }
    std::fs::rename(&tmp_png, &png).map_err(|source| ReportError::Io {
        path: png.clone(),
        source,
    })?;
    let mut text = String::new();
    fig.draw(SVGBackend::with_string(&mut text, size).into_drawing_area())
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

/// The standard charts of a run as `(file stem, chart, size)`: `tracking_errors`, `error_norm` (log), `q<j>` (q_j
/// against q_dj), `speed_errors`, `dq<j>`, `path` (planar arms: the tip in the y-z plane over the desired path),
/// `torques` and `lyapunov` (log).
pub fn run_charts(traj: &Trajectory, planar: bool) -> Vec<(String, Chart, (u32, u32))> {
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
    let mut norm = Chart::new("Error norm |e| (log scale)", "time (s)", "|e| (rad)").line(
        "|e|",
        t.clone(),
        column(traj, |i| traj.error_norm(i)),
        0,
        false,
    );
    norm.log_y = true;
    charts.push(("error_norm".to_string(), norm, TIME_CHART));
    let mut v = Chart::new("Lyapunov function V(t) (log scale)", "time (s)", "V").line(
        "V (eq. 4.3.7)",
        t.clone(),
        traj.lyapunov.clone(),
        4,
        false,
    );
    v.log_y = true;
    charts.push(("lyapunov".to_string(), v, TIME_CHART));
    if planar {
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
        charts.push(("path".to_string(), path, PATH_CHART));
    }
    charts
}

/// Draws the standard figures of a run ([`run_charts`]) into `dir`; returns every file written.
///
/// # Errors
/// [`ReportError`] naming the first file that fails.
pub fn run_figures(
    traj: &Trajectory,
    dir: &Path,
    planar: bool,
) -> Result<Vec<PathBuf>, ReportError> {
    save_all(&run_charts(traj, planar), dir)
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
    for (k, (name, traj)) in runs.iter().enumerate() {
        norm = norm.line(
            name,
            traj.t.clone(),
            column(traj, |i| traj.error_norm(i)),
            k,
            false,
        );
        let tn = column(traj, |i| {
            traj.tau_at(i).iter().map(|x| x * x).sum::<f64>().sqrt()
        });
        tau = tau.line(name, traj.t.clone(), tn, k, false);
        path = path.line(
            name,
            column(traj, |i| traj.tip[i][1]),
            column(traj, |i| traj.tip[i][2]),
            k,
            false,
        );
    }
    charts.push(("compare_error_norm".to_string(), norm, TIME_CHART));
    charts.push(("compare_torques".to_string(), tau, TIME_CHART));
    if planar {
        charts.push(("compare_path".to_string(), path, PATH_CHART));
    }
    charts
}
