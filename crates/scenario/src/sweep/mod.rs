//! Sweeps: one base scenario, axes of values, and one independent run per point.
//!
//! A sweep file (TOML) names a base scenario and its axes:
//!
//! ```toml
//! name = "thesis-gains"
//! scenario = "../thesis.toml"   # relative to the sweep file, or a built-in name ("thesis")
//! seed = 1                      # sweep seed: every run's noise seed and random draws derive from it
//! samples = 1000                # random draws per grid point (only with [[random]] axes)
//! sampling = "random"           # or "latin-hypercube"
//!
//! [set]                         # fixed changes to the base scenario (a partial scenario, merged key by key)
//! "effects.sensors.counts_per_rev" = 4096
//!
//! [[grid]]                      # grid axes form a Cartesian product (first axis slowest)
//! key = "controller.kp_scale"
//! log = { from = 0.25, to = 4.0, count = 10 }   # or linear = {...}, or values = [...]
//!
//! [[random]]                    # random axes are drawn once per sample
//! key = "initial.q[0]"
//! uniform = [-0.5, 0.5]         # or normal = [mean, std], or log-uniform = [lo, hi]
//! ```
//!
//! Keys are paths into the scenario file (`section.key`, `[i]` for a list entry, 0-based), plus three scale keys
//! that multiply the scenario's gains: `controller.kp_scale`, `controller.kd_scale`, `controller.gain_scale`.
//!
//! Run ids are `0 .. total`: `id = grid_index * samples + sample`, the grid index in row-major order. A run's noise
//! seed (`effects.seed`) is a hash of the sweep seed and its id; its random draws are a hash of the sweep seed, the
//! sample index and the axis, so every grid point sees the same draws (common random numbers) and any run can be
//! rebuilt alone from the file and its id. Latin-hypercube strata are a seeded permutation per axis.

mod file;
mod keypath;
mod plan;
mod table;

pub use keypath::{edit, KeyPath};
pub use plan::{
    normal_quantile, split_id, Distribution, GridAxis, Point, RandomAxis, Sampling, Shard,
};
pub use table::{
    csv_field, escape, fmt_f64, settling_column, split_csv, unescape, value_text, ColumnKind,
    RunRecord, Status, SweepTable, CHECK, ERROR_PEAK, REASON, RUN_ID, SEED, STATUS,
    STEADY_MAX_ERROR, STEPS, TORQUE_PEAK,
};

use std::path::PathBuf;

/// Errors of a sweep file or a sweep option.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// The file cannot be read or parsed.
    #[error("{0}")]
    Parse(String),
    /// A value is invalid; `key` names it (`grid[2].log.count`, `--shard`, ...).
    #[error("{source_name}: `{key}`: {reason}")]
    Invalid {
        /// The sweep file (or `command line`).
        source_name: String,
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// The largest number of runs one sweep may hold (ids are `u64`, but a sweep this large is a typo).
pub const MAX_RUNS: u64 = 1 << 40;

/// A validated sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Name (default: the file stem).
    pub name: String,
    /// One line of description.
    pub description: String,
    /// Where the sweep came from (file name).
    pub source: String,
    /// The sweep seed.
    pub seed: u64,
    /// Random draws per grid point (1 without random axes).
    pub samples: u64,
    /// How random axes are sampled.
    pub sampling: Sampling,
    /// Grid axes (first = slowest).
    pub grid: Vec<GridAxis>,
    /// Random axes.
    pub random: Vec<RandomAxis>,
    /// Joint count of the base scenario (every run must keep it).
    pub dof: usize,
    base: toml::Table,
    base_dir: Option<PathBuf>,
    lhs: Vec<Vec<u32>>,
    fingerprint: u64,
    seed_is_an_axis: bool,
}
