//! armctl-scenario: the configuration layer over the simulation engine (`armctl-sim`).
//!
//! * [`schema`]: scenario files (TOML) as plain data: robot, reference, controller and gains, initial state,
//!   integrator and horizon, effects. Every table rejects unknown keys. [`Scenario::load`] finds a file or a
//!   built-in scenario by name.
//! * [`budget`]: the stated limits on every size a scenario derives from its values.
//! * [`build`]: [`Scenario::build`] validates every key (lengths against the joint count, SPD gains, physical
//!   parameters, reachability of the reference over the horizon) and returns a runnable [`Setup`]; every error
//!   names its key. [`Scenario::build_with`] shares the loop reference of earlier builds through a [`BuildCache`].
//! * [`setup`]: [`Setup`], the runnable scenario by robot type with the joint count fixed at compile time inside,
//!   and [`Setup::visit`], the one dispatch point over it.
//! * [`cache`]: [`BuildCache`], the reference reuse of sweeps, keyed by everything the reference depends on.
//! * [`sweep`]: sweep files (axes over key paths, grids and random draws, run ids, seeds, shards) and the typed
//!   results table ([`sweep::SweepTable`]) that journals, assembly, manifests, figures and Parquet all read.
// `!(x > 0.0)` is the NaN-rejecting form of `x <= 0.0`, used on purpose in input checks; joint loops index
// several arrays at once.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

pub mod budget;
pub mod build;
pub mod cache;
pub mod schema;
pub mod setup;
pub mod sweep;

pub use cache::BuildCache;
pub use schema::{
    ControllerSection, EffectsSection, ElasticitySection, FrameCircle, FrictionSection, GainSpec,
    InitialSection, ModelErrorSection, PerJoint, ReferenceSection, RobotSection, SaturationSection,
    Scenario, SensorsSection, SimulationSection, BUILTIN, THESIS_TOML,
};
pub use setup::{
    ArmSetup, ArmVisitor, LoopReference, RunInfo, RunOutput, Setup, Skeleton, MAX_JOINTS,
};

use armctl_control::ControlError;
use armctl_dynamics::DynamicsError;
use armctl_sim::SimError;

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
    /// The controller or reference is invalid (parameter errors become [`ScenarioError::Invalid`] with their
    /// scenario key).
    #[error(transparent)]
    Control(ControlError),
    /// A simulation setting is invalid.
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl From<ControlError> for ScenarioError {
    /// Names the scenario key of a rejected parameter: a gain's `controller.kp` / `controller.kd`, a reference
    /// parameter's `reference.<name>` (the reference table's spacing and horizon are mapped where the table is
    /// built).
    fn from(e: ControlError) -> Self {
        match e {
            ControlError::Gain { name, reason } => invalid(
                &format!("controller.{}", name.to_lowercase()),
                format!("must be symmetric positive definite: {reason}"),
            ),
            ControlError::Parameter { name, reason } if name == "parameters" => {
                invalid("reference", reason)
            }
            ControlError::Parameter { name, reason } if name == "model" => invalid("robot", reason),
            ControlError::Parameter { name, reason } => {
                invalid(&format!("reference.{name}"), reason)
            }
            other => ScenarioError::Control(other),
        }
    }
}

pub(crate) fn invalid(key: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_string(),
        reason: reason.into(),
    }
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
