//! The runnable scenario: [`Setup`] by robot type, each an [`ArmSetup`] with the joint count fixed at compile time,
//! and [`Setup::visit`], the one dispatch point over them.

use crate::cache::GridCache;
use armctl_control::reference::Tabulated;
use armctl_control::{ControlError, Controller, Reference};
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::urdf_arm::UrdfArm;
use armctl_dynamics::{Dynamics, MatN, VecN};
use armctl_sim::closed_loop::{ArmState, ClosedLoop, ControlTiming, SimConfig, SimStats};
use armctl_sim::metrics::Metrics;
use armctl_sim::trajectory::Trajectory;
use armctl_sim::SimError;
use serde::Serialize;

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

/// A stick figure of an arm: points (world frame) and the parent of each (`None`: the base).
pub type Skeleton = armctl_dynamics::StickFigure;

/// What to do with a setup of any robot type and joint count: [`Setup::visit`] calls [`ArmVisitor::arm`] with the
/// concrete [`ArmSetup`] inside. The one place that dispatches over the variants of [`Setup`].
pub trait ArmVisitor: Sized {
    /// What the visit returns.
    type Output;
    /// Visits the setup of an `N`-joint arm with model type `D`.
    fn arm<const N: usize, D: Dynamics<N>>(self, s: &ArmSetup<N, D>) -> Self::Output;
    /// Visits the closed-form 2-link arm, for analyses with closed-form constants; by default as any arm.
    fn planar2(self, s: &ArmSetup<2, Planar2>) -> Self::Output {
        self.arm(s)
    }
}

/// Runs `$body` with `$s` bound to the inner `ArmSetup` of any `Setup` variant: the match behind
/// [`Setup::visit`] and the few methods of `Setup` that need no visitor type.
macro_rules! with_dof {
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
            Setup::Urdf8($s) => $body,
            Setup::Urdf9($s) => $body,
            Setup::Urdf10($s) => $body,
            Setup::Urdf11($s) => $body,
            Setup::Urdf12($s) => $body,
            Setup::Urdf13($s) => $body,
            Setup::Urdf14($s) => $body,
            Setup::Urdf15($s) => $body,
            Setup::Urdf16($s) => $body,
            Setup::Urdf17($s) => $body,
            Setup::Urdf18($s) => $body,
            Setup::Urdf19($s) => $body,
            Setup::Urdf20($s) => $body,
        }
    };
}

/// The largest joint count of a general (URDF or DH) arm that simulation, control, `certify`, `tune`,
/// `check-model` and sweeps run: each count from 1 to this one is its own [`Setup`] variant, compiled for that
/// size (static `nalgebra` vectors and matrices, no allocation in the step loop). Larger trees load and run in
/// the dynamics algorithms ([`armctl_dynamics::model`]), which take any size.
pub const MAX_JOINTS: usize = 20;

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
    /// A URDF arm with 8 joints.
    Urdf8(ArmSetup<8, UrdfArm<8>>),
    /// A URDF arm with 9 joints.
    Urdf9(ArmSetup<9, UrdfArm<9>>),
    /// A URDF arm with 10 joints.
    Urdf10(ArmSetup<10, UrdfArm<10>>),
    /// A URDF arm with 11 joints.
    Urdf11(ArmSetup<11, UrdfArm<11>>),
    /// A URDF arm with 12 joints.
    Urdf12(ArmSetup<12, UrdfArm<12>>),
    /// A URDF arm with 13 joints.
    Urdf13(ArmSetup<13, UrdfArm<13>>),
    /// A URDF arm with 14 joints.
    Urdf14(ArmSetup<14, UrdfArm<14>>),
    /// A URDF arm with 15 joints.
    Urdf15(ArmSetup<15, UrdfArm<15>>),
    /// A URDF arm with 16 joints.
    Urdf16(ArmSetup<16, UrdfArm<16>>),
    /// A URDF arm with 17 joints.
    Urdf17(ArmSetup<17, UrdfArm<17>>),
    /// A URDF arm with 18 joints.
    Urdf18(ArmSetup<18, UrdfArm<18>>),
    /// A URDF arm with 19 joints.
    Urdf19(ArmSetup<19, UrdfArm<19>>),
    /// A URDF arm with 20 joints.
    Urdf20(ArmSetup<20, UrdfArm<20>>),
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
    /// The sticking band of exact-sign Coulomb friction (rad/s; 0: off), see [`armctl_sim::stick`].
    pub stick_velocity: f64,
    /// Real-world effects (none by default).
    pub effects: armctl_sim::effects::Effects<N>,
    /// The reference and `FK(q_d)` on the record grid, filled after the first complete run and shared by the setups
    /// built from one cached reference (`None` without a [`crate::BuildCache`]: every run computes its own).
    pub(crate) grid: Option<std::sync::Arc<GridCache<N>>>,
    /// Progress and stop controls of the runs of this setup (`None`: unwatched; see [`armctl_sim::watch`]).
    pub watch: Option<std::sync::Arc<armctl_sim::Watch>>,
    /// Whether the runs of this setup may record on the helper thread while they integrate
    /// ([`armctl_sim::RunOptions::parallel_recording`]; same trajectory to the bit). Off unless asked for: for a
    /// lone run on a machine with a free core, not for a sweep's runs.
    pub parallel_recording: bool,
}

impl<const N: usize, D: armctl_dynamics::Dynamics<N>> ArmSetup<N, D> {
    /// Runs the simulation into `out` (its allocation is reused). A setup built through a
    /// [`crate::BuildCache`] reads the reference and `FK(q_d)` on the record grid from the first complete run of
    /// its reference instead of recomputing them ([`armctl_sim::ReferenceGrid`]); without one, every run is cold.
    ///
    /// # Errors
    /// Any [`SimError`] of the engine.
    pub fn simulate_into(&self, out: &mut Trajectory) -> Result<SimStats, SimError> {
        let sys = ClosedLoop::with_model(
            &self.plant,
            self.model.as_ref().unwrap_or(&self.plant),
            self.controller,
            &*self.reference,
        )
        .with_stick_velocity(self.stick_velocity);
        let cached = self.grid.as_ref().and_then(|c| c.get());
        let stats = armctl_sim::effects::simulate_with_effects_recorded(
            &sys,
            &self.effects,
            self.x0,
            &self.cfg,
            out,
            cached,
            armctl_sim::RunOptions {
                watch: self.watch.as_deref(),
                parallel_recording: self.parallel_recording,
            },
        )
        .map_err(|e| self.explain_chatter(e))?;
        if let Some(c) = &self.grid {
            if c.get().is_none() {
                // The first complete run fills the cache (one allocation per reference, never per run).
                let _ = c.set(armctl_sim::ReferenceGrid::from_run(&*self.reference, out));
            }
        }
        Ok(stats)
    }
}

impl<const N: usize, D: armctl_dynamics::Dynamics<N>> ArmSetup<N, D> {
    /// An integrator failure on a plant with exact-sign Coulomb friction (the robot's or the `[effects]` one) and
    /// the sticking band off becomes [`SimError::CoulombChatter`], naming the joints and the smoothing key; any
    /// other error is returned as it is.
    fn explain_chatter(&self, e: SimError) -> SimError {
        let SimError::Ode(source) = e else {
            return e;
        };
        if self.stick_velocity > 0.0 {
            // With the band on, a joint at rest sticks: the failure has another cause.
            return SimError::Ode(source);
        }
        let names = self.plant.joint_names();
        let listed = |coulomb: &VecN<N>| {
            let joints: Vec<String> = (0..N)
                .filter(|&j| coulomb[j] != 0.0)
                .map(|j| {
                    names
                        .get(j)
                        .cloned()
                        .unwrap_or_else(|| format!("{}", j + 1))
                })
                .collect();
            (!joints.is_empty()).then(|| joints.join(", "))
        };
        let robot = self.plant.joint_friction();
        let from_robot = (robot.smoothing == 0.0)
            .then(|| listed(&robot.coulomb))
            .flatten();
        let from_effects = self
            .effects
            .friction
            .as_ref()
            .filter(|f| f.smoothing == 0.0)
            .and_then(|f| listed(&(f.coulomb + f.stiction)));
        match (from_robot, from_effects) {
            (Some(joints), _) => SimError::CoulombChatter {
                source,
                joints,
                key: "robot.coulomb_smoothing".into(),
            },
            (None, Some(joints)) => SimError::CoulombChatter {
                source,
                joints,
                key: "effects.friction.smoothing".into(),
            },
            (None, None) => SimError::Ode(source),
        }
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
    /// Each coordinate's unit: `rad` (revolute) or `m` (prismatic); torques are then N m or N.
    pub joint_units: Vec<&'static str>,
}

fn rows<const N: usize>(m: &MatN<N>) -> Vec<Vec<f64>> {
    (0..N)
        .map(|i| (0..N).map(|j| m[(i, j)]).collect())
        .collect()
}

impl Setup {
    /// The effort limit of each joint from the robot file (`<limit effort>`; `None` where absent, and for the
    /// closed-form arm), and whether the run models torque saturation.
    pub fn effort_limits(&self) -> (Vec<Option<f64>>, bool) {
        with_dof!(self, s => {
            let limits = match s.plant.tree() {
                Some((m, _)) => m.coordinate_joints().map(|j| j.effort).collect(),
                None => vec![None; s.x0.q.len()],
            };
            (limits, s.effects.saturation.is_some())
        })
    }

    /// The control rate (Hz) of sampled control; `None` for continuous control.
    pub fn control_rate_hz(&self) -> Option<f64> {
        with_dof!(self, s => match s.cfg.timing {
            armctl_sim::closed_loop::ControlTiming::Sampled { period } => Some(1.0 / period),
            _ => None,
        })
    }

    /// The import warnings of the robot file (inconsistent inertias, mimic tags on fixed joints, ...); empty for
    /// the closed-form arm.
    pub fn model_warnings(&self) -> &[String] {
        with_dof!(self, s => s.plant.tree().map_or(&[][..], |(m, _)| &m.warnings))
    }

    /// Calls `v.arm(s)` with the concrete setup `s` inside.
    pub fn visit<V: ArmVisitor>(&self, v: V) -> V::Output {
        match self {
            Setup::Planar2(s) => v.planar2(s),
            other => with_dof!(other, s => v.arm(s)),
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        with_dof!(self, s => s.x0.q.len())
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
        with_dof!(self, s => s.simulate_into(out))
    }

    /// Hands `watch` to every later run of this setup: the runs report their progress to it and stop (with
    /// [`SimError::Stopped`]) when it is stopped or its deadline passes.
    pub fn set_watch(&mut self, watch: std::sync::Arc<armctl_sim::Watch>) {
        with_dof!(self, s => s.watch = Some(watch))
    }

    /// Lets every later run of this setup record on the process's helper thread while it integrates (`on`), or
    /// not: the same trajectory to the bit, sooner when a core is free ([`armctl_sim::helper`]). For lone runs;
    /// a sweep's runs keep every core busy already.
    pub fn set_parallel_recording(&mut self, on: bool) {
        with_dof!(self, s => s.parallel_recording = on)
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

    /// A stick figure of the arm at `q` (one entry per joint), for drawing (see
    /// [`Dynamics::stick_figure`]); `None` when `q` has the wrong length.
    pub fn skeleton(&self, q: &[f64]) -> Option<Skeleton> {
        (q.len() == self.dof()).then(|| {
            with_dof!(self, s => {
                let mut ws = s.plant.workspace();
                s.plant.stick_figure(&mut ws, &VecN::from_column_slice(q))
            })
        })
    }

    /// The metrics of a trajectory this setup recorded (steady window, time saturated); `None` when it is empty.
    pub fn metrics_of(&self, trajectory: &Trajectory) -> Option<Metrics> {
        let hold = armctl_sim::metrics::default_hold(self.reference_period(), self.config().t_end);
        Metrics::compute(trajectory, self.steady_fraction(), hold)
    }

    /// The period of the loop's reference, if periodic.
    pub fn reference_period(&self) -> Option<f64> {
        with_dof!(self, s => armctl_control::Reference::period(&*s.reference))
    }

    /// Fraction of the horizon used for steady-state metrics.
    pub fn steady_fraction(&self) -> f64 {
        with_dof!(self, s => s.steady_fraction)
    }

    /// The simulation settings.
    pub fn config(&self) -> &SimConfig {
        with_dof!(self, s => &s.cfg)
    }

    /// A description of the run.
    pub fn info(&self) -> RunInfo {
        with_dof!(self, s => info_of(s))
    }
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
        integrator: s.cfg.integrator.describe(),
        control: match s.cfg.timing {
            ControlTiming::Continuous => "continuous".into(),
            ControlTiming::Sampled { period } => {
                format!("sampled at {} Hz, zero-order hold", 1.0 / period)
            }
        },
        joint_units: s
            .plant
            .joint_kinds()
            .iter()
            .map(|k| match k {
                armctl_dynamics::JointType::Revolute => "rad",
                armctl_dynamics::JointType::Prismatic => "m",
            })
            .collect(),
        t_end: s.cfg.t_end,
        q0: s.x0.q.iter().copied().collect(),
        v0: s.x0.v.iter().copied().collect(),
        effects: {
            let mut e = s.effects.describe(s.model.is_some());
            let stick = armctl_sim::stick::Stick::of(&s.plant, s.stick_velocity);
            let effect_exact = s.effects.exact_friction();
            if stick.can_stick(effect_exact) {
                e.push(format!(
                    "exact-sign Coulomb friction: joints slower than {} rad/s stick (simulation.stick_velocity)",
                    s.stick_velocity
                ));
            } else if effect_exact || stick.plant_exact() {
                e.push(
                    "exact-sign Coulomb friction without sticking (simulation.stick_velocity = 0)"
                        .into(),
                );
            }
            e
        },
    }
}
