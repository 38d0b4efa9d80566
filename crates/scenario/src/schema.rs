//! Scenario files (TOML) as plain data: robot, reference, controller and gains, initial state, integrator and
//! horizon, effects.
//!
//! Every table rejects unknown keys. A parsed [`Scenario`] is plain data that callers may edit (command-line
//! overrides) before [`Scenario::build`](crate::build) turns it into a runnable [`Setup`](crate::Setup). The
//! built-in thesis scenario is [`THESIS_TOML`].

use crate::{invalid, ScenarioError};
use armctl_control::ControlLaw;
use armctl_dynamics::planar2::ElbowBranch;
use armctl_dynamics::VecN;
use armctl_sim::metrics::DEFAULT_STEADY_FRACTION;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The thesis scenario (`scenarios/thesis.toml`), embedded in the binary.
pub const THESIS_TOML: &str = include_str!("../data/thesis.toml");

/// Built-in scenarios by name: usable wherever a scenario file is expected.
pub const BUILTIN: &[(&str, &str)] = &[("thesis", THESIS_TOML)];

/// A scenario as written in the file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name; also the default output folder `out/<name>/`.
    pub name: String,
    /// One line of description.
    #[serde(default)]
    pub description: String,
    /// The arm.
    pub robot: RobotSection,
    /// The desired trajectory.
    pub reference: ReferenceSection,
    /// Control law and gains.
    pub controller: ControllerSection,
    /// Initial state (default: at rest at q = 0).
    #[serde(default)]
    pub initial: InitialSection,
    /// Integrator, horizon, recording.
    #[serde(default)]
    pub simulation: SimulationSection,
    /// Real-world effects (all off by default).
    #[serde(default)]
    pub effects: EffectsSection,
    /// Folder that relative paths in the file (`robot.urdf`) are resolved against.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// `[robot]`: the model and its parameters (planar2: any of the physical parameters, defaults Table 5.1).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// `"planar2"` (the closed-form 2-link arm; the default) or `"urdf"` (implied by `urdf`).
    #[serde(default)]
    pub model: Option<String>,
    /// A URDF file (relative to the scenario file); selects the general engine.
    pub urdf: Option<String>,
    /// A DH table (TOML, see `armctl_dynamics::model::dh`; relative to the scenario file); selects the general engine.
    pub dh: Option<String>,
    /// Tool frame (URDF link name) for the tip columns; default the last link of the deepest chain of moving
    /// joints (`armctl inspect` names it).
    pub tip: Option<String>,
    /// URDF `<mimic>` joints: `"coupled"` (the default: they follow their joint and have no coordinate) or
    /// `"independent"` (ordinary joints).
    pub mimic: Option<String>,
    /// Refuse physically inconsistent link inertias in the URDF instead of warning about them (default false).
    pub strict_inertia: Option<bool>,
    /// Gravity vector for URDF robots (m/s^2); default (0, 0, -9.81).
    pub gravity: Option<[f64; 3]>,
    /// Link 1 length (m).
    pub l1: Option<f64>,
    /// Link 2 length (m).
    pub l2: Option<f64>,
    /// Centre of mass of link 1 from joint 1 (m).
    pub lc1: Option<f64>,
    /// Centre of mass of link 2 from joint 2 (m).
    pub lc2: Option<f64>,
    /// Mass of link 1 (kg).
    pub m1: Option<f64>,
    /// Mass of link 2 (kg).
    pub m2: Option<f64>,
    /// Inertia of link 1 about its centre of mass (kg m^2).
    pub i1: Option<f64>,
    /// Inertia of link 2 about its centre of mass (kg m^2).
    pub i2: Option<f64>,
    /// Gravity (m/s^2, along -z).
    pub g: Option<f64>,
    /// Viscous friction per joint (N m s/rad).
    pub viscous: Option<Vec<f64>>,
    /// Coulomb friction per joint (N m).
    pub coulomb: Option<Vec<f64>>,
    /// Smoothing velocity of the Coulomb model (rad/s; 0 = exact sign).
    pub coulomb_smoothing: Option<f64>,
}

/// One more frame on a circle of its own, in `[[reference.also]]` of a `cartesian-circle` reference; the keys
/// mean what they mean there.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FrameCircle {
    /// The frame that follows this circle.
    pub frame: String,
    /// Centre (m, world).
    pub center: [f64; 3],
    /// Radius (m).
    pub radius: f64,
    /// Turns per second.
    pub frequency_hz: f64,
    /// Phase at t = 0 (rad).
    #[serde(default)]
    pub phase: f64,
    /// Plane axes `[u, w]`; default `[[1, 0, 0], [0, 0, 1]]`.
    #[serde(default)]
    pub axes: Option<[[f64; 3]; 2]>,
}

/// `[reference]`, selected by `type`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceSection {
    /// A Cartesian circle through the analytic inverse kinematics (planar2).
    Circle {
        /// Centre (y, z) (m).
        center: [f64; 2],
        /// Radius (m).
        radius: f64,
        /// Turns per second.
        frequency_hz: f64,
        /// Phase at t = 0 (rad).
        #[serde(default)]
        phase: f64,
        /// `"elbow-down"` (q2 > 0, default) or `"elbow-up"`.
        #[serde(default)]
        branch: ElbowBranch,
    },
    /// A circle of the tool frame in space through numerical inverse kinematics (URDF and DH robots).
    CartesianCircle {
        /// Centre (m, world).
        center: [f64; 3],
        /// Radius (m).
        radius: f64,
        /// Turns per second.
        frequency_hz: f64,
        /// Phase at t = 0 (rad).
        #[serde(default)]
        phase: f64,
        /// Plane axes `[u, w]`: `p = c + R (u sin phi + w cos phi)`; default `[[1, 0, 0], [0, 0, 1]]` (the x-z plane).
        #[serde(default)]
        axes: Option<[[f64; 3]; 2]>,
        /// The frame that follows the circle; default `robot.tip`.
        #[serde(default)]
        frame: Option<String>,
        /// Spacing of the solved nodes (s); default 1 ms.
        #[serde(default)]
        node_dt: Option<f64>,
        /// Joint angles the first IK solve starts from (picks the branch); default `initial.q`, else zeros.
        #[serde(default)]
        seed: Option<Vec<f64>>,
        /// `[[reference.also]]`: further frames, each on a circle of its own, solved together with `frame` (one
        /// stacked inverse-kinematics problem per node): the other hand of a dual-arm robot.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        also: Vec<FrameCircle>,
    },
    /// A constant joint target.
    SetPoint {
        /// Target (rad).
        q: Vec<f64>,
    },
    /// Per-joint sinusoids.
    Sinusoid {
        /// Offsets (rad).
        offset: Vec<f64>,
        /// Amplitudes (rad).
        amplitude: Vec<f64>,
        /// Frequencies (Hz).
        frequency_hz: Vec<f64>,
        /// Phases (rad); default zeros.
        #[serde(default)]
        phase: Option<Vec<f64>>,
    },
    /// A quintic point-to-point move.
    Quintic {
        /// Start (rad); default: the initial `q`.
        #[serde(default)]
        start: Option<Vec<f64>>,
        /// Goal (rad).
        goal: Vec<f64>,
        /// Start time (s), default 0.
        #[serde(default)]
        t_start: f64,
        /// Duration (s).
        duration: f64,
    },
}

/// A gain given as a list (the diagonal) or a list of rows (a full matrix).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum GainSpec {
    /// `Kp = diag(values)`.
    Diagonal(Vec<f64>),
    /// Full matrix, row by row.
    Full(Vec<Vec<f64>>),
}

impl<'de> Deserialize<'de> for GainSpec {
    fn deserialize<De: serde::Deserializer<'de>>(d: De) -> Result<Self, De::Error> {
        use serde::de::Error;
        let value = toml::Value::deserialize(d)?;
        let arr = value
            .as_array()
            .ok_or_else(|| De::Error::custom("expected a list of numbers (diagonal) or of rows"))?;
        let num = |v: &toml::Value| {
            v.as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .ok_or_else(|| De::Error::custom("gain entries must be numbers"))
        };
        if arr.iter().all(|v| v.is_array()) && !arr.is_empty() {
            let rows = arr
                .iter()
                .map(|row| {
                    row.as_array()
                        .unwrap()
                        .iter()
                        .map(num)
                        .collect::<Result<Vec<_>, _>>()
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(GainSpec::Full(rows))
        } else {
            Ok(GainSpec::Diagonal(
                arr.iter().map(num).collect::<Result<Vec<_>, _>>()?,
            ))
        }
    }
}

impl GainSpec {
    /// Multiplies every entry by `s` (a uniform gain scale: sweeps' `controller.kp_scale`, `certify --scale`).
    pub fn scale(&mut self, s: f64) {
        if s == 1.0 {
            return;
        }
        match self {
            GainSpec::Diagonal(v) => v.iter_mut().for_each(|x| *x *= s),
            GainSpec::Full(rows) => rows.iter_mut().flatten().for_each(|x| *x *= s),
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// The control law (`pd`, `pd-gravity`, `pd-gravity-tracking`, ...).
    #[serde(rename = "type")]
    pub law: ControlLaw,
    /// Proportional gain.
    pub kp: GainSpec,
    /// Derivative gain.
    pub kd: GainSpec,
}

impl ControllerSection {
    /// Multiplies both gains by `s` (`certify --scale`, Python's `certify(scale=)`: the theorem's gain scale; sweeps
    /// scale `Kp` and `Kd` on their own through `controller.kp_scale` / `kd_scale`, and both through `gain_scale`).
    pub fn scale_gains(&mut self, s: f64) {
        self.kp.scale(s);
        self.kd.scale(s);
    }
}

/// `[initial]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    /// Initial positions (rad); default zeros.
    pub q: Option<Vec<f64>>,
    /// Initial velocities (rad/s); default zeros.
    pub v: Option<Vec<f64>>,
    /// Start exactly on the reference: `q(0) = q_d(0)`, `q'(0) = q_d'(0)` (excludes `q` and `v`).
    #[serde(default)]
    pub on_reference: bool,
}

/// A per-joint value: one number for every joint, or a list with one entry per joint.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same value for every joint.
    All(f64),
    /// One value per joint.
    Each(Vec<f64>),
}

impl PerJoint {
    pub(crate) fn vec<const N: usize>(&self, key: &str) -> Result<VecN<N>, ScenarioError> {
        match self {
            PerJoint::All(x) if x.is_finite() || *x == f64::INFINITY => Ok(VecN::repeat(*x)),
            PerJoint::All(x) => Err(invalid(key, format!("{x} is not a number"))),
            PerJoint::Each(v) => {
                if v.len() != N {
                    return Err(invalid(
                        key,
                        format!("expected {N} entries (one per joint), got {}", v.len()),
                    ));
                }
                if let Some(i) = v.iter().position(|x| x.is_nan()) {
                    return Err(invalid(key, format!("entry {} is not a number", i + 1)));
                }
                Ok(VecN::from_column_slice(v))
            }
        }
    }

    pub(crate) fn list(&self, key: &str, n: usize) -> Result<Vec<f64>, ScenarioError> {
        match self {
            PerJoint::All(x) => Ok(vec![*x; n]),
            PerJoint::Each(v) if v.len() == n => Ok(v.clone()),
            PerJoint::Each(v) => Err(invalid(
                key,
                format!("expected {n} entries (one per link), got {}", v.len()),
            )),
        }
    }
}

/// `[effects]`: real-world effects, each off unless its table or key is present (see `armctl_sim::effects`).
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EffectsSection {
    /// Seed of the sensor noise (a sweep derives one per run).
    #[serde(default)]
    pub seed: u64,
    /// Two-rate control: the law's gravity term is recomputed at this rate (Hz), the PD part at
    /// `simulation.control_rate_hz` (which it must divide).
    pub gravity_rate_hz: Option<f64>,
    /// Actuator limits.
    pub saturation: Option<SaturationSection>,
    /// Encoders, noise, delay, velocity estimation.
    pub sensors: Option<SensorsSection>,
    /// Plant friction added to the robot's own.
    pub friction: Option<FrictionSection>,
    /// Joint elasticity.
    pub elasticity: Option<ElasticitySection>,
    /// Errors of the controller's model of the arm.
    pub model_error: Option<ModelErrorSection>,
}

/// `[effects.saturation]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SaturationSection {
    /// `|tau_j| <= limit` (N m); default: the URDF `<limit effort>` of each joint.
    pub torque_limit: Option<PerJoint>,
    /// Torque rate limit (N m/s; sampled control).
    pub rate_limit: Option<PerJoint>,
}

/// `[effects.sensors]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsSection {
    /// Encoder counts per revolution.
    pub counts_per_rev: Option<PerJoint>,
    /// Position noise standard deviation (rad).
    pub q_noise_std: Option<PerJoint>,
    /// Velocity noise standard deviation (rad/s).
    pub v_noise_std: Option<PerJoint>,
    /// Measurement delay (samples).
    #[serde(default)]
    pub delay_samples: usize,
    /// `"measured"` (default) or `"dirty-derivative"`.
    pub velocity: Option<String>,
    /// Bandwidth of the dirty derivative (Hz); default 50.
    pub derivative_cutoff_hz: Option<f64>,
}

/// `[effects.friction]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionSection {
    /// Viscous coefficients (N m s/rad).
    pub viscous: Option<PerJoint>,
    /// Coulomb levels (N m).
    pub coulomb: Option<PerJoint>,
    /// Breakaway levels (N m), default the Coulomb levels (no stiction band).
    pub stiction: Option<PerJoint>,
    /// Stribeck velocity (rad/s), default 0.01.
    pub stribeck_velocity: Option<f64>,
    /// Smoothing velocity of the sign (rad/s); default 0 (exact sign).
    pub smoothing: Option<f64>,
}

/// `[effects.elasticity]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ElasticitySection {
    /// Spring stiffness (N m/rad).
    pub stiffness: PerJoint,
    /// Motor inertia (kg m^2).
    pub motor_inertia: PerJoint,
    /// `"motor"` (default) or `"link"`: what the controller measures.
    pub feedback: Option<String>,
}

/// `[effects.model_error]`: the controller's model is the plant with these errors.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelErrorSection {
    /// Relative mass error per link (0.2 = +20 %).
    pub mass: Option<PerJoint>,
    /// Absolute mass error per link (kg).
    pub mass_kg: Option<PerJoint>,
    /// Relative error of each centre-of-mass distance.
    pub com: Option<PerJoint>,
    /// Relative error of each rotational inertia.
    pub inertia: Option<PerJoint>,
    /// Relative error of each link length.
    pub length: Option<PerJoint>,
    /// Payload at the tip in the model (kg).
    pub payload_kg: Option<f64>,
}

impl ModelErrorSection {
    pub(crate) fn perturbation(
        &self,
        n: usize,
    ) -> Result<armctl_dynamics::perturb::Perturbation, ScenarioError> {
        let l = |v: &Option<PerJoint>, key: &str| match v {
            Some(p) => p.list(key, n),
            None => Ok(Vec::new()),
        };
        Ok(armctl_dynamics::perturb::Perturbation {
            mass_rel: l(&self.mass, "effects.model_error.mass")?,
            mass_abs: l(&self.mass_kg, "effects.model_error.mass_kg")?,
            com_rel: l(&self.com, "effects.model_error.com")?,
            inertia_rel: l(&self.inertia, "effects.model_error.inertia")?,
            length_rel: l(&self.length, "effects.model_error.length")?,
            payload_kg: self.payload_kg.unwrap_or(0.0),
        })
    }
}

/// `[simulation]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    /// Horizon (s).
    pub t_end: f64,
    /// `"auto"` (default: `dopri5`, switching to `radau` where the loop's fast mode holds its steps near the
    /// stability limit, see `armctl_sim::closed_loop::AUTO_H_RHO`), `"dopri5"` (adaptive explicit), `"radau"`
    /// (adaptive implicit Radau IIA of order 5) or `"bdf"` (adaptive implicit NDF), both for stiff loops under
    /// continuous control, or `"rk4"` (fixed step).
    pub integrator: String,
    /// Relative tolerance of the adaptive integrators.
    pub rtol: f64,
    /// Absolute tolerance of the adaptive integrators.
    pub atol: f64,
    /// Largest step of the adaptive integrators (s); default unlimited.
    pub h_max: Option<f64>,
    /// RK4 step (s).
    pub dt: f64,
    /// Recording interval (s).
    pub record_dt: f64,
    /// Control sample rate (Hz) with zero-order hold; absent = continuous control.
    pub control_rate_hz: Option<f64>,
    /// Tabulate the reference at `reference_table_dt` and interpolate (quintic Hermite); `false` evaluates it
    /// exactly at every stage.
    pub reference_table: bool,
    /// Node spacing of the reference table (s).
    pub reference_table_dt: f64,
    /// Fraction of the horizon, at its end, used for the steady-state metrics.
    pub steady_fraction: f64,
    /// `alpha` of the recorded Lyapunov function.
    pub lyapunov_alpha: f64,
    /// Divergence threshold on |q|, |q'|.
    pub blowup_limit: f64,
    /// The sticking band (rad/s) of exact-sign Coulomb friction: a joint slower than this sticks while the torque
    /// that holds it is within its friction level (`armctl_sim::stick`); 0 turns sticking off.
    pub stick_velocity: f64,
    /// Multiplies every budget of `crate::budget` (recorded samples, steps, control updates, table and IK nodes).
    pub budget_scale: f64,
}

impl Default for SimulationSection {
    /// The engine's own defaults ([`armctl_sim::SimConfig::default`], [`armctl_sim::Integrator::DEFAULT`]), so a
    /// scenario file, the CLI and a library run agree.
    fn default() -> Self {
        let engine = armctl_sim::SimConfig::default();
        Self {
            t_end: engine.t_end,
            integrator: "auto".into(),
            rtol: armctl_sim::closed_loop::DEFAULT_RTOL,
            atol: armctl_sim::closed_loop::DEFAULT_ATOL,
            h_max: None,
            dt: 1e-4,
            record_dt: engine.record_dt,
            control_rate_hz: None,
            reference_table: true,
            reference_table_dt: 1e-3,
            steady_fraction: DEFAULT_STEADY_FRACTION,
            lyapunov_alpha: engine.lyapunov_alpha,
            blowup_limit: engine.blowup_limit,
            stick_velocity: armctl_sim::stick::DEFAULT_STICK_VELOCITY,
            budget_scale: 1.0,
        }
    }
}

impl Scenario {
    /// Parses a scenario; `source` (a file name) prefixes the error message.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] with the key, line and column of the first problem.
    pub fn from_toml(text: &str, source: &str) -> Result<Self, ScenarioError> {
        let sc: Self = toml::from_str(text).map_err(|e| {
            let message = locate_in_tagged_table(text, &e, "reference", |t| {
                ReferenceSection::deserialize(toml::Value::Table(t))
                    .err()
                    .map(|e| e.to_string())
            })
            .unwrap_or_else(|| e.to_string());
            ScenarioError::Parse(format!("{source}: {message}"))
        })?;
        check_name(&sc.name).map_err(|e| ScenarioError::Parse(format!("{source}: `name`: {e}")))?;
        Ok(sc)
    }

    /// Reads and parses a scenario file; relative paths inside it resolve against its folder.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] naming the file when it cannot be read or parsed.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = armctl_dynamics::read_text(path)
            .map_err(|e| ScenarioError::Parse(format!("cannot read `{}`: {e}", path.display())))?;
        let mut sc = Self::from_toml(&text, &path.display().to_string())?;
        sc.base_dir = path.parent().map(Path::to_path_buf);
        Ok(sc)
    }

    /// The built-in thesis scenario.
    ///
    /// ```
    /// use armctl_scenario::Scenario;
    /// let out = Scenario::thesis().build()?.run()?;
    /// // The thesis's "0.65 s" to get below 0.05 rad, then a band of about 0.02 rad.
    /// assert!((out.metrics.settling_time_s["0.05"].unwrap() - 0.648).abs() < 1e-3);
    /// assert!((out.metrics.steady.max_error_norm_rad - 0.0216).abs() < 1e-4);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn thesis() -> Self {
        Self::from_toml(THESIS_TOML, "scenarios/thesis.toml").expect("the embedded scenario parses")
    }

    /// The scenario named `arg`: a file when one exists at that path (relative paths inside it resolve against
    /// its folder), else a built-in scenario of that name (`thesis`); see [`locate`].
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] naming the file, or listing the built-in names when neither exists.
    pub fn load(arg: &str) -> Result<Self, ScenarioError> {
        let src = locate(arg, None)?;
        let mut sc = Self::from_toml(&src.text, &src.label)?;
        sc.base_dir = src.dir;
        Ok(sc)
    }
}

/// serde reads a table selected by a `type` key (`[reference]`) whole before it knows the variant, so a bad key in
/// it is reported at the table's header. This finds the key: each key of the table is deserialized alone with `type`
/// (`probe` returns the error of such a one-key table, if any), and the first that reproduces the message is the
/// culprit. Returns the message rendered at that key (its value for a bad value, its name for an unknown one), as
/// `toml` renders positions; `None` when the error is not at the header of `table` or no key reproduces it.
fn locate_in_tagged_table(
    text: &str,
    err: &toml::de::Error,
    table: &str,
    probe: impl Fn(toml::Table) -> Option<String>,
) -> Option<String> {
    let span = err.span()?;
    let header = text.get(span.clone())?.trim();
    if header != format!("[{table}]") {
        return None;
    }
    let spans = toml::de::DeTable::parse(text).ok()?;
    let spans = spans.get_ref().get(table)?.get_ref().as_table()?;
    let values = text.parse::<toml::Table>().ok()?;
    let values = values.get(table)?.as_table()?;
    let tag = values.get("type");
    for (key, value) in spans.iter() {
        let key_name: &str = key.get_ref();
        let mut alone = toml::Table::new();
        if let Some(tag) = tag {
            alone.insert("type".into(), tag.clone());
        }
        alone.insert(key_name.into(), values.get(key_name)?.clone());
        let Some(message) = probe(alone) else {
            continue;
        };
        if message.trim() == err.message().trim() {
            let at = if message.starts_with("unknown field") {
                key.span()
            } else {
                value.span()
            };
            return Some(render_at(text, at, err.message()));
        }
    }
    None
}

/// `message` with the line of `text` that `span` starts in and a caret line under the span, in the layout of
/// `toml`'s own errors.
fn render_at(text: &str, span: std::ops::Range<usize>, message: &str) -> String {
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count();
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1);
    let content = text
        .split('\n')
        .nth(line)
        .unwrap_or("")
        .trim_end_matches('\r');
    let width = (span.end - span.start).clamp(1, content.len().saturating_sub(column).max(1));
    let number = (line + 1).to_string();
    let gutter = " ".repeat(number.len());
    format!(
        "TOML parse error at line {number}, column {}\n{gutter} |\n{number} | {content}\n{gutter} | {}{}\n{}\n",
        column + 1,
        " ".repeat(column),
        "^".repeat(width),
        message.trim_end()
    )
}

/// Longest scenario or sweep name (it becomes a folder name).
pub const MAX_NAME_LEN: usize = 100;

/// Checks a scenario or sweep name, which becomes the default output folder `out/<name>/`: 1 to
/// [`MAX_NAME_LEN`] characters from `A-Z a-z 0-9 _ - . +`, not starting with `.`, so that it can never leave `out/`
/// (no `/`, `\`, `..`, absolute paths, drive letters or control characters).
///
/// # Errors
/// The reason, quoting the name.
pub fn check_name(name: &str) -> Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '+');
    if name.is_empty() || name.len() > MAX_NAME_LEN {
        return Err(format!(
            "`{}` must have 1 to {MAX_NAME_LEN} characters",
            name.escape_debug()
        ));
    }
    if name.starts_with('.') || !name.chars().all(ok_char) {
        return Err(format!(
            "`{}` is used as a folder name: use letters, digits, `_`, `-`, `.` and `+` only, not starting with `.`",
            name.escape_debug()
        ));
    }
    Ok(())
}

/// A scenario's text and where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// The TOML text.
    pub text: String,
    /// The folder relative paths inside it resolve against (`None` for a built-in scenario).
    pub dir: Option<PathBuf>,
    /// How errors name it (the file's path, or "built-in scenario `thesis`").
    pub label: String,
}

/// The built-in scenario called `name`, if any.
pub fn builtin(name: &str) -> Option<&'static str> {
    BUILTIN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Finds the scenario `name`: the file `dir/name` (or `name` itself without `dir`) when it exists, else the
/// built-in scenario of that name. The one lookup every command and sweep file uses.
///
/// # Errors
/// [`ScenarioError::Parse`] when the file cannot be read, or when there is neither a file nor a built-in scenario
/// of that name (the message lists the built-in ones and says that paths are relative to `dir`).
pub fn locate(name: &str, dir: Option<&Path>) -> Result<Source, ScenarioError> {
    let candidate = dir.map_or_else(|| PathBuf::from(name), |d| d.join(name));
    if candidate.exists() {
        let text = armctl_dynamics::read_text(&candidate).map_err(|e| {
            ScenarioError::Parse(format!("cannot read `{}`: {e}", candidate.display()))
        })?;
        return Ok(Source {
            text,
            dir: candidate.parent().map(Path::to_path_buf),
            label: candidate.display().to_string(),
        });
    }
    if let Some(text) = builtin(name) {
        return Ok(Source {
            text: text.to_string(),
            dir: None,
            label: format!("built-in scenario `{name}`"),
        });
    }
    let names: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
    Err(ScenarioError::Parse(format!(
        "no scenario file `{}`{}, and no built-in scenario `{name}` (built-in: {})",
        candidate.display(),
        if dir.is_some() {
            " (paths are relative to the folder of the file that names them)"
        } else {
            ""
        },
        names.join(", ")
    )))
}
