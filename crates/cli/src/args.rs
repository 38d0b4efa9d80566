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
    /// Lyapunov certificate of the gains (docs/theory.md), with the simulation beside it on request.
    Certify(CertifyArgs),
    /// Check the model properties the certificate relies on (SPD inertia, skew Mdot - 2C, ...).
    CheckModel(CheckModelArgs),
    /// Gain design: certified gain scales, pole placement on the linearised model, Lyapunov equation.
    Tune(TuneArgs),
    /// Dynamics of a URDF robot at given states, in the schema of the reference vectors (assets/reference/SCHEMA.md).
    Dynamics(DynamicsArgs),
    /// Joints, limits, masses, the tree and warnings of a URDF robot.
    Inspect(InspectArgs),
    /// Run a sweep file (grid and random axes over a base scenario) on all cores: results.csv and figures;
    /// resumable (`--resume`), shardable (`--shard K/N`, then `sweep merge`).
    Sweep(SweepArgs),
    /// Benchmarks.
    Bench {
        /// What to benchmark.
        #[command(subcommand)]
        what: BenchCommand,
    },
    /// A local web page to tune the scenario by hand: the arm, the error curves and the certificate answer every
    /// change at once (127.0.0.1 only unless `--host`; the printed URL carries the session's token).
    Studio(StudioArgs),
    /// Print a built-in scenario as TOML (a starting point for your own).
    Scenario {
        /// Name of the built-in scenario.
        #[arg(default_value = "thesis")]
        name: String,
    },
}

/// Benchmarks.
// Parsed once per process: the size difference between variants does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Time the simulation alone (no metrics, no files) over repeated runs.
    Sim(BenchSimArgs),
    /// Nanoseconds per call of each dynamics algorithm on a URDF robot (seeded random states).
    Dynamics(BenchDynamicsArgs),
    /// Sweep throughput: runs per second on one thread and on all, and where a run's time goes.
    Sweep(BenchSweepArgs),
}

/// How a URDF file is read (shared by `dynamics`, `inspect` and `bench dynamics`).
#[derive(Debug, Clone, Args)]
pub struct UrdfArgs {
    /// The robot.
    #[arg(long)]
    pub urdf: PathBuf,
    /// Mimic joints: `coupled` (they follow their joint and have no coordinate; default) or `independent` (ordinary
    /// joints, as Pinocchio's default model).
    #[arg(long, default_value = "coupled")]
    pub mimic: String,
    /// Refuse physically inconsistent link inertias instead of warning about them.
    #[arg(long)]
    pub strict_inertia: bool,
}

/// `armctl dynamics`.
#[derive(Debug, Args)]
pub struct DynamicsArgs {
    /// The robot and how to read it.
    #[command(flatten)]
    pub robot: UrdfArgs,
    /// Frame (link) for `ee_pos`, `ee_rot`, `J_ee`; default the states file's `ee_frame`, else the default tip (the
    /// last link of the deepest chain of moving joints, as `armctl inspect` shows).
    #[arg(long)]
    pub tip: Option<String>,
    /// States: a JSON file with `samples` (each with `q` and optionally `v`, `a`, `tau`) and optionally `joints`
    /// (names, or objects with `name`: the order of the vectors, mapped to the robot's joints by name); the
    /// reference vector files are valid inputs.
    #[arg(long)]
    pub states: PathBuf,
    /// Gravity `gx,gy,gz` when the states file has no `gravity` key; default 0,0,-9.81.
    #[arg(long, allow_hyphen_values = true)]
    pub gravity: Option<String>,
    /// Output file (default: stdout).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `armctl inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The robot and how to read it.
    #[command(flatten)]
    pub robot: UrdfArgs,
    /// Print one JSON object (joint order, tip, mimic joints, warnings) instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// `armctl bench dynamics`.
#[derive(Debug, Args)]
pub struct BenchDynamicsArgs {
    /// The robot and how to read it.
    #[command(flatten)]
    pub robot: UrdfArgs,
    /// Random states per batch.
    #[arg(long, default_value_t = 1000)]
    pub states: usize,
    /// Batches (the median is reported).
    #[arg(long, default_value_t = 21)]
    pub batches: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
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
    /// Integrator: auto (default: dopri5, or radau where the loop's fast mode holds its steps near the stability
    /// limit; the choice is printed), dopri5 (adaptive), radau or bdf (adaptive implicit, for stiff loops under
    /// continuous control) or rk4 (fixed step).
    #[arg(long)]
    pub integrator: Option<String>,
    /// Relative tolerance of the adaptive integrators.
    #[arg(long, allow_hyphen_values = true)]
    pub rtol: Option<f64>,
    /// Absolute tolerance of the adaptive integrators.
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
    /// Sticking band of exact-sign Coulomb friction (rad/s; 0: the exact sign everywhere), `simulation.stick_velocity`.
    #[arg(long, allow_hyphen_values = true)]
    pub stick_velocity: Option<f64>,
    /// Multiply every budget (recorded samples, steps, control updates, table and IK nodes) by F, for runs that
    /// are meant to be that large.
    #[arg(long, value_name = "F")]
    pub budget_scale: Option<f64>,
    /// URDF mimic joints: `coupled` (default) or `independent` (`robot.mimic`).
    #[arg(long)]
    pub mimic: Option<String>,
    /// Refuse inconsistent URDF inertias instead of warning (`robot.strict_inertia = true`).
    #[arg(long)]
    pub strict_inertia: bool,
}

/// The output flags every command that writes a folder takes.
#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Output folder (each command names its default).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Open report.html in the browser when there is one (its path is printed either way).
    #[arg(long)]
    pub open: bool,
    /// Do not draw figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Print only errors (and no progress bar).
    #[arg(long, short)]
    pub quiet: bool,
}

/// `armctl studio`.
#[derive(Debug, Args)]
pub struct StudioArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Port to listen on (0: any free port).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Address to listen on. Anything but a loopback address makes the studio reachable from other machines (the
    /// token still guards it).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: std::net::IpAddr,
    /// Open the page in the browser.
    #[arg(long)]
    pub open: bool,
    /// Folder that "Export report" writes into (`<out>/<scenario name>/`).
    #[arg(long, default_value = "out/studio")]
    pub out: PathBuf,
    /// Wall-clock budget of one simulation (s); a run that takes longer is stopped and shown as stopped.
    #[arg(long, default_value_t = armctl_studio::DEFAULT_RUN_TIMEOUT_S)]
    pub run_timeout: f64,
    /// Simulations at once (default: the number of cores).
    #[arg(long)]
    pub workers: Option<usize>,
}

/// `armctl run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Output folder and what to write (default folder: `out/<scenario name>/`).
    #[command(flatten)]
    pub output: OutputArgs,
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
    /// Output folder and what to write (default folder: `out/<scenario name>/compare/`).
    #[command(flatten)]
    pub output: OutputArgs,
    /// Scenario overrides (applied to every controller).
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `armctl sweep`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    /// `merge`: join the outputs of shards.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The sweep file (TOML; see scenarios/sweeps/).
    #[arg(required = true)]
    pub file: Option<PathBuf>,
    /// Output folder and what to write (default folder: `out/sweeps/<sweep name>/`; `--only ID` writes into its
    /// `run-<ID>/` and compares the run with the folder's results.csv).
    #[command(flatten)]
    pub output: OutputArgs,
    /// Continue an interrupted sweep in --out: runs already in its journals are skipped.
    #[arg(long)]
    pub resume: bool,
    /// Run only shard K of N (runs with id % N == K - 1), e.g. `--shard 3/8`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Run one run alone and write the full outputs of `armctl run` for it (trajectory, metrics, figures).
    #[arg(long)]
    pub only: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// `armctl sweep` subcommands.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Join shard outputs into one folder, checking that every run is present exactly once.
    Merge(SweepMergeArgs),
}

/// `armctl sweep merge`.
#[derive(Debug, Args)]
pub struct SweepMergeArgs {
    /// The shard output folders.
    #[arg(required = true, num_args = 1..)]
    pub dirs: Vec<PathBuf>,
    /// The merged output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Do not draw figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Print only errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `armctl bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Timed runs (after warm-up).
    #[arg(long, default_value_t = 200)]
    pub runs: usize,
    /// Record on the integrating thread (by default a run records on a second core while it integrates, where
    /// the machine has one; the numbers are the same to the bit).
    #[arg(long)]
    pub one_thread: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Scenario overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `armctl bench sweep`.
#[derive(Debug, Args)]
pub struct BenchSweepArgs {
    /// The sweep file (default: the built-in `thesis-initial-states` sweep, the README's headline benchmark: the
    /// thesis scenario from 1000 random initial states).
    pub file: Option<PathBuf>,
    /// Runs per measurement (run ids taken in order, wrapping around).
    #[arg(long, default_value_t = 2000)]
    pub runs: u64,
    /// Threads of the parallel measurement (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `armctl certify`.
#[derive(Debug, Args)]
pub struct CertifyArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Lyapunov parameter alpha (default 2).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Square-completion weight theta in (0, 1) (default 1/2).
    #[arg(long)]
    pub theta: Option<f64>,
    /// Young weight mu (default 1).
    #[arg(long)]
    pub mu: Option<f64>,
    /// Cross-term weight c (default 1).
    #[arg(long)]
    pub c: Option<f64>,
    /// Multiply both gains by S.
    #[arg(long)]
    pub scale: Option<f64>,
    /// Search (alpha, theta, mu, c) on a grid for the smallest r1*.
    #[arg(long)]
    pub optimize: bool,
    /// Run the scenario and show the simulation next to the certificate.
    #[arg(long)]
    pub simulate: bool,
    /// Velocity limit (rad/s) for the VACUOUS test on r2*.
    #[arg(long)]
    pub velocity_limit: Option<f64>,
    /// Box budget of the interval branch-and-bound for the robot constants of URDF/DH arms (RIGOROUS when the
    /// search gives a usable bound; more boxes, tighter bounds, longer runs).
    #[arg(long, default_value_t = armctl_analysis::rigorous::DEFAULT_MAX_BOXES, value_parser = rigor_boxes)]
    pub rigor_boxes: usize,
    /// Print certificate.json to stdout instead of the report.
    #[arg(long)]
    pub json: bool,
    /// Output folder and what to write (default folder: `out/<scenario name>/certify/`).
    #[command(flatten)]
    pub output: OutputArgs,
    /// Scenario overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `armctl check-model`.
#[derive(Debug, Args)]
pub struct CheckModelArgs {
    /// Scenario file (TOML) or built-in name whose robot is checked; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Random states to sample.
    #[arg(long, default_value_t = armctl_analysis::studies::DEFAULT_SAMPLES)]
    pub samples: usize,
    /// Seed of the sample states.
    #[arg(long, default_value_t = armctl_analysis::studies::DEFAULT_SEED)]
    pub seed: u64,
    /// Box budget of the interval branch-and-bound for the robot constants of URDF/DH arms.
    #[arg(long, default_value_t = armctl_analysis::rigorous::DEFAULT_MAX_BOXES, value_parser = rigor_boxes)]
    pub rigor_boxes: usize,
    /// Analyse the loop sampled at this rate (Hz) with a zero-order hold: the orbit's Floquet multipliers, the
    /// smallest stable rate, the frozen fast mode, the largest stable delay (docs/theory.md 14). Default: the
    /// scenario's `simulation.control_rate_hz`; without either, no sampled-data analysis.
    #[arg(long, value_name = "HZ")]
    pub control_rate: Option<f64>,
    /// Largest measurement delay (samples) tried by the sampled-data analysis.
    #[arg(long, default_value_t = armctl_analysis::studies::DEFAULT_MAX_DELAY, value_name = "SAMPLES")]
    pub max_delay: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `armctl tune`.
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// Scenario file (TOML) or built-in name; default: the thesis scenario.
    pub scenario: Option<String>,
    /// Report the smallest uniform scale of the scenario's gains reaching r1* <= R (rad).
    #[arg(long)]
    pub target_r1: Option<f64>,
    /// Closed-loop poles per joint for pole placement: `re1,re2;...` (two real poles) or `re+imi` (a complex pair
    /// re +- i im), joints separated by `;`. Example: `-20,-30;-25+5i`.
    #[arg(long, allow_hyphen_values = true)]
    pub poles: Option<String>,
    /// Critically damped placement at this bandwidth (rad/s): both poles of every joint at -W.
    #[arg(long)]
    pub bandwidth: Option<f64>,
    /// Configuration of the linearisation (rad); default the scenario's initial q.
    #[arg(long, allow_hyphen_values = true)]
    pub at: Option<String>,
    /// Lyapunov parameter alpha for the certified scales (default 2).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Scenario overrides.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// `--rigor-boxes`: a count from 1 to [`armctl_analysis::rigorous::MAX_BOXES`].
fn rigor_boxes(text: &str) -> Result<usize, String> {
    let n: usize = text
        .parse()
        .map_err(|e| format!("`{text}` is not a box count: {e}"))?;
    armctl_analysis::rigorous::check_budget(n).map_err(|e| e.to_string())?;
    Ok(n)
}
