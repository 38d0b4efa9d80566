//! Scenario files (TOML): robot, reference, controller and gains, initial state, integrator and horizon.
//!
//! Every table rejects unknown keys; vector lengths are checked against the number of joints, and every error names
//! its key. The built-in thesis scenario is [`THESIS_TOML`]. A parsed [`Scenario`] is plain data that callers
//! may edit (command-line overrides) before [`Scenario::build`] turns it into a runnable [`Setup`].

use crate::closed_loop::{ArmState, ClosedLoop, ControlTiming, Integrator, SimConfig, SimStats};
use crate::metrics::{Metrics, DEFAULT_STEADY_FRACTION};
use crate::trajectory::Trajectory;
use crate::SimError;
use armctl_control::reference::{
    CircleParams, JointSetPoint, JointSinusoid, PlanarCircle, Quintic, Tabulated,
};
use armctl_control::{ControlError, ControlLaw, Controller, Gains, Reference};
use armctl_dynamics::model::urdf;
use armctl_dynamics::planar2::{ElbowBranch, Planar2, Planar2Params};
use armctl_dynamics::urdf_arm::UrdfArm;
use armctl_dynamics::{DynamicsError, MatN, VecN};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The thesis scenario (`scenarios/thesis.toml`), embedded in the binary.
pub const THESIS_TOML: &str = include_str!("../../../scenarios/thesis.toml");

/// Built-in scenarios by name: usable wherever a scenario file is expected.
pub const BUILTIN: &[(&str, &str)] = &[("thesis", THESIS_TOML)];

/// Errors of reading or building a scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The TOML does not parse or does not match the schema (the message names the key and line).
    #[error("{0}")]
    Parse(String),
    /// A key has an invalid value.
    #[error("`{key}`: {reason}")]
    Invalid {
        /// The key, as `table.key`.
        key: String,
        /// Why it is rejected.
        reason: String,
    },
    /// The robot model is invalid.
    #[error("robot: {0}")]
    Robot(#[from] DynamicsError),
    /// The controller or reference is invalid.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// A simulation setting is invalid.
    #[error(transparent)]
    Sim(#[from] SimError),
}

fn invalid(key: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
}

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
    /// Tool frame (URDF link name) for the tip columns; default the last link of the chain.
    pub tip: Option<String>,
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
    fn vec<const N: usize>(&self, key: &str) -> Result<VecN<N>, ScenarioError> {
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

    fn list(&self, key: &str, n: usize) -> Result<Vec<f64>, ScenarioError> {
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
    fn perturbation(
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
    /// `"dopri5"` (adaptive, default) or `"rk4"` (fixed step).
    pub integrator: String,
    /// Dormand-Prince relative tolerance.
    pub rtol: f64,
    /// Dormand-Prince absolute tolerance.
    pub atol: f64,
    /// Largest Dormand-Prince step (s); default unlimited.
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
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            t_end: 5.0,
            integrator: "dopri5".into(),
            rtol: 1e-5,
            atol: 1e-7,
            h_max: None,
            dt: 1e-4,
            record_dt: 1e-3,
            control_rate_hz: None,
            reference_table: true,
            reference_table_dt: 1e-3,
            steady_fraction: DEFAULT_STEADY_FRACTION,
            lyapunov_alpha: armctl_control::lyapunov::DEFAULT_ALPHA,
            blowup_limit: 1e6,
        }
    }
}

impl Scenario {
    /// Parses a scenario; `source` (a file name) prefixes the error message.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] with the key, line and column of the first problem.
    pub fn from_toml(text: &str, source: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse(format!("{source}: {e}")))
    }

    /// Reads and parses a scenario file; relative paths inside it resolve against its folder.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] naming the file when it cannot be read or parsed.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError::Parse(format!("cannot read `{}`: {e}", path.display())))?;
        let mut sc = Self::from_toml(&text, &path.display().to_string())?;
        sc.base_dir = path.parent().map(Path::to_path_buf);
        Ok(sc)
    }

    /// The built-in thesis scenario.
    pub fn thesis() -> Self {
        Self::from_toml(THESIS_TOML, "scenarios/thesis.toml").expect("the embedded scenario parses")
    }

    /// [`Scenario::build`], reusing the loop reference (for a Cartesian path: its inverse kinematics and table)
    /// built last on this thread when everything it depends on (reference, robot, horizon, table settings) is the
    /// same. Sweeps build thousands of scenarios that differ only in gains, initial states or effects; the result
    /// is identical to `build`.
    ///
    /// # Errors
    /// As [`Scenario::build`].
    pub fn build_reusing_references(&self) -> Result<Setup, ScenarioError> {
        struct Off;
        impl Drop for Off {
            fn drop(&mut self) {
                REUSE.with(|r| r.set(false));
            }
        }
        REUSE.with(|r| r.set(true));
        let _off = Off;
        self.build()
    }

    /// Resolves and validates everything into a runnable setup.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the key of the first invalid value.
    pub fn build(&self) -> Result<Setup, ScenarioError> {
        let default = match (&self.robot.urdf, &self.robot.dh) {
            (Some(_), _) => "urdf",
            (None, Some(_)) => "dh",
            (None, None) => "planar2",
        };
        match self.robot.model.as_deref().unwrap_or(default) {
            "planar2" => {
                for (key, set) in [
                    ("robot.urdf", self.robot.urdf.is_some()),
                    ("robot.dh", self.robot.dh.is_some()),
                    ("robot.tip", self.robot.tip.is_some()),
                    ("robot.gravity", self.robot.gravity.is_some()),
                ] {
                    if set {
                        return Err(invalid(key, "only for URDF robots (model = \"urdf\")"));
                    }
                }
                Ok(Setup::Planar2(self.build_planar2()?))
            }
            "urdf" | "dh" => self.build_urdf(),
            other => Err(invalid(
                "robot.model",
                format!("unknown model `{other}`; expected `planar2` or `urdf`"),
            )),
        }
    }

    fn build_urdf(&self) -> Result<Setup, ScenarioError> {
        let r = &self.robot;
        let (key, file) = match (&r.urdf, &r.dh) {
            (Some(_), Some(_)) => {
                return Err(invalid("robot.dh", "give either `urdf` or `dh`, not both"))
            }
            (Some(f), None) => ("robot.urdf", f),
            (None, Some(f)) => ("robot.dh", f),
            (None, None) => {
                return Err(invalid(
                    "robot.urdf",
                    "a general robot needs `urdf = \"robot.urdf\"` or `dh = \"table.toml\"`",
                ))
            }
        };
        let planar_keys = [
            ("robot.l1", r.l1.is_some()),
            ("robot.l2", r.l2.is_some()),
            ("robot.lc1", r.lc1.is_some()),
            ("robot.lc2", r.lc2.is_some()),
            ("robot.m1", r.m1.is_some()),
            ("robot.m2", r.m2.is_some()),
            ("robot.i1", r.i1.is_some()),
            ("robot.i2", r.i2.is_some()),
            ("robot.g", r.g.is_some()),
            ("robot.viscous", r.viscous.is_some()),
            ("robot.coulomb", r.coulomb.is_some()),
        ];
        if let Some((key, _)) = planar_keys.iter().find(|(_, set)| *set) {
            return Err(invalid(
                key,
                "planar2 parameters do not apply to a URDF robot (friction comes from <dynamics>)",
            ));
        }
        let path = match &self.base_dir {
            Some(dir) if Path::new(file).is_relative() => dir.join(file),
            _ => PathBuf::from(file),
        };
        let text = std::fs::read_to_string(&path)
            .map_err(|e| invalid(key, format!("cannot read `{}`: {e}", path.display())))?;
        let g = r.gravity.unwrap_or([0.0, 0.0, -9.81]);
        let g = nalgebra::Vector3::new(g[0], g[1], g[2]);
        let model = if key == "robot.dh" {
            armctl_dynamics::model::dh::parse(&text, g)
        } else {
            urdf::parse(&text, g)
        }
        .map_err(|e| invalid(key, format!("`{}`: {e}", path.display())))?;
        let smoothing = r.coulomb_smoothing.unwrap_or(0.0);
        let file_key = || format!("{key}|{:?}|{:016x}", self.robot, fnv1a(text.as_bytes()));
        macro_rules! arm {
            ($n:literal, $variant:ident) => {{
                let arm = UrdfArm::<$n>::new(model, r.tip.as_deref(), smoothing)?;
                let exact = |arm: &UrdfArm<$n>| match &self.reference {
                    ReferenceSection::CartesianCircle { .. } => self.ik_reference::<$n>(arm),
                    other => self.joint_reference::<$n>(other),
                };
                let estimate = match &self.effects.model_error {
                    Some(me) => {
                        let p = me.perturbation($n)?;
                        let m = armctl_dynamics::perturb::perturb_model(arm.model(), &p, arm.tip())
                            .map_err(|e| invalid("effects.model_error", e.to_string()))?;
                        Some(UrdfArm::<$n>::new(m, Some(arm.tip()), smoothing)?)
                    }
                    None => None,
                };
                let efforts: Vec<Option<f64>> =
                    arm.model().joints.iter().map(|j| j.effort).collect();
                let fx = self.effects::<$n>(&efforts)?;
                Ok(Setup::$variant(self.finish(
                    arm,
                    estimate,
                    |_: &UrdfArm<$n>| file_key(),
                    exact,
                    fx,
                )?))
            }};
        }
        match model.nv() {
            1 => arm!(1, Urdf1),
            2 => arm!(2, Urdf2),
            3 => arm!(3, Urdf3),
            4 => arm!(4, Urdf4),
            5 => arm!(5, Urdf5),
            6 => arm!(6, Urdf6),
            7 => arm!(7, Urdf7),
            n => Err(invalid(
                key,
                format!(
                    "`{}` has {n} moving joints; armctl runs arms with 1 to 7 for now",
                    path.display()
                ),
            )),
        }
    }

    fn build_planar2(&self) -> Result<ArmSetup<2, Planar2>, ScenarioError> {
        let r = &self.robot;
        let d = Planar2Params::default();
        let params = Planar2Params {
            l1: r.l1.unwrap_or(d.l1),
            l2: r.l2.unwrap_or(d.l2),
            lc1: r.lc1.unwrap_or(d.lc1),
            lc2: r.lc2.unwrap_or(d.lc2),
            m1: r.m1.unwrap_or(d.m1),
            m2: r.m2.unwrap_or(d.m2),
            i1: r.i1.unwrap_or(d.i1),
            i2: r.i2.unwrap_or(d.i2),
            g: r.g.unwrap_or(d.g),
            viscous: match &r.viscous {
                Some(v) => vec_n::<2>("robot.viscous", v)?.into(),
                None => d.viscous,
            },
            coulomb: match &r.coulomb {
                Some(v) => vec_n::<2>("robot.coulomb", v)?.into(),
                None => d.coulomb,
            },
            coulomb_smoothing: r.coulomb_smoothing.unwrap_or(d.coulomb_smoothing),
        };
        let estimate = match &self.effects.model_error {
            Some(me) => Some(Planar2::new(
                params
                    .perturbed(&me.perturbation(2)?)
                    .map_err(|e| invalid("effects.model_error", e.to_string()))?,
            )?),
            None => None,
        };
        let arm = Planar2::new(params)?;
        let exact = |arm: &Planar2| -> Result<Box<dyn Reference<2>>, ScenarioError> {
            Ok(match &self.reference {
                ReferenceSection::Circle {
                    center,
                    radius,
                    frequency_hz,
                    phase,
                    branch,
                } => Box::new(PlanarCircle::new(
                    arm.clone(),
                    CircleParams {
                        center: *center,
                        radius: *radius,
                        frequency_hz: *frequency_hz,
                        phase: *phase,
                        branch: *branch,
                    },
                )?),
                other => self.joint_reference::<2>(other)?,
            })
        };
        let fx = self.effects::<2>(&[None, None])?;
        let key = |arm: &Planar2| format!("planar2|{:?}", arm.params());
        self.finish(arm, estimate, key, exact, fx)
    }

    fn ik_reference<const N: usize>(
        &self,
        arm: &UrdfArm<N>,
    ) -> Result<Box<dyn Reference<N>>, ScenarioError> {
        let ReferenceSection::CartesianCircle {
            center,
            radius,
            frequency_hz,
            phase,
            axes,
            frame,
            node_dt,
            seed,
        } = &self.reference
        else {
            unreachable!("called for cartesian-circle references only");
        };
        let frame = frame.clone().unwrap_or_else(|| arm.tip().to_string());
        if arm.model().frame(&frame).is_none() {
            return Err(invalid(
                "reference.frame",
                format!("no frame `{frame}` in the robot"),
            ));
        }
        let seed = match (seed, &self.initial.q) {
            (Some(s), _) => vec_n::<N>("reference.seed", s)?,
            (None, Some(q)) => vec_n::<N>("initial.q", q)?,
            (None, None) => VecN::zeros(),
        };
        let dt = node_dt.unwrap_or(1e-3);
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(invalid(
                "reference.node_dt",
                format!("must be positive, got {dt}"),
            ));
        }
        let spec = armctl_control::reference::CircleSpec {
            center: *center,
            radius: *radius,
            frequency_hz: *frequency_hz,
            phase: *phase,
            axes: axes.unwrap_or([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        };
        let table = armctl_control::reference::circle_ik_table(
            arm.model(),
            &frame,
            &spec,
            self.simulation.t_end,
            dt,
            &seed,
        )?;
        Ok(Box::new(table))
    }

    fn joint_reference<const N: usize>(
        &self,
        section: &ReferenceSection,
    ) -> Result<Box<dyn Reference<N>>, ScenarioError> {
        Ok(match section {
            ReferenceSection::Circle { .. } => {
                return Err(invalid(
                    "reference.type",
                    "`circle` needs a planar 2-link robot (model = \"planar2\"); use `cartesian-circle` for URDF and DH robots",
                ))
            }
            ReferenceSection::CartesianCircle { .. } => {
                return Err(invalid(
                    "reference.type",
                    "`cartesian-circle` needs a URDF or DH robot; use `circle` for the closed-form arm",
                ))
            }
            ReferenceSection::SetPoint { q } => Box::new(JointSetPoint {
                target: vec_n::<N>("reference.q", q)?,
            }),
            ReferenceSection::Sinusoid {
                offset,
                amplitude,
                frequency_hz,
                phase,
            } => Box::new(JointSinusoid::new(
                vec_n::<N>("reference.offset", offset)?,
                vec_n::<N>("reference.amplitude", amplitude)?,
                vec_n::<N>("reference.frequency_hz", frequency_hz)?,
                match phase {
                    Some(p) => vec_n::<N>("reference.phase", p)?,
                    None => VecN::zeros(),
                },
            )?),
            ReferenceSection::Quintic {
                start,
                goal,
                t_start,
                duration,
            } => {
                let start = match (start, &self.initial.q) {
                    (Some(s), _) => vec_n::<N>("reference.start", s)?,
                    (None, Some(q)) => vec_n::<N>("initial.q", q)?,
                    (None, None) => VecN::zeros(),
                };
                Box::new(Quintic::new(
                    start,
                    vec_n::<N>("reference.goal", goal)?,
                    *t_start,
                    *duration,
                )?)
            }
        })
    }

    fn sim_config(&self) -> Result<SimConfig, ScenarioError> {
        let s = &self.simulation;
        let integrator = match s.integrator.as_str() {
            "dopri5" => Integrator::Dopri5 {
                rtol: s.rtol,
                atol: s.atol,
                h_max: s.h_max.unwrap_or(f64::INFINITY),
            },
            "rk4" => Integrator::Rk4 { dt: s.dt },
            other => {
                return Err(invalid(
                    "simulation.integrator",
                    format!("unknown integrator `{other}`; expected `dopri5` or `rk4`"),
                ))
            }
        };
        let timing = match s.control_rate_hz {
            None => ControlTiming::Continuous,
            Some(hz) if hz > 0.0 && hz.is_finite() => ControlTiming::Sampled { period: 1.0 / hz },
            Some(hz) => {
                return Err(invalid(
                    "simulation.control_rate_hz",
                    format!("must be positive, got {hz}"),
                ))
            }
        };
        if !(s.steady_fraction > 0.0 && s.steady_fraction <= 1.0) {
            return Err(invalid(
                "simulation.steady_fraction",
                format!("must be in (0, 1], got {}", s.steady_fraction),
            ));
        }
        let cfg = SimConfig {
            t_end: s.t_end,
            record_dt: s.record_dt,
            integrator,
            timing,
            blowup_limit: s.blowup_limit,
            lyapunov_alpha: s.lyapunov_alpha,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    fn effects<const N: usize>(
        &self,
        efforts: &[Option<f64>],
    ) -> Result<crate::effects::Effects<N>, ScenarioError> {
        use crate::effects::{
            Effects, Elasticity, Feedback, Friction, Saturation, Sensors, VelocitySource,
        };
        let e = &self.effects;
        let opt = |v: &Option<PerJoint>, key: &str| -> Result<Option<VecN<N>>, ScenarioError> {
            v.as_ref().map(|p| p.vec::<N>(key)).transpose()
        };
        let mut fx = Effects::<N> {
            seed: e.seed,
            ..Effects::default()
        };
        if let Some(s) = &e.saturation {
            let torque_limit = match &s.torque_limit {
                Some(p) => p.vec::<N>("effects.saturation.torque_limit")?,
                None => {
                    let mut v = VecN::<N>::zeros();
                    for j in 0..N {
                        v[j] = efforts.get(j).copied().flatten().ok_or_else(|| {
                            invalid(
                                "effects.saturation.torque_limit",
                                format!(
                                    "not given, and joint {} has no URDF <limit effort> to default to",
                                    j + 1
                                ),
                            )
                        })?;
                    }
                    v
                }
            };
            fx.saturation = Some(Saturation {
                torque_limit,
                rate_limit: opt(&s.rate_limit, "effects.saturation.rate_limit")?,
            });
        }
        if let Some(s) = &e.sensors {
            let velocity = match s.velocity.as_deref().unwrap_or("measured") {
                "measured" => {
                    if s.derivative_cutoff_hz.is_some() {
                        return Err(invalid(
                            "effects.sensors.derivative_cutoff_hz",
                            "only with velocity = \"dirty-derivative\"",
                        ));
                    }
                    VelocitySource::Measured
                }
                "dirty-derivative" => VelocitySource::DirtyDerivative {
                    cutoff_rad_s: std::f64::consts::TAU * s.derivative_cutoff_hz.unwrap_or(50.0),
                },
                other => {
                    return Err(invalid(
                        "effects.sensors.velocity",
                        format!(
                            "unknown source `{other}`; expected `measured` or `dirty-derivative`"
                        ),
                    ))
                }
            };
            fx.sensors = Sensors {
                counts_per_rev: opt(&s.counts_per_rev, "effects.sensors.counts_per_rev")?,
                q_noise_std: opt(&s.q_noise_std, "effects.sensors.q_noise_std")?
                    .unwrap_or_else(VecN::zeros),
                v_noise_std: opt(&s.v_noise_std, "effects.sensors.v_noise_std")?
                    .unwrap_or_else(VecN::zeros),
                delay_samples: s.delay_samples,
                velocity,
            };
        }
        if let Some(f) = &e.friction {
            let coulomb = opt(&f.coulomb, "effects.friction.coulomb")?.unwrap_or_else(VecN::zeros);
            fx.friction = Some(Friction {
                viscous: opt(&f.viscous, "effects.friction.viscous")?.unwrap_or_else(VecN::zeros),
                coulomb,
                stiction: opt(&f.stiction, "effects.friction.stiction")?.unwrap_or(coulomb),
                stribeck_velocity: f.stribeck_velocity.unwrap_or(0.01),
                smoothing: f.smoothing.unwrap_or(0.0),
            });
        }
        if let Some(el) = &e.elasticity {
            fx.elasticity = Some(Elasticity {
                stiffness: el.stiffness.vec::<N>("effects.elasticity.stiffness")?,
                motor_inertia: el
                    .motor_inertia
                    .vec::<N>("effects.elasticity.motor_inertia")?,
                feedback: match el.feedback.as_deref().unwrap_or("motor") {
                    "motor" => Feedback::Motor,
                    "link" => Feedback::Link,
                    other => {
                        return Err(invalid(
                            "effects.elasticity.feedback",
                            format!("unknown feedback `{other}`; expected `motor` or `link`"),
                        ))
                    }
                },
            });
        }
        if let Some(hz) = e.gravity_rate_hz {
            let Some(rate) = self.simulation.control_rate_hz else {
                return Err(invalid(
                    "effects.gravity_rate_hz",
                    "two-rate control needs `simulation.control_rate_hz` (the PD rate)",
                ));
            };
            let ratio = rate / hz;
            if !(hz > 0.0 && hz <= rate) || (ratio - ratio.round()).abs() > 1e-9 * ratio {
                return Err(invalid(
                    "effects.gravity_rate_hz",
                    format!("must divide control_rate_hz = {rate} Hz, got {hz} Hz"),
                ));
            }
            fx.gravity_divider = Some(ratio.round() as usize);
        }
        Ok(fx)
    }

    fn finish<const N: usize, D: armctl_dynamics::Dynamics<N>>(
        &self,
        plant: D,
        model: Option<D>,
        key: impl FnOnce(&D) -> String,
        exact: impl FnOnce(&D) -> Result<Box<dyn Reference<N>>, ScenarioError>,
        effects: crate::effects::Effects<N>,
    ) -> Result<ArmSetup<N, D>, ScenarioError> {
        let cfg = self.sim_config()?;
        effects.validate(&cfg.timing, self.controller.law)?;
        let key = || {
            format!(
                "{N}|{}|{:?}|{}|{}|{}",
                key(&plant),
                self.reference,
                cfg.t_end,
                self.simulation.reference_table,
                self.simulation.reference_table_dt
            )
        };
        let bundle = reuse_reference(key, || {
            let exact = exact(&plant)?;
            exact.validate(0.0, cfg.t_end)?;
            let start = exact.sample(0.0);
            let description = exact.describe();
            let reference = if self.simulation.reference_table && !exact.is_set_point() {
                LoopReference::Table(Tabulated::new(
                    exact,
                    0.0,
                    cfg.t_end,
                    self.simulation.reference_table_dt,
                )?)
            } else {
                LoopReference::Exact(exact)
            };
            Ok(std::sync::Arc::new(ReferenceBundle {
                reference: std::sync::Arc::new(reference),
                tip_ref: Default::default(),
                start,
                description,
            }))
        })?;
        let gains = Gains::new(
            mat_n::<N>("controller.kp", &self.controller.kp)?,
            mat_n::<N>("controller.kd", &self.controller.kd)?,
        )?;
        let x0 = if self.initial.on_reference {
            if self.initial.q.is_some() || self.initial.v.is_some() {
                return Err(invalid(
                    "initial.on_reference",
                    "cannot be combined with `initial.q` or `initial.v`",
                ));
            }
            let r = bundle.start;
            ArmState { q: r.q, v: r.v }
        } else {
            ArmState {
                q: match &self.initial.q {
                    Some(q) => vec_n::<N>("initial.q", q)?,
                    None => VecN::zeros(),
                },
                v: match &self.initial.v {
                    Some(v) => vec_n::<N>("initial.v", v)?,
                    None => VecN::zeros(),
                },
            }
        };
        Ok(ArmSetup {
            name: self.name.clone(),
            description: self.description.clone(),
            reference_description: bundle.description.clone(),
            plant,
            model,
            controller: Controller {
                law: self.controller.law,
                gains,
            },
            reference: bundle.reference.clone(),
            tip_ref: bundle.tip_ref.clone(),
            x0,
            cfg,
            steady_fraction: self.simulation.steady_fraction,
            effects,
        })
    }
}

fn vec_n<const N: usize>(key: &str, v: &[f64]) -> Result<VecN<N>, ScenarioError> {
    if v.len() != N {
        return Err(invalid(
            key,
            format!("expected {N} entries (one per joint), got {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid(key, format!("entry {} is not finite", i + 1)));
    }
    Ok(VecN::from_column_slice(v))
}

fn mat_n<const N: usize>(key: &str, g: &GainSpec) -> Result<MatN<N>, ScenarioError> {
    match g {
        GainSpec::Diagonal(d) => Ok(MatN::from_diagonal(&vec_n::<N>(key, d)?)),
        GainSpec::Full(rows) => {
            if rows.len() != N || rows.iter().any(|r| r.len() != N) {
                return Err(invalid(
                    key,
                    format!("expected a {N} x {N} matrix (a list of {N} rows of {N})"),
                ));
            }
            let flat: Vec<f64> = rows.iter().flatten().copied().collect();
            if flat.iter().any(|x| !x.is_finite()) {
                return Err(invalid(key, "entries must be finite"));
            }
            Ok(MatN::from_row_slice(&flat))
        }
    }
}

/// The reference as the loop sees it: a concrete type, so that the table's interpolation inlines into the
/// right-hand side.
pub enum LoopReference<const N: usize> {
    /// Tabulated (quintic Hermite between exact nodes).
    Table(Tabulated<N>),
    /// Evaluated exactly at every call.
    Exact(Box<dyn Reference<N>>),
}

impl<const N: usize> LoopReference<N> {
    /// The exact reference behind the loop's one (a table built from solved nodes is its own best description).
    pub fn exact(&self) -> &dyn Reference<N> {
        match self {
            LoopReference::Table(t) => t.inner().unwrap_or(t),
            LoopReference::Exact(e) => e.as_ref(),
        }
    }
}

impl<const N: usize> Reference<N> for LoopReference<N> {
    #[inline]
    fn sample(&self, t: f64) -> armctl_control::RefSample<N> {
        match self {
            LoopReference::Table(r) => r.sample(t),
            LoopReference::Exact(r) => r.sample(t),
        }
    }

    fn is_set_point(&self) -> bool {
        match self {
            LoopReference::Table(r) => r.is_set_point(),
            LoopReference::Exact(r) => r.is_set_point(),
        }
    }

    fn describe(&self) -> String {
        match self {
            LoopReference::Table(r) => r.describe(),
            LoopReference::Exact(r) => r.describe(),
        }
    }

    fn validate(&self, t0: f64, t1: f64) -> Result<(), ControlError> {
        match self {
            LoopReference::Table(r) => r.validate(t0, t1),
            LoopReference::Exact(r) => r.validate(t0, t1),
        }
    }

    fn period(&self) -> Option<f64> {
        match self {
            LoopReference::Table(r) => r.period(),
            LoopReference::Exact(r) => r.period(),
        }
    }
}

/// The loop reference of a setup with what `finish` needs from the exact one.
struct ReferenceBundle<const N: usize> {
    reference: std::sync::Arc<LoopReference<N>>,
    tip_ref: std::sync::Arc<TipRefCache>,
    start: armctl_control::RefSample<N>,
    description: String,
}

thread_local! {
    /// Whether [`Scenario::build_reusing_references`] is running on this thread.
    static REUSE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    /// The last reference built on this thread with reuse on, by key.
    static LAST_REFERENCE: std::cell::RefCell<Option<(String, Box<dyn std::any::Any>)>> =
        const { std::cell::RefCell::new(None) };
}

/// Builds the reference bundle with `make`, or, inside [`Scenario::build_reusing_references`], returns the one built
/// last on this thread when `key` (everything the reference depends on) is the same.
fn reuse_reference<const N: usize>(
    key: impl FnOnce() -> String,
    make: impl FnOnce() -> Result<std::sync::Arc<ReferenceBundle<N>>, ScenarioError>,
) -> Result<std::sync::Arc<ReferenceBundle<N>>, ScenarioError> {
    if !REUSE.with(|r| r.get()) {
        return make();
    }
    let key = key();
    let hit = LAST_REFERENCE.with(|c| {
        c.borrow().as_ref().and_then(|(k, b)| {
            (*k == key)
                .then(|| {
                    b.downcast_ref::<std::sync::Arc<ReferenceBundle<N>>>()
                        .cloned()
                })
                .flatten()
        })
    });
    if let Some(b) = hit {
        return Ok(b);
    }
    let b = make()?;
    LAST_REFERENCE.with(|c| *c.borrow_mut() = Some((key, Box::new(b.clone()))));
    Ok(b)
}

/// FNV-1a over bytes (a file's identity in a cache key, a sweep's fingerprint).
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A stick figure of an arm: points (world frame) and the parent of each (`None`: the base).
pub type Skeleton = (Vec<[f64; 3]>, Vec<Option<usize>>);

/// A runnable scenario, by robot type (the joint count is fixed at compile time inside).
// Built once per run and never moved in a hot path: the size difference between variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Setup {
    /// The closed-form planar 2-link arm.
    Planar2(ArmSetup<2, Planar2>),
    /// A URDF arm with 1 joint.
    Urdf1(ArmSetup<1, UrdfArm<1>>),
    /// A URDF arm with 2 joints.
    Urdf2(ArmSetup<2, UrdfArm<2>>),
    /// A URDF arm with 3 joints.
    Urdf3(ArmSetup<3, UrdfArm<3>>),
    /// A URDF arm with 4 joints.
    Urdf4(ArmSetup<4, UrdfArm<4>>),
    /// A URDF arm with 5 joints.
    Urdf5(ArmSetup<5, UrdfArm<5>>),
    /// A URDF arm with 6 joints.
    Urdf6(ArmSetup<6, UrdfArm<6>>),
    /// A URDF arm with 7 joints.
    Urdf7(ArmSetup<7, UrdfArm<7>>),
}

/// Runs `$body` with `$s` bound to the inner `ArmSetup` of any `Setup` variant.
macro_rules! each_setup {
    ($setup:expr, $s:ident => $body:expr) => {
        match $setup {
            Setup::Planar2($s) => $body,
            Setup::Urdf1($s) => $body,
            Setup::Urdf2($s) => $body,
            Setup::Urdf3($s) => $body,
            Setup::Urdf4($s) => $body,
            Setup::Urdf5($s) => $body,
            Setup::Urdf6($s) => $body,
            Setup::Urdf7($s) => $body,
        }
    };
}

/// Everything one run needs.
pub struct ArmSetup<const N: usize, D: armctl_dynamics::Dynamics<N>> {
    /// Scenario name.
    pub name: String,
    /// Scenario description.
    pub description: String,
    /// The exact reference's description.
    pub reference_description: String,
    /// The simulated arm.
    pub plant: D,
    /// The controller's model of the arm; `None`: the plant itself (an exact model).
    pub model: Option<D>,
    /// Control law and gains.
    pub controller: Controller<N>,
    /// The reference used in the loop (tabulated unless disabled).
    pub reference: std::sync::Arc<LoopReference<N>>,
    /// Initial state.
    pub x0: ArmState<N>,
    /// Simulation settings.
    pub cfg: SimConfig,
    /// Steady window fraction for the metrics.
    pub steady_fraction: f64,
    /// Real-world effects (none by default).
    pub effects: crate::effects::Effects<N>,
    /// `FK(q_d)` on the record grid, filled by the first complete run (shared by setups with the same reference).
    tip_ref: std::sync::Arc<TipRefCache>,
}

/// `FK(q_d)` on a record grid (keyed by the bits of `record_dt`), written once.
type TipRefCache = std::sync::OnceLock<(u64, Vec<[f64; 3]>)>;

impl<const N: usize, D: armctl_dynamics::Dynamics<N>> ArmSetup<N, D> {
    /// Runs the simulation into `out` (its allocation is reused).
    ///
    /// # Errors
    /// Any [`SimError`] of [`simulate`].
    pub fn simulate_into(&self, out: &mut Trajectory) -> Result<SimStats, SimError> {
        self.simulate_into_with(out, true)
    }

    /// [`ArmSetup::simulate_into`] without the reference tip path of earlier runs: what one cold run costs (the
    /// benchmark entry point).
    ///
    /// # Errors
    /// Any [`SimError`] of [`simulate`].
    pub fn simulate_into_cold(&self, out: &mut Trajectory) -> Result<SimStats, SimError> {
        self.simulate_into_with(out, false)
    }

    fn simulate_into_with(&self, out: &mut Trajectory, reuse: bool) -> Result<SimStats, SimError> {
        let sys = ClosedLoop {
            plant: &self.plant,
            model: self.model.as_ref().unwrap_or(&self.plant),
            controller: self.controller,
            reference: &*self.reference,
        };
        let key = self.cfg.record_dt.to_bits();
        let cached = self
            .tip_ref
            .get()
            .filter(|(k, _)| reuse && *k == key)
            .map(|(_, v)| v.as_slice());
        let stats = crate::effects::simulate_with_effects_and(
            &sys,
            &self.effects,
            self.x0,
            &self.cfg,
            out,
            cached,
        )?;
        if reuse && self.tip_ref.get().is_none() {
            // The first complete run fills the cache (one allocation per setup, never per run).
            let _ = self.tip_ref.set((key, out.tip_ref.clone()));
        }
        Ok(stats)
    }
}

/// The result of one run, independent of the joint count.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// The recorded samples.
    pub trajectory: Trajectory,
    /// Metrics of the run.
    pub metrics: Metrics,
    /// Solver counters.
    pub stats: SimStats,
    /// What was run.
    pub info: RunInfo,
}

/// A description of a run, for reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunInfo {
    /// Scenario name.
    pub scenario: String,
    /// Robot model name.
    pub robot: String,
    /// Reference description.
    pub reference: String,
    /// Control law name.
    pub controller: String,
    /// The law as a formula.
    pub law: String,
    /// `Kp`, row by row.
    pub kp: Vec<Vec<f64>>,
    /// `Kd`, row by row.
    pub kd: Vec<Vec<f64>>,
    /// Integrator and tolerances.
    pub integrator: String,
    /// Control timing.
    pub control: String,
    /// Horizon (s).
    pub t_end: f64,
    /// Initial `q`.
    pub q0: Vec<f64>,
    /// Initial `q'`.
    pub v0: Vec<f64>,
    /// The effects that are on, one line each (empty: an ideal loop).
    pub effects: Vec<String>,
}

fn rows<const N: usize>(m: &MatN<N>) -> Vec<Vec<f64>> {
    (0..N)
        .map(|i| (0..N).map(|j| m[(i, j)]).collect())
        .collect()
}

impl Setup {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        each_setup!(self, s => s.x0.q.len())
    }

    /// The closed-form 2-link arm, when that is the robot.
    pub fn planar2(&self) -> Option<&Planar2> {
        match self {
            Setup::Planar2(s) => Some(&s.plant),
            _ => None,
        }
    }

    /// Simulates into `out` and returns the solver counters (the benchmark entry point: no metrics, no I/O).
    ///
    /// # Errors
    /// Any [`SimError`].
    pub fn simulate_into(&self, out: &mut Trajectory) -> Result<SimStats, SimError> {
        each_setup!(self, s => s.simulate_into(out))
    }

    /// Simulates into `out` as one cold run: no reference tip path reused from earlier runs of this setup (see
    /// [`ArmSetup::simulate_into_cold`]).
    ///
    /// # Errors
    /// Any [`SimError`].
    pub fn simulate_into_cold(&self, out: &mut Trajectory) -> Result<SimStats, SimError> {
        each_setup!(self, s => s.simulate_into_cold(out))
    }

    /// Runs the scenario and computes its metrics.
    ///
    /// # Errors
    /// Any [`SimError`].
    pub fn run(&self) -> Result<RunOutput, SimError> {
        let mut trajectory = Trajectory::default();
        let stats = self.simulate_into(&mut trajectory)?;
        let metrics = self
            .metrics_of(&trajectory)
            .expect("a successful run records at least one sample");
        Ok(RunOutput {
            trajectory,
            metrics,
            stats,
            info: self.info(),
        })
    }

    /// A stick figure of the arm at `q` (one entry per joint): points (world frame; the planar arm in the y-z
    /// plane) and each point's parent index, for drawing. `None` when `q` has the wrong length.
    pub fn skeleton(&self, q: &[f64]) -> Option<Skeleton> {
        if q.len() != self.dof() {
            return None;
        }
        Some(match self {
            Setup::Planar2(s) => {
                let tr = armctl_dynamics::planar2::Trig::new(&nalgebra::Vector2::new(q[0], q[1]));
                let (e, t) = s.plant.forward_kinematics_from(&tr);
                (
                    vec![[0.0; 3], [0.0, e[0], e[1]], [0.0, t[0], t[1]]],
                    vec![None, Some(0), Some(1)],
                )
            }
            Setup::Urdf1(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf2(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf3(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf4(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf5(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf6(s) => urdf_skeleton(&s.plant, q),
            Setup::Urdf7(s) => urdf_skeleton(&s.plant, q),
        })
    }

    /// The metrics of a trajectory this setup recorded (steady window, time saturated); `None` when it is empty.
    pub fn metrics_of(&self, trajectory: &Trajectory) -> Option<Metrics> {
        let hold = crate::metrics::default_hold(self.reference_period(), self.config().t_end);
        Metrics::compute(trajectory, self.steady_fraction(), hold)
    }

    /// The period of the loop's reference, if periodic.
    pub fn reference_period(&self) -> Option<f64> {
        each_setup!(self, s => armctl_control::Reference::period(&*s.reference))
    }

    /// Fraction of the horizon used for steady-state metrics.
    pub fn steady_fraction(&self) -> f64 {
        each_setup!(self, s => s.steady_fraction)
    }

    /// The simulation settings.
    pub fn config(&self) -> &SimConfig {
        each_setup!(self, s => &s.cfg)
    }

    /// A description of the run.
    pub fn info(&self) -> RunInfo {
        each_setup!(self, s => info_of(s))
    }
}

fn urdf_skeleton<const N: usize>(arm: &UrdfArm<N>, q: &[f64]) -> Skeleton {
    let mut ws = armctl_dynamics::Dynamics::workspace(arm);
    (
        arm.skeleton(&mut ws, &VecN::<N>::from_column_slice(q)),
        arm.skeleton_parents(),
    )
}

fn info_of<const N: usize, D: armctl_dynamics::Dynamics<N>>(s: &ArmSetup<N, D>) -> RunInfo {
    RunInfo {
        scenario: s.name.clone(),
        robot: s.plant.name().to_string(),
        reference: s.reference_description.clone(),
        controller: s.controller.law.name().to_string(),
        law: s.controller.law.formula().to_string(),
        kp: rows(&s.controller.gains.kp),
        kd: rows(&s.controller.gains.kd),
        integrator: match s.cfg.integrator {
            Integrator::Dopri5 { rtol, atol, h_max } => {
                if h_max.is_finite() {
                    format!("dopri5 (rtol {rtol:e}, atol {atol:e}, h_max {h_max:e} s)")
                } else {
                    format!("dopri5 (rtol {rtol:e}, atol {atol:e})")
                }
            }
            Integrator::Rk4 { dt } => format!("rk4 (dt {dt:e} s)"),
        },
        control: match s.cfg.timing {
            ControlTiming::Continuous => "continuous".into(),
            ControlTiming::Sampled { period } => {
                format!("sampled at {} Hz, zero-order hold", 1.0 / period)
            }
        },
        t_end: s.cfg.t_end,
        q0: s.x0.q.iter().copied().collect(),
        v0: s.x0.v.iter().copied().collect(),
        effects: s.effects.describe(s.model.is_some()),
    }
}
