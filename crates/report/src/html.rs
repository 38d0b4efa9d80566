//! Self-contained HTML reports: one file with inline styles, script, SVG figures and data; it opens offline.
//!
//! [`run_report`] (for `run`, `compare` and `certify --simulate`) holds a header with the scenario and the headline
//! numbers, an animation of the arm drawn to scale (play/pause, speed, time slider; URDF arms as a 3-D stick figure
//! projected on a chosen view plane), and every figure of the run as inline SVG with hover read-outs.
//! [`sweep_report`] holds the sweep's summary, heatmaps (each cell names its runs), empirical CDFs and the runs to
//! reproduce. The page exposes `window.armctlReport` (current frame, play state, figure count) for browser tests.

use crate::plots::{
    compare_charts, plotted, run_charts, series_hex, tick_text, ticks, Chart, Dash, Marker,
};
use crate::sweep_plots::{
    colormap, ecdf_chart, Cell, Heatmap, FAILED_GREY, HATCH_GREY, NEVER_GREY,
};
use armctl_scenario::RunInfo;
use armctl_sim::metrics::{rank_by_steady_rms, threshold_key, Metrics, SETTLING_THRESHOLDS};
use armctl_sim::trajectory::Trajectory;
use plotters::style::RGBColor;
use serde_json::{json, Value};
use std::fmt::Write as _;

/// Frames of the animation: times and, per frame, the stick-figure points (world frame).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frames {
    /// Frame times (s).
    pub t: Vec<f64>,
    /// Points per frame (same count every frame).
    pub points: Vec<Vec<[f64; 3]>>,
    /// Parent of each point (`None`: the base).
    pub parents: Vec<Option<usize>>,
}

/// One simulated run as the report shows it.
#[derive(Debug, Clone, Copy)]
pub struct RunView<'a> {
    /// Legend label (the controller, for `compare`).
    pub label: &'a str,
    /// The recorded samples.
    pub trajectory: &'a Trajectory,
    /// Its metrics.
    pub metrics: &'a Metrics,
    /// What was run.
    pub info: &'a RunInfo,
    /// The animation frames.
    pub frames: &'a Frames,
    /// The run's health warnings (metrics.json's `health`): shown at the top of the report.
    pub health: &'a [String],
}

/// The certificate's headline, for `certify --simulate`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CertificateView {
    /// `CERTIFIED`, `NOT CERTIFIED`, ...
    pub status: String,
    /// Ultimate bound on |e| (rad), when finite.
    pub r1: Option<f64>,
    /// Ultimate bound on |e'| (rad/s), when finite.
    pub r2: Option<f64>,
    /// Further lines `(name, value)`.
    pub lines: Vec<(String, String)>,
}

/// What kind of report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One run.
    Run,
    /// Several controllers on one scenario.
    Compare,
    /// A certificate with its simulation.
    Certify,
}

/// Largest number of points kept per plotted series (more are thinned by stride, keeping the last).
pub const MAX_POINTS: usize = 800;
/// Largest number of animation frames.
pub const MAX_FRAMES: usize = 400;

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Evenly spaced sample indices: at most `max` of `0..n`, always including the last.
pub fn frame_indices(n: usize, max: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    if n <= max {
        return (0..n).collect();
    }
    let mut v: Vec<usize> = (0..max).map(|k| k * (n - 1) / (max - 1)).collect();
    v.dedup();
    v
}

/// A number with 6 significant digits for embedded data (`null` when not finite).
fn jnum(x: f64) -> Value {
    if x.is_finite() {
        let s = format!("{x:.5e}");
        Value::from(s.parse::<f64>().unwrap_or(x))
    } else {
        Value::Null
    }
}

fn fmt_num(v: f64) -> String {
    armctl_sim::format::sig_trimmed(v, 4)
}

/// Height of a legend row in the report's charts (px).
const LEGEND_ROW: f64 = 15.0;

/// A marker of the report's charts at `(x, y)` (px).
fn marker_svg(m: Marker, x: f64, y: f64, color: &str) -> String {
    let r = 3.5;
    match m {
        Marker::Circle => format!(r#"<circle cx="{x:.1}" cy="{y:.1}" r="{r}" fill="{color}"/>"#),
        Marker::Square => format!(
            r#"<rect x="{:.1}" y="{:.1}" width="{}" height="{}" fill="{color}"/>"#,
            x - r,
            y - r,
            2.0 * r,
            2.0 * r
        ),
        Marker::Triangle => format!(
            r#"<polygon points="{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}" fill="{color}"/>"#,
            x,
            y - 1.2 * r,
            x + 1.1 * r,
            y + 0.8 * r,
            x - 1.1 * r,
            y + 0.8 * r
        ),
        Marker::Diamond => format!(
            r#"<polygon points="{:.1},{:.1} {:.1},{:.1} {:.1},{:.1} {:.1},{:.1}" fill="{color}"/>"#,
            x,
            y - 1.3 * r,
            x + 1.3 * r,
            y,
            x,
            y + 1.3 * r,
            x - 1.3 * r,
            y
        ),
    }
}

/// The plotting area of an inline SVG chart: its left and top offsets and size in px, the data range it shows
/// (in axis space: log10 of a log axis) and its log axes.
struct Area {
    l: f64,
    t: f64,
    pw: f64,
    ph: f64,
    x: (f64, f64),
    y: (f64, f64),
    log_x: bool,
    log_y: bool,
}

impl Area {
    /// The px abscissa of the axis-space value `x`.
    fn px(&self, x: f64) -> f64 {
        self.l + (x - self.x.0) / (self.x.1 - self.x.0) * self.pw
    }

    /// The px ordinate of the axis-space value `y`.
    fn py(&self, y: f64) -> f64 {
        self.t + self.ph - (y - self.y.0) / (self.y.1 - self.y.0) * self.ph
    }
}

/// One series' hover data: label, colour, abscissae and ordinates.
type HoverSeries = (String, String, Vec<Value>, Vec<Value>);

/// An inline SVG chart with hover data: `(svg markup, hover JSON)`.
fn svg_chart(id: &str, c: &Chart, size: (u32, u32)) -> (String, Value) {
    let (w, h) = (f64::from(size.0.min(900)), f64::from(size.1.min(640)));
    let (w, h) = if c.equal_aspect {
        (460.0, 460.0)
    } else {
        (w.min(760.0), h.min(320.0))
    };
    let (l, r, t, b) = (70.0, 14.0, 30.0, 44.0);
    let (pw, ph) = (w - l - r, h - t - b);
    let (lx, ly) = (c.log_x, c.log_y);
    let f = c.frame((pw, ph), LEGEND_ROW, 6.2);
    let ((x0, x1), (y0, y1)) = (f.x, f.y);
    let area = Area {
        l,
        t,
        pw,
        ph,
        x: f.x,
        y: f.y,
        log_x: lx,
        log_y: ly,
    };
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="chart" id="{id}" viewBox="0 0 {w} {h}" width="{w}" height="{h}" data-l="{l}" data-t="{t}" data-pw="{pw}" data-ph="{ph}" data-x0="{x0}" data-x1="{x1}" data-y0="{y0}" data-y1="{y1}" data-log="{ly}" data-logx="{lx}" data-xy="{}" role="img" aria-label="{}">"#,
        c.equal_aspect,
        esc(&c.title)
    );
    let _ = write!(
        s,
        r##"<rect x="{l}" y="{t}" width="{pw}" height="{ph}" fill="#fff" stroke="#bbb"/>"##
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="18" class="ct">{}</text>"#,
        w / 2.0,
        esc(&c.title)
    );
    push_axes(&mut s, c, &area, h);
    let _ = write!(
        s,
        r#"<clipPath id="{id}-clip"><rect x="{l}" y="{t}" width="{pw}" height="{ph}"/></clipPath><g clip-path="url(#{id}-clip)">"#
    );
    let hover = push_series(&mut s, c, &area);
    s.push_str("</g>");
    push_legend(&mut s, c, &area, &f);
    let _ = write!(
        s,
        r##"<line class="cursor" x1="0" y1="{t}" x2="0" y2="{:.1}" stroke="#333" stroke-width="0.8" visibility="hidden"/></svg>"##,
        t + ph
    );
    // Series that share their abscissae (time charts) store them once.
    let shared = hover.windows(2).all(|w| w[0].2 == w[1].2);
    let series: Vec<Value> = hover
        .iter()
        .enumerate()
        .map(|(k, (label, color, hx, hy))| {
            if shared && k > 0 {
                json!({"label": label, "color": color, "y": hy})
            } else {
                json!({"label": label, "color": color, "x": hx, "y": hy})
            }
        })
        .collect();
    (
        s,
        json!({"id": id, "title": c.title, "xlabel": c.x_label, "series": series}),
    )
}

/// The grid lines, tick labels and axis labels of a chart `h` px high.
fn push_axes(s: &mut String, c: &Chart, a: &Area, h: f64) {
    let Area { l, t, pw, ph, .. } = *a;
    let ((x0, x1), (y0, y1), lx, ly) = (a.x, a.y, a.log_x, a.log_y);
    for xt in ticks(x0, x1, lx) {
        let x = a.px(xt);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{t}" x2="{x:.1}" y2="{:.1}" stroke="#eee"/><text x="{x:.1}" y="{:.1}" class="tx">{}</text>"##,
            t + ph,
            t + ph + 14.0,
            tick_text(xt, lx, x1 - x0)
        );
    }
    for yt in ticks(y0, y1, ly) {
        let y = a.py(yt);
        let _ = write!(
            s,
            r##"<line x1="{l}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" class="ty">{}</text>"##,
            l + pw,
            l - 5.0,
            y + 4.0,
            tick_text(yt, ly, y1 - y0)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" class="xl">{}</text><text transform="translate(14 {:.1}) rotate(-90)" class="yl">{}</text>"#,
        l + pw / 2.0,
        h - 6.0,
        esc(&c.x_label),
        t + ph / 2.0,
        esc(&c.y_label)
    );
}

/// The guide lines and every series (polyline and markers) inside the clipped plotting area; returns each series'
/// hover data (at most `MAX_POINTS` points).
fn push_series(s: &mut String, c: &Chart, a: &Area) -> Vec<HoverSeries> {
    let Area { l, t, pw, ph, .. } = *a;
    let (lx, ly) = (a.log_x, a.log_y);
    for y in c.guides.iter().filter_map(|g| plotted(g.0, ly)) {
        let y = a.py(y);
        let _ = write!(
            s,
            r##"<line x1="{l}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#6e6e6e" stroke-width="1.2" stroke-dasharray="3 4"/>"##,
            l + pw
        );
    }
    for x in c.vguides.iter().filter_map(|g| plotted(g.0, lx)) {
        let x = a.px(x);
        let _ = write!(
            s,
            r##"<line x1="{x:.1}" y1="{t}" x2="{x:.1}" y2="{:.1}" stroke="#6e6e6e" stroke-width="1.2" stroke-dasharray="10 4"/>"##,
            t + ph
        );
    }
    let mut hover = Vec::new();
    for se in &c.series {
        let idx = frame_indices(se.x.len().min(se.y.len()), MAX_POINTS);
        let mut pts = String::new();
        let (mut hx, mut hy) = (Vec::new(), Vec::new());
        for &i in &idx {
            let (x, y) = (se.x[i], se.y[i]);
            hx.push(jnum(x));
            hy.push(jnum(y));
            if let (Some(u), Some(v)) = (plotted(x, lx), plotted(y, ly)) {
                let _ = write!(pts, "{:.1},{:.1} ", a.px(u), a.py(v));
            }
        }
        let color = series_hex(se.color);
        let dash = se.dash.pattern().map_or(String::new(), |(d, g)| {
            format!(r#" stroke-dasharray="{d} {g}""#)
        });
        let _ = write!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{color}" stroke-width="1.6"{dash}/>"#,
            pts.trim_end()
        );
        if let Some(m) = se.marker {
            for i in se.marker_indices() {
                if let (Some(u), Some(v)) = (plotted(se.x[i], lx), plotted(se.y[i], ly)) {
                    s.push_str(&marker_svg(m, a.px(u), a.py(v), &color));
                }
            }
        }
        hover.push((se.label.clone(), color, hx, hy));
    }
    hover
}

/// The legend box and its entries (series, then labelled guides), in the corner the frame chose.
fn push_legend(s: &mut String, c: &Chart, a: &Area, f: &crate::plots::Frame) {
    let Area { l, t, pw, ph, .. } = *a;
    // Legend, in the corner the frame chose (no data under it).
    let (bl, _, _, bt) = f.legend_box((pw, ph));
    let (lx0, mut ly) = (l + bl * pw, t + (1.0 - bt) * ph);
    if !c.legend_labels().is_empty() {
        let _ = write!(
            s,
            r##"<rect class="legend" x="{lx0:.1}" y="{ly:.1}" width="{:.1}" height="{:.1}" fill="#fff" fill-opacity="0.85" stroke="#bbb"/>"##,
            f.legend.0 * pw,
            f.legend.1 * ph
        );
    }
    ly += 5.0 + LEGEND_ROW / 2.0;
    let entry = |s: &mut String,
                 ly: f64,
                 stroke: &str,
                 dash: Dash,
                 marker: Option<Marker>,
                 label: &str| {
        let dash = dash.pattern().map_or(String::new(), |(d, g)| {
            format!(r#" stroke-dasharray="{d} {g}""#)
        });
        let _ = write!(
            s,
            r#"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{stroke}" stroke-width="3"{dash}/>"#,
            lx0 + 8.0,
            lx0 + 32.0,
        );
        if let Some(m) = marker {
            s.push_str(&marker_svg(m, lx0 + 20.0, ly, stroke));
        }
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" class="lg">{}</text>"#,
            lx0 + 38.0,
            ly + 4.0,
            esc(label)
        );
    };
    for se in &c.series {
        if !se.label.is_empty() {
            entry(s, ly, &series_hex(se.color), se.dash, se.marker, &se.label);
            ly += LEGEND_ROW;
        }
    }
    for (label, dash) in c
        .guides
        .iter()
        .map(|g| (&g.1, Dash::Dotted))
        .chain(c.vguides.iter().map(|g| (&g.1, Dash::LongDash)))
    {
        if !label.is_empty() {
            entry(s, ly, "#6e6e6e", dash, None, label);
            ly += LEGEND_ROW;
        }
    }
}

/// The order figures appear in.
fn figure_rank(stem: &str) -> usize {
    const ORDER: [&str; 9] = [
        "tracking_errors",
        "error_norm",
        "compare_error_norm",
        "path",
        "compare_path",
        "torques",
        "compare_torques",
        "speed_errors",
        "lyapunov",
    ];
    ORDER.iter().position(|o| *o == stem).unwrap_or(ORDER.len())
}

fn kv_table(rows: &[(String, String)]) -> String {
    let mut s = String::from("<table class=\"kv\">");
    for (k, v) in rows {
        let _ = write!(s, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
    }
    s.push_str("</table>");
    s
}

fn list(v: &[f64]) -> String {
    v.iter().map(|x| fmt_num(*x)).collect::<Vec<_>>().join(", ")
}

fn matrix(m: &[Vec<f64>]) -> String {
    let diag = m
        .iter()
        .enumerate()
        .all(|(i, r)| r.iter().enumerate().all(|(j, x)| i == j || *x == 0.0));
    if diag {
        format!(
            "diag({})",
            list(&m.iter().enumerate().map(|(i, r)| r[i]).collect::<Vec<_>>())
        )
    } else {
        m.iter().map(|r| list(r)).collect::<Vec<_>>().join("; ")
    }
}

fn settling(m: &Metrics, h: f64) -> String {
    let key = threshold_key(h);
    match (m.settling_time_s.get(&key), m.last_crossing_s.get(&key)) {
        (Some(Some(t)), _) => format!("{} s", fmt_num(*t)),
        (_, Some(Some(last))) => format!(
            "never (last crossing {} s, held less than {} s)",
            fmt_num(*last),
            fmt_num(m.settling_hold_s)
        ),
        _ => "never".into(),
    }
}

fn headline(m: &Metrics) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    for h in SETTLING_THRESHOLDS {
        rows.push((
            format!("settling, max_j |e_j| < {} rad", threshold_key(h)),
            settling(m, h),
        ));
    }
    let st = &m.steady;
    rows.push((
        format!(
            "steady band ({} to {} s): rms |e|, max |e|",
            fmt_num(st.window_s[0]),
            fmt_num(st.window_s[1])
        ),
        format!(
            "{} rad, {} rad",
            fmt_num(st.rms_error_norm_rad),
            fmt_num(st.max_error_norm_rad)
        ),
    ));
    rows.push(("steady max |e_j| (rad)".into(), list(&st.max_abs_error_rad)));
    rows.push((
        "steady max |e'| (rad/s)".into(),
        fmt_num(st.max_velocity_error_norm_rad_s),
    ));
    rows.push((
        "steady max tip error (m)".into(),
        fmt_num(st.max_cartesian_error_m),
    ));
    rows.push(("max |tau_j| (N m)".into(), list(&m.max_abs_torque_nm)));
    if m.time_saturated_s.iter().any(|x| *x > 0.0) {
        rows.push(("time saturated (s)".into(), list(&m.time_saturated_s)));
    }
    rows.push(("final V".into(), fmt_num(m.final_lyapunov)));
    rows
}

fn scenario_rows(i: &RunInfo) -> Vec<(String, String)> {
    let mut rows = vec![
        ("scenario".to_string(), i.scenario.clone()),
        ("robot".into(), i.robot.clone()),
        ("reference".into(), i.reference.clone()),
        ("controller".into(), format!("{}: {}", i.controller, i.law)),
        ("Kp".into(), matrix(&i.kp)),
        ("Kd".into(), matrix(&i.kd)),
        ("integrator".into(), i.integrator.clone()),
        ("control".into(), i.control.clone()),
        ("horizon".into(), format!("{} s", fmt_num(i.t_end))),
        (
            "q(0), q'(0)".into(),
            format!("[{}], [{}]", list(&i.q0), list(&i.v0)),
        ),
    ];
    if i.effects.is_empty() {
        rows.push(("effects".into(), "none (ideal loop)".into()));
    } else {
        for (k, e) in i.effects.iter().enumerate() {
            rows.push((if k == 0 { "effects" } else { "" }.into(), e.clone()));
        }
    }
    rows
}

fn page(title: &str, body: &str, data: &Value) -> String {
    let data = data.to_string().replace("</", "<\\/");
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{}</title><style>{STYLE}</style></head><body>{body}\
         <div id=\"tip\" class=\"tooltip\"></div>\
         <script id=\"data\" type=\"application/json\">{data}</script><script>{SCRIPT}</script></body></html>\n",
        esc(title)
    )
}

/// The report of one or several runs of a scenario (`run`, `compare`, `certify --simulate`); `planar` draws the
/// arm in its y-z plane, else as a 3-D stick figure with a view-plane selector.
pub fn run_report(
    kind: Kind,
    runs: &[RunView],
    planar: bool,
    cert: Option<&CertificateView>,
) -> String {
    let Some(first) = runs.first() else {
        return page("armctl report", "<p>No run.</p>", &json!({}));
    };
    let title = match kind {
        Kind::Run => format!("armctl run: {}", first.info.scenario),
        Kind::Compare => format!("armctl compare: {}", first.info.scenario),
        Kind::Certify => format!("armctl certify: {}", first.info.scenario),
    };
    let mut body = format!(
        "<header><h1>{}</h1><p class=\"desc\">{}</p></header>",
        esc(&title),
        esc(&first.info.reference)
    );
    push_warnings(&mut body, kind, runs);
    push_summary(&mut body, kind, runs, cert);
    push_animation(&mut body, planar);
    let mut charts = report_charts(kind, runs, planar, cert);
    charts.sort_by_key(|(s, _, _)| figure_rank(s));
    body.push_str("<section><h2>Figures</h2><p class=\"note\">Hover a figure to read its values.</p><div class=\"figs\">");
    let mut hover = Vec::new();
    for (k, (stem, chart, size)) in charts.iter().enumerate() {
        let (svg, h) = svg_chart(&format!("fig{k}"), chart, *size);
        let _ = write!(body, "<figure data-stem=\"{}\">{svg}</figure>", esc(stem));
        hover.push(h);
    }
    body.push_str("</div></section>");
    body.push_str(&footer());
    let data = json!({
        "kind": format!("{kind:?}").to_lowercase(),
        "planar": planar,
        "figures": charts.len(),
        "charts": hover,
        "anim": animation_data(runs, planar),
    });
    page(&title, &body, &data)
}

/// The health warnings of the runs (each prefixed by its run's label in a comparison), if any.
fn push_warnings(body: &mut String, kind: Kind, runs: &[RunView]) {
    let warnings: Vec<String> = runs
        .iter()
        .flat_map(|r| {
            r.health.iter().map(move |w| {
                if kind == Kind::Compare {
                    format!("{}: {w}", r.label)
                } else {
                    w.clone()
                }
            })
        })
        .collect();
    if !warnings.is_empty() {
        body.push_str("<section class=\"warn\"><h2>Warnings</h2><ul>");
        for w in &warnings {
            let _ = write!(body, "<li>{}</li>", esc(w));
        }
        body.push_str("</ul></section>");
    }
}

/// The top section: the scenario, the certificate (if any), and the ranking of a comparison or the headline
/// numbers of one run.
fn push_summary(body: &mut String, kind: Kind, runs: &[RunView], cert: Option<&CertificateView>) {
    let first = &runs[0];
    body.push_str("<section class=\"top\"><div><h2>Scenario</h2>");
    body.push_str(&kv_table(&scenario_rows(first.info)));
    body.push_str("</div><div>");
    if let Some(c) = cert {
        let mut rows = vec![("status".to_string(), c.status.clone())];
        if let Some(r1) = c.r1 {
            rows.push((
                "r1* (ultimate bound on |e|)".into(),
                format!("{} rad", fmt_num(r1)),
            ));
        }
        if let Some(r2) = c.r2 {
            rows.push((
                "r2* (ultimate bound on |e'|)".into(),
                format!("{} rad/s", fmt_num(r2)),
            ));
        }
        rows.extend(c.lines.iter().cloned());
        let class = if c.status.starts_with("CERTIFIED") {
            "ok"
        } else if c.status.starts_with("CONTRADICTED") {
            "contradicted"
        } else {
            "bad"
        };
        let _ = write!(
            body,
            "<h2>Certificate <span class=\"badge {class}\">{}</span></h2>",
            esc(&c.status)
        );
        body.push_str(&kv_table(&rows));
    }
    if kind == Kind::Compare {
        let order = rank_by_steady_rms(runs.iter().map(|r| r.metrics));
        body.push_str("<h2>Ranking (steady rms |e|)</h2><table class=\"rank\"><tr><th>#</th><th>controller</th><th>steady rms |e| (rad)</th><th>steady max |e| (rad)</th><th>settling &lt; 0.05 rad</th><th>max |tau_j| (N m)</th></tr>");
        for (k, &i) in order.iter().enumerate() {
            let m = runs[i].metrics;
            let _ = write!(
                body,
                "<tr><td>{}</td><td><span class=\"sw\" style=\"background:{}\"></span>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                k + 1,
                series_hex(i),
                esc(runs[i].label),
                fmt_num(m.steady.rms_error_norm_rad),
                fmt_num(m.steady.max_error_norm_rad),
                settling(m, 0.05),
                list(&m.max_abs_torque_nm)
            );
        }
        body.push_str("</table>");
    } else {
        body.push_str("<h2>Headline numbers</h2>");
        body.push_str(&kv_table(&headline(first.metrics)));
    }
    body.push_str("</div></section>");
}

/// The animation's stage and controls (a view-plane selector for a spatial arm).
fn push_animation(body: &mut String, planar: bool) {
    body.push_str(
        "<section><h2>The arm in motion</h2><div class=\"anim\"><svg id=\"arm\" viewBox=\"0 0 560 460\" width=\"560\" height=\"460\"></svg>\
         <div class=\"controls\"><button id=\"play\" type=\"button\">Play</button>\
         <label>speed <select id=\"speed\"><option value=\"0.1\">0.1x</option><option value=\"0.25\">0.25x</option>\
         <option value=\"0.5\">0.5x</option><option value=\"1\" selected>1x</option><option value=\"2\">2x</option></select></label>\
         <input id=\"slider\" type=\"range\" min=\"0\" max=\"0\" value=\"0\" step=\"1\"><span id=\"time\">t = 0 s</span>",
    );
    if !planar {
        body.push_str(
            "<label>view <select id=\"view\"><option value=\"iso\" selected>isometric</option>\
             <option value=\"xz\">front (x-z)</option><option value=\"yz\">side (y-z)</option>\
             <option value=\"xy\">top (x-y)</option></select></label>",
        );
    }
    body.push_str("</div><p class=\"note\">Drawn to scale");
    body.push_str(if planar {
        " in the arm's y-z plane"
    } else {
        ", the joints' origins projected on the chosen plane"
    });
    body.push_str(": dashed the desired tip path, solid the traced tip path.</p></div></section>");
}

/// The report's figures: the comparison overlays (with one per-joint error overlay per joint) or one run's charts,
/// the certified r1* drawn on the error norm.
fn report_charts(
    kind: Kind,
    runs: &[RunView],
    planar: bool,
    cert: Option<&CertificateView>,
) -> Vec<(String, Chart, (u32, u32))> {
    let first = &runs[0];
    if kind == Kind::Compare {
        let pairs: Vec<(String, &Trajectory)> = runs
            .iter()
            .map(|r| (r.label.to_string(), r.trajectory))
            .collect();
        let mut c = compare_charts(&pairs, planar);
        // Per-joint error overlays.
        for j in 0..first.trajectory.n {
            let mut ch = Chart::new(
                &format!("Joint {} tracking error", j + 1),
                "time (s)",
                &format!("e{} (rad)", j + 1),
            );
            for (k, r) in runs.iter().enumerate() {
                let tr = r.trajectory;
                ch = ch
                    .line(
                        r.label,
                        tr.t.clone(),
                        (0..tr.len()).map(|i| tr.error(i, j)).collect(),
                        k,
                        false,
                    )
                    .styled(Dash::cycle(k), Some(Marker::cycle(k)));
            }
            c.push((format!("compare_e{}", j + 1), ch, crate::plots::TIME_CHART));
        }
        c
    } else {
        let mut c = run_charts(
            first.trajectory,
            planar,
            Some(first.metrics.steady.window_s[0]),
        );
        if let (Some(cert), Some((_, norm, _))) =
            (cert, c.iter_mut().find(|(s, _, _)| s == "error_norm"))
        {
            if let Some(r1) = cert.r1 {
                norm.guides
                    .push((r1, format!("certified r1* = {} rad", fmt_num(r1))));
            }
        }
        c
    }
}

/// The animation's data: frame times, the tree's parents, each run's joint points (colours by run index) and the
/// desired tip path, thinned to at most 800 frames.
fn animation_data(runs: &[RunView], planar: bool) -> Value {
    let first = &runs[0];
    let colors: Vec<String> = (0..runs.len()).map(series_hex).collect();
    let anim_runs: Vec<Value> = runs
        .iter()
        .map(|r| {
            let pts: Vec<Vec<Value>> = r
                .frames
                .points
                .iter()
                .map(|f| f.iter().flat_map(|p| p.iter().map(|x| jnum(*x))).collect())
                .collect();
            json!({"label": r.label, "points": pts})
        })
        .collect();
    let tr = first.trajectory;
    let idx = frame_indices(tr.len(), 800);
    let desired: Vec<Value> = idx
        .iter()
        .flat_map(|&i| tr.tip_ref[i].iter().map(|x| jnum(*x)).collect::<Vec<_>>())
        .collect();
    let parents: Vec<Value> = first
        .frames
        .parents
        .iter()
        .map(|p| p.map_or(Value::Null, Value::from))
        .collect();
    json!({
        "planar": planar,
        "t": first.frames.t.iter().map(|x| jnum(*x)).collect::<Vec<_>>(),
        "parents": parents,
        "runs": anim_runs,
        "colors": colors,
        "desired": desired,
    })
}

fn footer() -> String {
    format!(
        "<footer>Written by armctl {} (self-contained: no network access needed).</footer>",
        env!("CARGO_PKG_VERSION")
    )
}

/// One run of a sweep worth reproducing.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRunRow {
    /// Run id.
    pub id: u64,
    /// `ok`, `diverged`, `error`.
    pub status: String,
    /// The shown metric (steady max |e|), when ok.
    pub value: Option<f64>,
    /// Axis values, `key = value`.
    pub params: String,
    /// Reason when not ok.
    pub reason: String,
}

/// A heatmap with the run ids of each cell.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepHeatmap {
    /// The map.
    pub map: Heatmap,
    /// Run ids per cell, `[x][y]`.
    pub runs: Vec<Vec<Vec<u64>>>,
}

/// An empirical CDF to show.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepEcdf {
    /// Title.
    pub title: String,
    /// x label.
    pub label: String,
    /// The values.
    pub values: Vec<f64>,
    /// Log10 of the values on the x axis.
    pub log: bool,
}

/// Everything a sweep report shows.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepView {
    /// Sweep name.
    pub name: String,
    /// Summary rows.
    pub summary: Vec<(String, String)>,
    /// The command that re-runs run `{ID}` alone.
    pub rerun_template: String,
    /// Heatmaps.
    pub heatmaps: Vec<SweepHeatmap>,
    /// ECDFs.
    pub ecdfs: Vec<SweepEcdf>,
    /// The worst runs.
    pub worst: Vec<SweepRunRow>,
    /// Failed runs.
    pub failed: Vec<SweepRunRow>,
    /// Runs in the sweep.
    pub total: u64,
}

/// The cell grid of a sweep heatmap: left and top offsets, cell width and height, plotting width and height (px).
#[derive(Clone, Copy)]
struct Grid {
    l: f64,
    t: f64,
    cw: f64,
    chh: f64,
    pw: f64,
    ph: f64,
}

/// `#rrggbb` of a colour.
fn rgb_hex(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn heatmap_svg(id: &str, hm: &SweepHeatmap, rerun: &str) -> String {
    let h = &hm.map;
    let nx = h.x_values.len().max(1);
    let ny = h.y_values.len().max(1);
    let (l, t, cw, chh) = (
        80.0,
        34.0,
        (520.0 / nx as f64).min(60.0),
        (380.0 / ny as f64).min(44.0),
    );
    let (pw, ph) = (cw * nx as f64, chh * ny as f64);
    let g = Grid {
        l,
        t,
        cw,
        chh,
        pw,
        ph,
    };
    let (w, hh) = (l + pw + 110.0, t + ph + 60.0);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg class="chart heat" id="{id}" viewBox="0 0 {w} {hh}" width="{w}" height="{hh}" role="img" aria-label="{}"><text x="{}" y="18" class="ct">{}</text>"#,
        esc(&h.title),
        w / 2.0,
        esc(&h.title)
    );
    let rgb = rgb_hex;
    let _ = write!(
        s,
        r#"<defs><pattern id="{id}-hatch" width="6" height="6" patternUnits="userSpaceOnUse" patternTransform="rotate(45)"><rect width="6" height="6" fill="{}"/><line x1="0" y1="0" x2="0" y2="6" stroke="{}" stroke-width="1.5"/></pattern></defs>"#,
        rgb(FAILED_GREY),
        rgb(HATCH_GREY)
    );
    for (i, col) in h.values.iter().enumerate() {
        for (j, v) in col.iter().enumerate() {
            push_heat_cell(&mut s, id, hm, (i, j), *v, g, rerun);
        }
    }
    for (i, xv) in h.x_values.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" class="tx">{}</text>"#,
            l + (i as f64 + 0.5) * cw,
            t + ph + 14.0,
            esc(xv)
        );
    }
    for (j, yv) in h.y_values.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" class="ty">{}</text>"#,
            l - 5.0,
            t + ph - (j as f64 + 0.5) * chh + 4.0,
            esc(yv)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.1}" y="{:.1}" class="xl">{}</text><text transform="translate(14 {:.1}) rotate(-90)" class="yl">{}</text>"#,
        l + pw / 2.0,
        t + ph + 36.0,
        esc(&h.x_label),
        t + ph / 2.0,
        esc(&h.y_label)
    );
    if let Some((i, j)) = h.highlight {
        let _ = write!(
            s,
            r##"<rect class="worst" x="{:.1}" y="{:.1}" width="{cw:.1}" height="{chh:.1}" fill="none" stroke="#dc1414" stroke-width="3" pointer-events="none"/>"##,
            l + i as f64 * cw,
            t + ph - (j + 1) as f64 * chh
        );
    }
    push_heat_scale(&mut s, h, g);
    s.push_str("</svg>");
    s
}

/// One cell `(i, j)` of a heatmap with value `v`: its fill (colour, never, hatched failure) and its tooltip (the
/// axis values, the value, the run ids and the re-run command of its first run).
fn push_heat_cell(
    s: &mut String,
    id: &str,
    hm: &SweepHeatmap,
    (i, j): (usize, usize),
    v: Cell,
    g: Grid,
    rerun: &str,
) {
    let h = &hm.map;
    let Grid {
        l, t, cw, chh, ph, ..
    } = g;
    let v = &v;
    let x = l + i as f64 * cw;
    let y = t + ph - (j + 1) as f64 * chh;
    let rgb = rgb_hex;
    let fill = match (h.level(*v), v) {
        (Some(lv), _) => rgb(colormap(lv)),
        (None, Cell::Never) => rgb(NEVER_GREY),
        (None, Cell::Failed) => format!("url(#{id}-hatch)"),
        (None, _) => "#fff".into(),
    };
    let ids = hm
        .runs
        .get(i)
        .and_then(|c| c.get(j))
        .cloned()
        .unwrap_or_default();
    let id_text = if ids.len() <= 6 {
        ids.iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    } else {
        format!("{} to {} ({} runs)", ids[0], ids[ids.len() - 1], ids.len())
    };
    let val = match v {
        Cell::Value(x) => fmt_num(*x),
        Cell::Never => "never (a run never got there)".into(),
        Cell::Failed => "a run diverged or failed".into(),
        Cell::Empty => "no run".into(),
    };
    let first = ids.first().copied().unwrap_or(0);
    let _ = write!(
        s,
        r##"<rect class="cell" x="{x:.1}" y="{y:.1}" width="{cw:.1}" height="{chh:.1}" fill="{fill}" stroke="#fff" data-run="{first}"><title>{} = {}, {} = {}: {} = {val}; runs {id_text}; re-run: {}</title></rect>"##,
        esc(&h.x_label),
        esc(&h.x_values[i]),
        esc(&h.y_label),
        esc(h.y_values.get(j).map_or("", |s| s.as_str())),
        esc(&h.value_label),
        esc(&rerun.replace("{ID}", &first.to_string()))
    );
}

/// The colour bar with its range, the `never` box and the key line under a heatmap.
fn push_heat_scale(s: &mut String, h: &crate::sweep_plots::Heatmap, g: Grid) {
    let Grid { l, t, pw, ph, .. } = g;
    let rgb = rgb_hex;
    // Colour bar.
    let bx = l + pw + 20.0;
    for k in 0..32 {
        let c = colormap((k as f64 + 0.5) / 32.0);
        let _ = write!(
            s,
            r##"<rect x="{bx:.1}" y="{:.1}" width="16" height="{:.2}" fill="#{:02x}{:02x}{:02x}"/>"##,
            t + ph - (k + 1) as f64 * ph / 32.0,
            ph / 32.0 + 0.5,
            c.0,
            c.1,
            c.2
        );
    }
    let finite: Vec<f64> = h
        .values
        .iter()
        .flatten()
        .filter_map(|c| c.value())
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{:.1}" class="lg">{}</text><text x="{:.1}" y="{:.1}" class="lg">{}</text>"#,
            bx + 20.0,
            t + 8.0,
            fmt_num(hi),
            bx + 20.0,
            t + ph,
            fmt_num(lo)
        );
    }
    let has = |c: Cell| h.values.iter().flatten().any(|x| *x == c);
    if has(Cell::Never) {
        let _ = write!(
            s,
            r#"<rect x="{bx:.1}" y="{:.1}" width="16" height="12" fill="{}"/><text x="{:.1}" y="{:.1}" class="lg">never</text>"#,
            t + ph + 8.0,
            rgb(NEVER_GREY),
            bx + 20.0,
            t + ph + 18.0
        );
    }
    let mut key = Vec::new();
    if has(Cell::Failed) {
        key.push("hatched: a run of the cell diverged or failed");
    }
    if has(Cell::Never) {
        key.push("light grey (never): a run never got below the threshold");
    }
    if h.highlight.is_some() {
        key.push("red outline: the worst run");
    }
    if h.log {
        key.push("colour on a log scale");
    }
    let _ = write!(
        s,
        r#"<text x="{l}" y="{:.1}" class="lg">{}</text>"#,
        t + ph + 50.0,
        key.join("; ")
    );
}

fn run_rows(rows: &[SweepRunRow], rerun: &str, with_value: bool) -> String {
    let mut s = String::from("<table class=\"rank\"><tr><th>run</th><th>status</th>");
    s.push_str(if with_value {
        "<th>steady max |e| (rad)</th>"
    } else {
        "<th>reason</th>"
    });
    s.push_str("<th>parameters</th><th>re-run alone</th></tr>");
    for r in rows {
        let _ = write!(
            s,
            "<tr id=\"run-{}\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>{}</code></td></tr>",
            r.id,
            r.id,
            esc(&r.status),
            if with_value {
                r.value.map_or(String::new(), fmt_num)
            } else {
                esc(&r.reason)
            },
            esc(&r.params),
            esc(&rerun.replace("{ID}", &r.id.to_string()))
        );
    }
    s.push_str("</table>");
    s
}

/// The report of a sweep.
pub fn sweep_report(v: &SweepView) -> String {
    let title = format!("armctl sweep: {}", v.name);
    let mut body = format!("<header><h1>{}</h1></header>", esc(&title));
    body.push_str("<section class=\"top\"><div><h2>Summary</h2>");
    body.push_str(&kv_table(&v.summary));
    let _ = write!(
        body,
        "</div><div><h2>Reproduce any run</h2><p>Every run has a stable id (0 to {}) and its own seed. \
         <label>run id <input id=\"runid\" type=\"number\" min=\"0\" max=\"{}\" value=\"{}\"></label></p>\
         <p><code id=\"rerun\" data-template=\"{}\">{}</code></p></div></section>",
        v.total.saturating_sub(1),
        v.total.saturating_sub(1),
        v.worst.first().map_or(0, |r| r.id),
        esc(&v.rerun_template),
        esc(&v.rerun_template.replace(
            "{ID}",
            &v.worst.first().map_or(0, |r| r.id).to_string()
        ))
    );
    let mut hover = Vec::new();
    let mut nfig = 0;
    body.push_str("<section><h2>Figures</h2><p class=\"note\">Hover a heatmap cell for its runs and the command that re-runs one; hover a curve to read it.</p><div class=\"figs\">");
    for (k, hm) in v.heatmaps.iter().enumerate() {
        let _ = write!(
            body,
            "<figure data-stem=\"heatmap{k}\">{}</figure>",
            heatmap_svg(&format!("heat{k}"), hm, &v.rerun_template)
        );
        nfig += 1;
    }
    for (k, e) in v.ecdfs.iter().enumerate() {
        let chart = ecdf_chart(&e.title, &e.label, &e.values, e.log, 2000);
        let (svg, h) = svg_chart(&format!("ecdf{k}"), &chart, crate::plots::TIME_CHART);
        let _ = write!(body, "<figure data-stem=\"ecdf{k}\">{svg}</figure>");
        hover.push(h);
        nfig += 1;
    }
    body.push_str("</div></section>");
    if !v.worst.is_empty() {
        body.push_str("<section><h2>Worst runs (steady max |e|)</h2>");
        body.push_str(&run_rows(&v.worst, &v.rerun_template, true));
        body.push_str("</section>");
    }
    if !v.failed.is_empty() {
        body.push_str("<section><h2>Failed runs</h2>");
        body.push_str(&run_rows(&v.failed, &v.rerun_template, false));
        body.push_str("</section>");
    }
    body.push_str(&footer());
    let data = json!({"kind": "sweep", "figures": nfig, "charts": hover});
    page(&title, &body, &data)
}

const STYLE: &str = include_str!("../assets/report.css");

const SCRIPT: &str = include_str!("../assets/report.js");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 5.0, false), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let t = ticks(-0.013, 0.021, false);
        assert!(t.len() >= 3 && t.len() <= 7, "{t:?}");
        assert_eq!(ticks(-6.2, -1.1, true), vec![-6.0, -5.0, -4.0, -3.0, -2.0]);
    }

    #[test]
    fn frame_indices_keep_the_ends() {
        assert_eq!(frame_indices(5, 10), vec![0, 1, 2, 3, 4]);
        let v = frame_indices(5001, 400);
        assert_eq!(v.len(), 400);
        assert_eq!((v[0], v[399]), (0, 5000));
        assert!(frame_indices(0, 3).is_empty());
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
    }
}
