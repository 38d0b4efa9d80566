//! A sweep's output folder beyond its journals and table: the manifest (`sweep.json`), the notable runs, the
//! figures and `report.html`, all read back from `results.csv` by column name.

use crate::html::{sweep_report, SweepEcdf, SweepHeatmap, SweepRunRow, SweepView};
use crate::plots::{save_chart, Chart, TIME_CHART};
use crate::sweep::each_result;
use crate::sweep_plots::{save_ecdf, save_heatmap, Cell, Heatmap};
use crate::ReportError;
use armctl_scenario::sweep::{
    settling_column, value_text, Shard, Status, Sweep, SweepTable, ERROR_PEAK, REASON, RUN_ID,
    STATUS, STEADY_MAX_ERROR, TORQUE_PEAK,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The manifest's file name in a sweep folder.
pub const MANIFEST: &str = "sweep.json";

/// A grid axis as recorded in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestAxis {
    /// The scenario key.
    pub key: String,
    /// Its values as written in the table.
    pub values: Vec<String>,
}

/// The worst run of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Worst {
    /// Its id.
    pub run_id: u64,
    /// The metric it is worst in.
    pub metric: String,
    /// The value.
    pub value: f64,
    /// The command that re-runs it alone.
    pub rerun: String,
}

/// Summary counts of a finished sweep folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Rows in results.csv.
    pub runs: u64,
    /// Status ok.
    pub ok: u64,
    /// Status diverged.
    pub diverged: u64,
    /// Status error.
    pub error: u64,
    /// Runs done by the last invocation.
    pub runs_this_invocation: u64,
    /// Its wall time (s).
    pub wall_s: f64,
    /// Its throughput (runs/s).
    pub runs_per_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// The worst ok run by steady max |e|.
    pub worst: Option<Worst>,
    /// Ids of the first failed runs (diverged or error).
    pub first_failed: Vec<u64>,
}

/// `sweep.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Version of armctl that wrote it.
    pub armctl: String,
    /// Sweep name.
    pub name: String,
    /// Description.
    pub description: String,
    /// The sweep file.
    pub sweep_file: String,
    /// Hash of everything that determines the runs.
    pub fingerprint: String,
    /// Runs in the whole sweep.
    pub total_runs: u64,
    /// `K/N`.
    pub shard: String,
    /// Runs in this shard.
    pub shard_runs: u64,
    /// Sweep seed.
    pub seed: u64,
    /// Random draws per grid point.
    pub samples: u64,
    /// Grid axes.
    pub grid: Vec<ManifestAxis>,
    /// Random axis keys.
    pub random: Vec<String>,
    /// Columns of results.csv.
    pub columns: Vec<String>,
    /// `running` or `complete`.
    pub state: String,
    /// Shard folders this one was merged from.
    #[serde(default)]
    pub merged_from: Vec<String>,
    /// Counts and the worst run (when complete).
    pub summary: Option<Summary>,
}

impl Manifest {
    /// The manifest of a new (running) sweep folder for `sweep` read from `file`, shard `shard`.
    pub fn of(sweep: &Sweep, file: &Path, shard: Shard) -> Self {
        Manifest {
            armctl: env!("CARGO_PKG_VERSION").into(),
            name: sweep.name.clone(),
            description: sweep.description.clone(),
            sweep_file: file.display().to_string(),
            fingerprint: sweep.fingerprint(),
            total_runs: sweep.total(),
            shard: shard.to_string(),
            shard_runs: shard.len(sweep.total()),
            seed: sweep.seed,
            samples: sweep.samples,
            grid: sweep
                .grid
                .iter()
                .map(|g| ManifestAxis {
                    key: g.key.as_str().into(),
                    values: g.values.iter().map(value_text).collect(),
                })
                .collect(),
            random: sweep.random.iter().map(|r| r.key.as_str().into()).collect(),
            columns: sweep.table().names().to_vec(),
            state: "running".into(),
            merged_from: Vec::new(),
            summary: None,
        }
    }

    /// The manifest in `dir` (`None` when there is none).
    ///
    /// # Errors
    /// [`ReportError`] when it cannot be read or is not a sweep manifest.
    pub fn read(dir: &Path) -> Result<Option<Self>, ReportError> {
        let p = dir.join(MANIFEST);
        if !p.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&p).map_err(|source| ReportError::Io {
            path: p.clone(),
            source,
        })?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| ReportError::Inconsistent {
                path: p,
                message: format!("not a sweep manifest: {e}"),
            })
    }

    /// The results table these columns describe (axis kinds from the recorded grid values; random axes are
    /// numbers).
    ///
    /// # Errors
    /// [`ReportError::Inconsistent`] when the columns are not those of such a table.
    pub fn table(&self) -> Result<SweepTable, ReportError> {
        let params: Vec<(String, bool)> = self
            .grid
            .iter()
            .map(|g| {
                let numeric = g.values.iter().all(|v| v.parse::<f64>().is_ok());
                (g.key.clone(), numeric)
            })
            .chain(self.random.iter().map(|k| (k.clone(), true)))
            .collect();
        let prefix = format!("{ERROR_PEAK}_");
        let dof = self
            .columns
            .iter()
            .filter(|c| c.starts_with(&prefix))
            .count();
        let table = SweepTable::new(&params, dof, &self.fingerprint);
        if table.names() != self.columns.as_slice() {
            return Err(ReportError::Inconsistent {
                path: PathBuf::from(MANIFEST),
                message: "its columns are not those of a sweep results table".into(),
            });
        }
        Ok(table)
    }

    /// Grid indices and sample of `id` (as `Sweep::grid_indices`).
    pub fn indices(&self, id: u64) -> (Vec<usize>, u64) {
        let sizes: Vec<usize> = self.grid.iter().map(|g| g.values.len()).collect();
        armctl_scenario::sweep::split_id(id, self.samples, &sizes)
    }
}

/// The worst run and the first failed run ids as the manifest records them, from [`notable_runs`].
pub fn manifest_runs(
    worst: &[SweepRunRow],
    failed: &[SweepRunRow],
    rerun_base: &str,
    dir: &Path,
) -> (Option<Worst>, Vec<u64>) {
    (
        worst.first().map(|w| Worst {
            run_id: w.id,
            metric: STEADY_MAX_ERROR.into(),
            value: w.value.unwrap_or(f64::NAN),
            rerun: format!("{rerun_base} --only {} --out {}", w.id, dir.display()),
        }),
        failed.iter().take(5).map(|r| r.id).collect(),
    )
}

/// The positions of the columns the summary reads, looked up once by name in the manifest's column list.
struct Columns {
    id: usize,
    status: usize,
    reason: usize,
    steady: usize,
    settle: usize,
    torque: Vec<usize>,
    params: Vec<(String, usize)>,
}

impl Columns {
    fn of(m: &Manifest) -> Result<Self, ReportError> {
        let at = |name: &str| {
            m.columns
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| ReportError::Inconsistent {
                    path: PathBuf::from(MANIFEST),
                    message: format!("the results table has no column `{name}`"),
                })
        };
        let params = m
            .grid
            .iter()
            .map(|g| g.key.clone())
            .chain(m.random.iter().cloned())
            .map(|k| at(&k).map(|i| (k, i)))
            .collect::<Result<_, _>>()?;
        Ok(Self {
            id: at(RUN_ID)?,
            status: at(STATUS)?,
            reason: at(REASON)?,
            steady: at(STEADY_MAX_ERROR)?,
            settle: at(&settling_column(0.05))?,
            torque: m
                .columns
                .iter()
                .enumerate()
                .filter(|(_, c)| {
                    c.strip_prefix(TORQUE_PEAK)
                        .is_some_and(|r| r.starts_with('_'))
                })
                .map(|(i, _)| i)
                .collect(),
            params,
        })
    }

    fn ok(&self, f: &[String]) -> bool {
        f[self.status] == Status::Ok.as_str()
    }

    fn id(&self, f: &[String]) -> u64 {
        f[self.id].parse().unwrap_or(0)
    }
}

/// The runs worth a look, in one pass over `results`: the ten worst ok runs by steady max |e| (largest first, ties in
/// id order) and the first twenty failed runs.
///
/// # Errors
/// [`ReportError`] when the table cannot be read or lacks a column of the manifest.
pub fn notable_runs(
    m: &Manifest,
    results: &Path,
) -> Result<(Vec<SweepRunRow>, Vec<SweepRunRow>), ReportError> {
    let c = Columns::of(m)?;
    let row_of = |f: &[String]| -> SweepRunRow {
        let p: Vec<String> = c
            .params
            .iter()
            .map(|(k, i)| format!("{k} = {}", short(&f[*i])))
            .collect();
        SweepRunRow {
            id: c.id(f),
            status: f[c.status].clone(),
            value: f[c.steady].parse().ok(),
            params: p.join(", "),
            reason: f[c.reason].clone(),
        }
    };
    let (mut worst, mut failed): (Vec<SweepRunRow>, Vec<SweepRunRow>) = (Vec::new(), Vec::new());
    let by_value = |a: &SweepRunRow, b: &SweepRunRow| {
        b.value.unwrap_or(0.0).total_cmp(&a.value.unwrap_or(0.0))
    };
    each_result(results, |_, f| {
        let r = row_of(f);
        if !c.ok(f) {
            if failed.len() < 20 {
                failed.push(r);
            }
        } else if r.value.is_some() {
            worst.push(r);
            if worst.len() > 10 {
                worst.sort_by(by_value);
                worst.truncate(10);
            }
        }
    })?;
    worst.sort_by(by_value);
    Ok((worst, failed))
}

/// What the figures and the report of a sweep show, read back from its results table.
pub struct SweepData {
    /// Heatmaps over the first two grid axes (with the runs of each cell), with their file stems.
    pub heatmaps: Vec<(String, SweepHeatmap)>,
    /// Metric-against-axis charts (one grid axis), with their file stems.
    pub lines: Vec<(String, Chart)>,
    /// Empirical CDFs (random axes), with their file stems.
    pub ecdfs: Vec<(String, SweepEcdf)>,
    /// The ten worst ok runs by steady max |e|.
    pub worst: Vec<SweepRunRow>,
    /// The first twenty failed runs.
    pub failed: Vec<SweepRunRow>,
}

/// Reads `results` once per figure: heatmaps over the first two grid axes (the worst value over the other axes and
/// samples; a cell with a failed run has no colour), a metric-against-axis chart for one grid axis and empirical
/// CDFs when there are random axes; `notable` ([`notable_runs`]) gives the worst and failed runs.
pub fn sweep_data(
    m: &Manifest,
    results: &Path,
    notable: (Vec<SweepRunRow>, Vec<SweepRunRow>),
) -> Result<SweepData, ReportError> {
    let mut data = SweepData {
        heatmaps: Vec::new(),
        lines: Vec::new(),
        ecdfs: Vec::new(),
        worst: notable.0,
        failed: notable.1,
    };
    let c = Columns::of(m)?;
    let metrics = [
        (c.steady, "steady max |e| (rad)", "steady_error", true),
        (
            c.settle,
            "settling time below 0.05 rad (s)",
            "settling",
            false,
        ),
    ];
    if !m.grid.is_empty() {
        for (col, label, stem, log) in metrics {
            let (values, runs) = grid_cells(m, &c, results, col)?;
            push_grid_figure(&mut data, m, (label, stem, log), values, runs);
        }
    }
    if m.samples > 1 {
        data.ecdfs = sample_ecdfs(m, &c, results)?;
    }
    Ok(data)
}

/// The cells of the sweep's first two grid axes for the metric in column `col`: per cell the worst value, failed
/// (a run of the cell failed or gave NaN), never (a run never reached the threshold) or empty; and the run ids of
/// each cell.
#[allow(clippy::type_complexity)]
fn grid_cells(
    m: &Manifest,
    c: &Columns,
    results: &Path,
    col: usize,
) -> Result<(Vec<Vec<Cell>>, Vec<Vec<Vec<u64>>>), ReportError> {
    let nx = m.grid[0].values.len();
    let ny = m.grid.get(1).map_or(1, |g| g.values.len());
    // cell -> (worst value, any failed run, any value that is never reached, seen)
    let mut cells = vec![vec![(f64::NEG_INFINITY, false, false, false); ny]; nx];
    let mut runs = vec![vec![Vec::new(); ny]; nx];
    each_result(results, |_, f| {
        let id = c.id(f);
        let (idx, _) = m.indices(id);
        let (i, j) = (idx[0], idx.get(1).copied().unwrap_or(0));
        let ids: &mut Vec<u64> = &mut runs[i][j];
        ids.push(id);
        let cell = &mut cells[i][j];
        cell.3 = true;
        if !c.ok(f) {
            cell.1 = true;
            return;
        }
        let v = f[col].parse::<f64>().unwrap_or(f64::NAN);
        if v == f64::INFINITY {
            cell.2 = true;
        } else if v.is_nan() {
            cell.1 = true;
        } else {
            cell.0 = cell.0.max(v);
        }
    })?;
    let values: Vec<Vec<Cell>> = cells
        .iter()
        .map(|col| {
            col.iter()
                .map(|&(v, failed, never, seen)| match (seen, failed, never) {
                    (false, _, _) => Cell::Empty,
                    (true, true, _) => Cell::Failed,
                    (true, false, true) => Cell::Never,
                    (true, false, false) => Cell::Value(v),
                })
                .collect()
        })
        .collect();
    Ok((values, runs))
}

/// The figure of one metric over the grid: a heatmap over two axes, else a line over the one axis (when its
/// values are numbers). `(label, stem, log)` name the metric, its file stem and its log scale.
fn push_grid_figure(
    data: &mut SweepData,
    m: &Manifest,
    (label, stem, log): (&str, &str, bool),
    values: Vec<Vec<Cell>>,
    runs: Vec<Vec<Vec<u64>>>,
) {
    let over = if m.grid.len() > 2 || m.samples > 1 {
        " (worst over the other axes and samples)"
    } else {
        ""
    };
    if m.grid.len() >= 2 {
        let map = Heatmap {
            title: format!("{}: {label}{over}", m.name),
            x_label: m.grid[0].key.clone(),
            y_label: m.grid[1].key.clone(),
            value_label: label.into(),
            x_values: m.grid[0].values.iter().map(|s| short(s)).collect(),
            y_values: m.grid[1].values.iter().map(|s| short(s)).collect(),
            values,
            log,
            highlight: data.worst.first().map(|w| {
                let (idx, _) = m.indices(w.id);
                (idx[0], idx[1])
            }),
        };
        data.heatmaps
            .push((format!("heatmap_{stem}"), SweepHeatmap { map, runs }));
    } else {
        let xs: Vec<f64> = m.grid[0]
            .values
            .iter()
            .map(|s| s.parse().unwrap_or(f64::NAN))
            .collect();
        if xs.iter().all(|x| x.is_finite()) {
            let ys: Vec<f64> = values
                .iter()
                .map(|c| c[0].value().unwrap_or(f64::NAN))
                .collect();
            let mut chart =
                Chart::new(&format!("{}: {label}{over}", m.name), &m.grid[0].key, label)
                    .line(label, xs, ys, 0, false);
            chart.log_y = log;
            data.lines.push((format!("{stem}_vs_axis"), chart));
        }
    }
}

/// The ECDFs of a sweep with random samples: steady max |e|, settling time below 0.05 rad (with the count of runs
/// that never settle) and the peak torque over the joints, over the runs that ended ok.
fn sample_ecdfs(
    m: &Manifest,
    c: &Columns,
    results: &Path,
) -> Result<Vec<(String, SweepEcdf)>, ReportError> {
    let mut ecdfs = Vec::new();
    let mut steady = Vec::new();
    let mut settle = Vec::new();
    let mut never = 0usize;
    let mut torque = Vec::new();
    each_result(results, |_, f| {
        if !c.ok(f) {
            return;
        }
        if let Ok(v) = f[c.steady].parse::<f64>() {
            steady.push(v);
        }
        if let Ok(v) = f[c.settle].parse::<f64>() {
            if v.is_finite() {
                settle.push(v);
            } else {
                never += 1;
            }
        }
        let peak = c
            .torque
            .iter()
            .filter_map(|&k| f[k].parse::<f64>().ok())
            .fold(f64::NEG_INFINITY, f64::max);
        if peak.is_finite() {
            torque.push(peak);
        }
    })?;
    ecdfs.push((
        "ecdf_steady_error".into(),
        SweepEcdf {
            title: format!("{}: steady max |e| over {} ok runs", m.name, steady.len()),
            label: "steady max |e| (rad)".into(),
            values: steady,
            log: true,
        },
    ));
    ecdfs.push((
        "ecdf_settling".into(),
        SweepEcdf {
            title: format!(
                "{}: settling time below 0.05 rad ({} runs never settle)",
                m.name, never
            ),
            label: "settling time (s)".into(),
            values: settle,
            log: false,
        },
    ));
    ecdfs.push((
        "ecdf_max_torque".into(),
        SweepEcdf {
            title: format!("{}: peak torque, largest over the joints", m.name),
            label: "max_j max |tau_j| (N m)".into(),
            values: torque,
            log: false,
        },
    ));
    Ok(ecdfs)
}

/// Draws the figures of [`sweep_data`] into `dir` as PNG and SVG.
pub fn sweep_figures(data: &SweepData, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    for (stem, h) in &data.heatmaps {
        files.extend(save_heatmap(&h.map, &dir.join(stem))?);
    }
    for (stem, c) in &data.lines {
        files.extend(save_chart(c, &dir.join(stem), TIME_CHART)?);
    }
    for (stem, e) in &data.ecdfs {
        files.extend(save_ecdf(
            &e.title,
            &e.label,
            &e.values,
            e.log,
            &dir.join(stem),
        )?);
    }
    Ok(files)
}

/// Writes the sweep's `report.html` into `dir`.
pub fn write_sweep_report(
    m: &Manifest,
    data: &SweepData,
    rerun_base: &str,
    dir: &Path,
) -> Result<PathBuf, ReportError> {
    let sm = m.summary.as_ref();
    let mut summary = vec![
        (
            "sweep".to_string(),
            format!("{} ({})", m.name, m.sweep_file),
        ),
        ("description".into(), m.description.clone()),
        ("runs".into(), m.total_runs.to_string()),
        ("fingerprint".into(), m.fingerprint.clone()),
        ("seed".into(), m.seed.to_string()),
    ];
    for g in &m.grid {
        summary.push((
            format!("grid axis {}", g.key),
            format!(
                "{} values, {} to {}",
                g.values.len(),
                short(&g.values[0]),
                short(&g.values[g.values.len() - 1])
            ),
        ));
    }
    if !m.random.is_empty() {
        summary.push((
            "random axes".into(),
            format!(
                "{} ({} samples per grid point)",
                m.random.join(", "),
                m.samples
            ),
        ));
    }
    if let Some(s) = sm {
        summary.push((
            "status".into(),
            format!("{} ok, {} diverged, {} error", s.ok, s.diverged, s.error),
        ));
        if s.runs_this_invocation > 0 {
            summary.push((
                "throughput".into(),
                format!(
                    "{} runs in {:.2} s on {} threads ({:.0} runs/s)",
                    s.runs_this_invocation, s.wall_s, s.threads, s.runs_per_s
                ),
            ));
        }
    }
    if !m.merged_from.is_empty() {
        summary.push(("merged from".into(), m.merged_from.join(", ")));
    }
    let view = SweepView {
        name: m.name.clone(),
        summary,
        rerun_template: format!("{rerun_base} --only {{ID}} --out {}", dir.display()),
        heatmaps: data.heatmaps.iter().map(|(_, h)| h.clone()).collect(),
        ecdfs: data.ecdfs.iter().map(|(_, e)| e.clone()).collect(),
        worst: data.worst.clone(),
        failed: data.failed.clone(),
        total: m.total_runs,
    };
    let path = dir.join("report.html");
    crate::files::write_atomic(&path, sweep_report(&view).as_bytes())?;
    Ok(path)
}

/// A tick label: 4 significant digits.
fn short(s: &str) -> String {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() => armctl_sim::format::sig_trimmed(x, 3),
        _ => s.to_string(),
    }
}
