//! armctl-report: everything a run writes to disk, from plain data.
//!
//! * [`files`]: atomic writes (temporary file in the same folder, then rename), `trajectory.csv`, `metrics.json`.
//! * [`html`]: the self-contained HTML report (inline SVG figures with hover read-outs, the arm animated).
//! * [`plots`]: PNG and SVG figures (fonts embedded, no system fonts needed).
//! * [`run_folder`]: a run's folder (trajectory, metrics with run health, figures, report) and folder locks.
//! * `parquet` (feature `parquet`): a sweep's `results.csv` as a typed, compressed Parquet file.
//! * [`sweep`]: sweep journals (crash-safe, resumable), the sorted results table, shard merging.
//! * [`sweep_exec`]: running a sweep into its folder (thread pool, journal, assembly, figures, report, manifest).
//! * [`sweep_folder`]: a sweep folder's manifest, notable runs, figures and report, read back from its table.
//! * [`sweep_plots`]: heatmaps over two grid axes and empirical CDFs of sweep metrics.
//!
//! This crate never prints; callers decide what to tell the user.
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod files;
pub mod html;
#[cfg(feature = "parquet")]
pub mod parquet;
pub mod plots;
pub mod run_folder;
pub mod sweep;
pub mod sweep_exec;
pub mod sweep_folder;
pub mod sweep_plots;

use std::path::PathBuf;

/// Errors of writing outputs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// A file could not be written.
    #[error("cannot write `{}`: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("cannot draw `{}`: {message}", path.display())]
    Plot {
        /// The figure file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Files of a sweep do not fit together (another sweep's journal, a duplicate or missing run).
    #[error("`{}`: {message}", path.display())]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The output folder cannot be used (a symbolic link, or locked by another armctl command).
    #[error("`{}` {message}", path.display())]
    Refused {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// Data that would be written is not finite.
    #[error("refusing to write `{}`: {what} is not finite", path.display())]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The offending value.
        what: String,
    },
}
