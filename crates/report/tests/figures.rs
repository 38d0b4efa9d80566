//! The figure rules, checked on the charts of real runs: legends never cover data, the steady window and the
//! settling thresholds are marked, the steady window has its own panels, log axes carry labels between decades,
//! overlaid runs differ in pattern and marker, ECDFs of log-scaled metrics are in the metric's unit, and PNGs are
//! anti-aliased.

use armctl_control::ControlLaw;
use armctl_report::plots::{
    compare_charts, plotted, run_charts, save_chart, tick_text, ticks, Chart, TIME_CHART,
};
use armctl_report::sweep_plots::ecdf_chart;
use armctl_scenario::{RunOutput, Scenario};
use armctl_sim::metrics::SETTLING_THRESHOLDS;

fn thesis_run(law: ControlLaw) -> RunOutput {
    let mut sc = Scenario::thesis();
    sc.controller.law = law;
    sc.build().unwrap().run().unwrap()
}

/// The thesis scenario under each of `laws`, named by the law.
fn thesis_runs(laws: &[ControlLaw]) -> Vec<(String, RunOutput)> {
    laws.iter()
        .map(|l| (l.name().to_string(), thesis_run(*l)))
        .collect()
}

/// `(name, trajectory)` pairs, as `compare_charts` takes them.
fn pairs(runs: &[(String, RunOutput)]) -> Vec<(String, &armctl_sim::Trajectory)> {
    runs.iter()
        .map(|(n, r)| (n.clone(), &r.trajectory))
        .collect()
}

/// The legend box of `c` (report and PNG geometry) holds no plotted sample.
fn assert_legend_clear(stem: &str, c: &Chart) {
    // (plot area, legend row, character width) of the report's SVG and of the PNG/SVG files.
    for (plot, row, char_w) in [((676.0, 246.0), 15.0, 6.2), ((852.0, 382.0), 19.0, 7.84)] {
        let f = c.frame(plot, row, char_w);
        let (l, b, r, t) = f.legend_box(plot);
        for s in &c.series {
            for (&x, &y) in s.x.iter().zip(&s.y) {
                let (Some(x), Some(y)) = (plotted(x, c.log_x), plotted(y, c.log_y)) else {
                    continue;
                };
                let (u, v) = f.unit(x, y);
                assert!(
                    !(u >= l && u <= r && v >= b && v <= t),
                    "{stem}: `{}` has a sample under the legend ({u:.3}, {v:.3}) in {:?}",
                    s.label,
                    (l, b, r, t)
                );
            }
        }
    }
}

#[test]
fn legends_never_cover_data() {
    let run = thesis_run(ControlLaw::PdGravityTracking);
    let charts = run_charts(&run.trajectory, true, Some(run.metrics.steady.window_s[0]));
    assert!(charts.len() >= 12);
    for (stem, c, _) in &charts {
        assert_legend_clear(stem, c);
    }
    let runs = thesis_runs(&ControlLaw::ALL);
    for (stem, c, _) in &compare_charts(&pairs(&runs), true) {
        assert_legend_clear(stem, c);
    }
}

#[test]
fn overlaid_runs_differ_in_pattern_and_marker() {
    let runs = thesis_runs(&[ControlLaw::PdGravityTracking, ControlLaw::PdDesiredGravity]);
    let pairs = pairs(&runs);
    for (stem, c, _) in &compare_charts(&pairs, true) {
        let runs: Vec<_> = c
            .series
            .iter()
            .filter(|s| pairs.iter().any(|p| p.0 == s.label))
            .collect();
        assert_eq!(runs.len(), 2, "{stem}");
        assert_ne!(runs[0].dash, runs[1].dash, "{stem}");
        assert!(
            runs[0].marker.is_some() && runs[0].marker != runs[1].marker,
            "{stem}"
        );
        // Their markers sit at different samples, so that coinciding curves show both.
        assert_ne!(runs[0].marker_indices(), runs[1].marker_indices(), "{stem}");
    }
}

#[test]
fn the_steady_window_and_the_thresholds_are_marked_and_zoomed() {
    let run = thesis_run(ControlLaw::PdGravityTracking);
    let t0 = run.metrics.steady.window_s[0];
    let charts = run_charts(&run.trajectory, true, Some(t0));
    let get = |stem: &str| {
        &charts
            .iter()
            .find(|c| c.0 == stem)
            .unwrap_or_else(|| panic!("{stem}"))
            .1
    };
    for stem in [
        "tracking_errors",
        "error_norm",
        "torques",
        "speed_errors",
        "lyapunov",
    ] {
        assert!(get(stem).vguides.iter().any(|g| g.0 == t0), "{stem}");
    }
    // The thresholds the run's errors cross, under one legend entry.
    let norm = get("error_norm");
    let levels: Vec<f64> = norm.guides.iter().map(|g| g.0).collect();
    assert_eq!(levels, SETTLING_THRESHOLDS[..3].to_vec());
    assert_eq!(norm.guides.iter().filter(|g| !g.1.is_empty()).count(), 1);
    // The zoomed panels hold the window only, so that its 0.02 rad band fills the axis.
    for stem in ["tracking_errors_steady", "torques_steady"] {
        let z = get(stem);
        assert!(
            z.series
                .iter()
                .all(|s| s.x.first().is_some_and(|x| *x >= t0)),
            "{stem}"
        );
        assert_eq!(z.series.len(), 2);
    }
    let band = get("tracking_errors_steady").series[0]
        .y
        .iter()
        .fold(0.0f64, |a, y| a.max(y.abs()));
    assert!(band < 0.03, "{band}");
    assert!(get("lyapunov").y_label.contains("(J)"));
    // Without a window nothing is marked.
    let plain = run_charts(&run.trajectory, true, None);
    assert!(plain
        .iter()
        .all(|c| c.1.vguides.is_empty() && !c.0.ends_with("_steady")));
}

#[test]
fn log_axes_have_labels_between_decades() {
    // Six decades: decades only; 1.5 decades: 1, 2, 5 in each; less than one: round steps of the values.
    assert_eq!(ticks(-6.2, -0.1, true).len(), 6);
    let mid = ticks(-2.0, -0.5, true);
    assert!(mid.len() >= 4, "{mid:?}");
    let labels: Vec<String> = mid.iter().map(|v| tick_text(*v, true, 1.5)).collect();
    assert_eq!(labels[..3], ["0.01", "0.02", "0.05"]);
    let narrow = ticks(0.018f64.log10(), 0.031f64.log10(), true);
    assert!(narrow.len() >= 3, "{narrow:?}");
    assert_eq!(tick_text(0.025f64.log10(), true, 0.2), "0.025");
    assert_eq!(tick_text(-6.0, true, 4.0), "1e-6");
    assert_eq!(tick_text(2e-5f64.log10(), true, 4.0), "2e-5");
}

#[test]
fn ecdfs_of_log_scaled_metrics_stay_in_their_unit() {
    let values = [0.02, 0.03, 0.025, -1.0, f64::NAN];
    let c = ecdf_chart("t", "steady max |e| (rad)", &values, true, 100);
    assert!(c.log_x);
    assert_eq!(c.x_label, "steady max |e| (rad)");
    let xs = &c.series[0].x;
    assert_eq!(xs.first().copied(), Some(0.02));
    assert_eq!(xs.last().copied(), Some(0.03));
}

#[test]
fn pngs_are_anti_aliased() {
    let run = thesis_run(ControlLaw::PdGravityTracking);
    let charts = run_charts(&run.trajectory, true, None);
    let c = &charts.iter().find(|c| c.0 == "tracking_errors").unwrap().1;
    let dir = std::env::temp_dir().join(format!("armctl-figures-{}", std::process::id()));
    let files = save_chart(c, &dir.join("e"), TIME_CHART).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&files[0]).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), TIME_CHART);
    // The blue of e1 (31, 119, 180) blended with white: a hard-edged line would have only the pure colour.
    let blends = buf[..info.buffer_size()]
        .chunks(3)
        .filter(|p| u16::from(p[2]) > u16::from(p[0]) + 20 && p[2] < 250 && p[0] > 40 && p[0] < 230)
        .count();
    assert!(blends > 200, "{blends} blended pixels");
    let _ = std::fs::remove_dir_all(dir);
}

/// Smallest RGB distance (0-441) between any two of the first 21 line colours (a 20-joint arm and its tip):
/// every line is told apart by colour alone.
const MIN_COLOR_DISTANCE_21: f64 = 40.0;

/// Line colours do not repeat: the first 8 are the palette, the next ones stay apart from every earlier one
/// (21 lines, a 20-joint arm), and none of the first 128 equals another (a 101-joint tree).
#[test]
fn series_colors_never_repeat() {
    use armctl_report::plots::{series_color, PALETTE};
    for (i, c) in PALETTE.iter().enumerate() {
        assert_eq!(series_color(i), *c);
    }
    let rgb = |i: usize| {
        let c = series_color(i);
        [f64::from(c.0), f64::from(c.1), f64::from(c.2)]
    };
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let mut worst = f64::INFINITY;
    for i in 0..21 {
        for j in 0..i {
            worst = worst.min(dist(rgb(i), rgb(j)));
        }
    }
    assert!(
        worst >= MIN_COLOR_DISTANCE_21,
        "two of the first 21 colours are {worst:.1} apart"
    );
    for i in 0..128 {
        for j in 0..i {
            assert_ne!(
                series_color(i),
                series_color(j),
                "colours {i} and {j} are the same"
            );
        }
    }
}
