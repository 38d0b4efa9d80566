//! Command-line arguments.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Robot-manipulator dynamics, control and Lyapunov verification.
#[derive(Debug, Parser)]
#[command(name = "armctl", version, about, long_about = None)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a scenario (default: the built-in thesis scenario) and write trajectory.csv, metrics.json, figures.
    Run(RunArgs),
    /// Run several controllers on one scenario and compare them in one table and overlaid plots.
    Compare(CompareArgs),
    /// Benchmarks.
    Bench {
        /// What to benchmark.
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// Print a built-in scenario as TOML (a starting point for your own).
    Scenario {
        /// Name of the built-in scenario.
        #[arg(default_value = "thesis")]
        name: String,
    },
}

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the simulation alone (no metrics, no files) over repeated runs.
    Sim(BenchSimArgs),
}

/// Overrides of scenario values, shared by the subcommands.
#[derive(Debug, Clone, Default, Args)]
pub struct Overrides {
    /// Control law (pd, pd-gravity, pd-gravity-tracking, pd-desired-gravity, pd-feedforward,
    /// pd-computed-feedforward, computed-torque).
    #[arg(long)]
    pub controller: Option<String>,
    /// Proportional gain: `800,600` (diagonal) or `800,0;0,600` (rows separated by `;`).
    #[arg(long, allow_hyphen_values = true)]
    pub kp: Option<String>,
    /// Derivative gain, as --kp.
    #[arg(long, allow_hyphen_values = true)]
    pub kd: Option<String>,
    /// Initial joint positions (rad), comma-separated.
    #[arg(long, allow_hyphen_values = true)]
    pub q0: Option<String>,
    /// Initial joint velocities (rad/s), comma-separated.
    #[arg(long, allow_hyphen_values = true)]
    pub v0: Option<String>,
    /// Horizon (s).
    #[arg(long, allow_hyphen_values = true)]
    pub t_end: Option<f64>,
    /// Integrator: dopri5 (adaptive) or rk4 (fixed step).
    #[arg(long)]
    pub integrator: Option<String>,
    /// Dormand-Prince relative tolerance.
    #[arg(long, allow_hyphen_values = true)]
    pub rtol: Option<f64>,
    /// Dormand-Prince absolute tolerance.
    #[arg(long, allow_hyphen_values = true)]
    pub atol: Option<f64>,
    /// RK4 step (s).
    #[arg(long, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Recording interval (s).
    #[arg(long, allow_hyphen_values = true)]
    pub record_dt: Option<f64>,
    /// Sample the controller at this rate (Hz) with zero-order hold.
    #[arg(long, allow_hyphen_values = true)]
    pub control_rate: Option<f64>,
    /// Evaluate the reference exactly at every integrator stage instead of the (interpolated) table.
    #[arg(long)]
    pub exact_reference: bool,
}

/// `armctl run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Output folder (default: out/<scenario name>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not draw figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Print only errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print metrics.json to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Scenario overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `armctl compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Controllers to compare, comma-separated (default: all seven).
    #[arg(long)]
    pub controllers: Option<String>,
    /// Output folder (default: out/<scenario name>/compare/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Do not draw figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Print only errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Scenario overrides (applied to every controller).
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `armctl bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Timed runs (after warm-up).
    #[arg(long, default_value_t = 200)]
    pub runs: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Scenario overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}
