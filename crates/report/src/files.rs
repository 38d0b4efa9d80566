//! Atomic file output and the CSV / JSON formats of a run.
//!
//! `trajectory.csv` header for `n` joints:
//! `t,q1..qn,qd1..qdn,dq1..dqn,dqd1..dqdn,e1..en,de1..den,tau1..taun,<tip>,<tip_d>,V` where `<tip>` is `y,z` for
//! planar arms (the arm's plane) and `x,y,z` otherwise, and `<tip_d>` the same with a `d` suffix.
//! Numbers are written in the shortest form that reads back to the same `f64`.

use crate::ReportError;
use armctl_sim::trajectory::Trajectory;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, flushed to disk, then renamed.
/// Creates the parent folder if needed.
///
/// # Errors
/// [`ReportError::Io`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let tmp = temp_path(path, "");
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

/// A temporary sibling of `path`: `.<name>.<pid>.tmp<ext>` (keep `ext` when a writer infers the format from it).
pub fn temp_path(path: &Path, ext: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp{ext}", std::process::id()))
}

/// Which tip coordinates the CSV holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TipColumns {
    /// `y, z`: a planar arm moving in the world y-z plane.
    PlanarYz,
    /// `x, y, z`.
    Spatial,
}

/// The CSV header for `n` joints.
pub fn trajectory_header(n: usize, tip: TipColumns) -> String {
    let mut cols = vec!["t".to_string()];
    for prefix in ["q", "qd", "dq", "dqd", "e", "de", "tau"] {
        cols.extend((1..=n).map(|j| format!("{prefix}{j}")));
    }
    let axes: &[&str] = match tip {
        TipColumns::PlanarYz => &["y", "z"],
        TipColumns::Spatial => &["x", "y", "z"],
    };
    cols.extend(axes.iter().map(|a| a.to_string()));
    cols.extend(axes.iter().map(|a| format!("{a}d")));
    cols.push("V".into());
    cols.join(",")
}

/// Appends sample `i` of `traj` to `row` in the columns of [`trajectory_header`]: `t`, `q`, `q_d`, `q'`, `q_d'`,
/// `e`, `e'`, `tau`, the tip and its reference (`y, z` or `x, y, z` by `tip`), `V`.
pub fn trajectory_row(traj: &Trajectory, tip: TipColumns, i: usize, row: &mut Vec<f64>) {
    let n = traj.n;
    let axes: &[usize] = match tip {
        TipColumns::PlanarYz => &[1, 2],
        TipColumns::Spatial => &[0, 1, 2],
    };
    row.push(traj.t[i]);
    row.extend_from_slice(traj.q_at(i));
    row.extend_from_slice(traj.q_ref_at(i));
    row.extend_from_slice(traj.v_at(i));
    row.extend_from_slice(traj.v_ref_at(i));
    row.extend((0..n).map(|j| traj.error(i, j)));
    row.extend((0..n).map(|j| traj.velocity_error(i, j)));
    row.extend_from_slice(traj.tau_at(i));
    row.extend(axes.iter().map(|&a| traj.tip[i][a]));
    row.extend(axes.iter().map(|&a| traj.tip_ref[i][a]));
    row.push(traj.lyapunov[i]);
}

/// `trajectory.csv` as text (header and one row per sample).
///
/// # Errors
/// [`ReportError::NonFinite`] if any value is NaN or infinite (the simulator never records one; this guards
/// the file format).
pub fn trajectory_csv(
    traj: &Trajectory,
    tip: TipColumns,
    path: &Path,
) -> Result<String, ReportError> {
    let n = traj.n;
    let mut s = String::with_capacity(traj.len() * (20 * (7 * n + 7)) + 256);
    s.push_str(&trajectory_header(n, tip));
    s.push('\n');
    let mut row: Vec<f64> = Vec::with_capacity(7 * n + 8);
    for i in 0..traj.len() {
        row.clear();
        trajectory_row(traj, tip, i, &mut row);
        if let Some(bad) = row.iter().position(|x| !x.is_finite()) {
            return Err(ReportError::NonFinite {
                path: path.to_path_buf(),
                what: format!("column {} at t = {}", bad + 1, traj.t[i]),
            });
        }
        for (k, x) in row.iter().enumerate() {
            if k > 0 {
                s.push(',');
            }
            let _ = write!(s, "{x}");
        }
        s.push('\n');
    }
    Ok(s)
}

/// Serialises `value` as pretty JSON and writes it atomically.
///
/// # Errors
/// [`ReportError::Io`] naming the file.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), ReportError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| ReportError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}
