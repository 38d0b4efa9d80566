//! Building a runnable [`Setup`] from a [`Scenario`]: every key validated (lengths against the joint count, SPD
//! gains, physical parameters, reachability of the reference over the horizon), every error naming its key.

use crate::budget::{self, Budget};
use crate::cache::{BuildCache, ReferenceBundle, ReferenceKey};
use crate::schema::{GainSpec, PerJoint, ReferenceSection, Scenario};
use crate::setup::{ArmSetup, LoopReference, Setup};
use crate::{fnv1a, invalid, ScenarioError};
use armctl_control::reference::{
    CircleParams, JointSetPoint, JointSinusoid, PlanarCircle, Quintic, Tabulated,
};
use armctl_control::{Controller, Gains, Reference};
use armctl_dynamics::model::urdf;
use armctl_dynamics::planar2::{Planar2, Planar2Params, MAX_GRAVITY};
use armctl_dynamics::urdf_arm::UrdfArm;
use armctl_dynamics::value_text;
use armctl_dynamics::{MatN, VecN};
use armctl_sim::closed_loop::{ArmState, ControlTiming, Integrator, SimConfig};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The most frames a `cartesian-circle` reference moves at once (`frame` and `[[reference.also]]`): each adds three
/// rows to every node's inverse-kinematics problem.
pub const MAX_CIRCLE_FRAMES: usize = 8;

/// The plane of a `cartesian-circle` (and of each `[[reference.also]]` circle) when `axes` is not given: x-z.
const DEFAULT_CIRCLE_AXES: [[f64; 3]; 2] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];

impl Scenario {
    /// [`Scenario::build`], sharing the loop reference (for a Cartesian path: its inverse kinematics and table)
    /// with the last build through `cache` when everything it depends on ([`ReferenceKey`]) is the same, and
    /// `FK(q_d)` on the record grid with the runs of those setups. Sweeps build thousands of scenarios that differ
    /// only in gains, initial states or effects; the results are identical to `build`.
    ///
    /// # Errors
    /// As [`Scenario::build`].
    pub fn build_with(&self, cache: &mut BuildCache) -> Result<Setup, ScenarioError> {
        self.build_in(Some(cache))
    }

    /// Resolves and validates everything into a runnable setup.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the key of the first invalid value.
    pub fn build(&self) -> Result<Setup, ScenarioError> {
        self.build_in(None)
    }

    fn build_in(&self, cache: Option<&mut BuildCache>) -> Result<Setup, ScenarioError> {
        self.check_reference_budget()?;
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
                    ("robot.mimic", self.robot.mimic.is_some()),
                    ("robot.strict_inertia", self.robot.strict_inertia.is_some()),
                    ("robot.gravity", self.robot.gravity.is_some()),
                ] {
                    if set {
                        return Err(invalid(key, "only for URDF robots (model = \"urdf\")"));
                    }
                }
                Ok(Setup::Planar2(self.build_planar2(cache)?))
            }
            "urdf" | "dh" => self.build_urdf(cache),
            other => Err(invalid(
                "robot.model",
                format!("unknown model `{other}`; expected `planar2` or `urdf`"),
            )),
        }
    }

    fn build_urdf(&self, cache: Option<&mut BuildCache>) -> Result<Setup, ScenarioError> {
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
        let text = armctl_dynamics::read_text(&path).map_err(|e| {
            let hint = match &self.base_dir {
                Some(dir) if Path::new(file).is_relative() => format!(
                    " (a relative `{key}` is resolved against the scenario file's folder `{}`; copy the robot \
                     file along or give an absolute path)",
                    dir.display()
                ),
                None if Path::new(file).is_relative() => {
                    " (a relative path is resolved against the current folder here)".to_string()
                }
                _ => String::new(),
            };
            invalid(key, format!("cannot read `{}`: {e}{hint}", path.display()))
        })?;
        let g = r.gravity.unwrap_or(armctl_dynamics::GRAVITY_Z_UP.into());
        let g = nalgebra::Vector3::new(g[0], g[1], g[2]);
        if !(g.iter().all(|x| x.is_finite()) && g.norm() <= MAX_GRAVITY) {
            return Err(invalid(
                "robot.gravity",
                format!(
                    "must be 3 finite numbers of magnitude at most {MAX_GRAVITY} m/s^2 (Earth: [0, 0, -9.81]), got \
                     [{}, {}, {}]",
                    value_text(g[0]),
                    value_text(g[1]),
                    value_text(g[2])
                ),
            ));
        }
        let model = if key == "robot.dh" {
            for (k, set) in [
                ("robot.mimic", r.mimic.is_some()),
                ("robot.strict_inertia", r.strict_inertia.is_some()),
            ] {
                if set {
                    return Err(invalid(k, "only for URDF robots (a DH table has no mimic joints or inertia tensors to check)"));
                }
            }
            armctl_dynamics::model::dh::parse(&text, g)
        } else {
            let mimic = urdf::MimicMode::parse(r.mimic.as_deref().unwrap_or("coupled"))
                .map_err(|e| invalid("robot.mimic", e.to_string()))?;
            let opts = urdf::UrdfOptions {
                strict_inertia: r.strict_inertia.unwrap_or(false),
                mimic,
            };
            urdf::parse_with(&text, g, &opts)
        }
        .map_err(|e| invalid(key, format!("`{}`: {e}", path.display())))?;
        let smoothing = r.coulomb_smoothing.unwrap_or(0.0);
        let file_hash = fnv1a(text.as_bytes());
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
                    arm.model().coordinate_joints().map(|j| j.effort).collect();
                let fx = self.effects::<$n>(&efforts)?;
                Ok(Setup::$variant(self.finish(
                    arm,
                    estimate,
                    Some(file_hash),
                    exact,
                    fx,
                    cache,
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
            8 => arm!(8, Urdf8),
            9 => arm!(9, Urdf9),
            10 => arm!(10, Urdf10),
            11 => arm!(11, Urdf11),
            12 => arm!(12, Urdf12),
            13 => arm!(13, Urdf13),
            14 => arm!(14, Urdf14),
            15 => arm!(15, Urdf15),
            16 => arm!(16, Urdf16),
            17 => arm!(17, Urdf17),
            18 => arm!(18, Urdf18),
            19 => arm!(19, Urdf19),
            20 => arm!(20, Urdf20),
            _ => Err(too_many_joints(key, &path, &model)),
        }
    }

    fn build_planar2(
        &self,
        cache: Option<&mut BuildCache>,
    ) -> Result<ArmSetup<2, Planar2>, ScenarioError> {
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
        let arm = Planar2::new(params.clone())?;
        let estimate = match &self.effects.model_error {
            Some(me) => {
                let perturbed = params
                    .perturbed(&me.perturbation(2)?)
                    .map_err(|e| invalid("effects.model_error", e.to_string()))?;
                Some(Planar2::new(perturbed).map_err(|e| model_error_key(&e))?)
            }
            None => None,
        };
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
        self.finish(arm, estimate, None, exact, fx, cache)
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
            also,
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
            axes: axes.unwrap_or(DEFAULT_CIRCLE_AXES),
        };
        if also.len() >= MAX_CIRCLE_FRAMES {
            return Err(invalid(
                "reference.also",
                format!(
                    "{} frames on circles; at most {MAX_CIRCLE_FRAMES} (the one of `frame` included)",
                    also.len() + 1
                ),
            ));
        }
        let mut tasks = vec![(frame.as_str(), spec)];
        for (k, c) in also.iter().enumerate() {
            let c_spec = armctl_control::reference::CircleSpec {
                center: c.center,
                radius: c.radius,
                frequency_hz: c.frequency_hz,
                phase: c.phase,
                axes: c.axes.unwrap_or(DEFAULT_CIRCLE_AXES),
            };
            // Checked here so that the error names this circle's key, not the first circle's.
            c_spec.check().map_err(|e| match e {
                armctl_control::ControlError::Parameter { name, reason } => {
                    invalid(&format!("reference.also[{k}].{name}"), reason)
                }
                other => other.into(),
            })?;
            if arm.model().frame(&c.frame).is_none() {
                return Err(invalid(
                    &format!("reference.also[{k}].frame"),
                    format!("no frame `{}` in the robot", c.frame),
                ));
            }
            if tasks.iter().any(|(f, _)| *f == c.frame) {
                return Err(invalid(
                    &format!("reference.also[{k}].frame"),
                    format!("`{}` already follows a circle", c.frame),
                ));
            }
            tasks.push((c.frame.as_str(), c_spec));
        }
        let table = armctl_control::reference::circles_ik_table(
            arm.model(),
            &tasks,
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
            "bdf" => Integrator::Bdf {
                rtol: s.rtol,
                atol: s.atol,
                h_max: s.h_max.unwrap_or(f64::INFINITY),
            },
            "radau" => Integrator::Radau {
                rtol: s.rtol,
                atol: s.atol,
                h_max: s.h_max.unwrap_or(f64::INFINITY),
            },
            "auto" => Integrator::Auto {
                rtol: s.rtol,
                atol: s.atol,
                h_max: s.h_max.unwrap_or(f64::INFINITY),
            },
            "rk4" => Integrator::Rk4 { dt: s.dt },
            other => {
                return Err(invalid(
                    "simulation.integrator",
                    format!(
                        "unknown integrator `{other}`; expected `auto`, `dopri5`, `bdf`, `radau` or `rk4`"
                    ),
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
        if !(s.stick_velocity >= 0.0 && s.stick_velocity.is_finite()) {
            return Err(invalid(
                "simulation.stick_velocity",
                format!("must be finite and >= 0, got {}", s.stick_velocity),
            ));
        }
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
        // Sizes the settings make, each against its budget before anything is allocated.
        let b = self.budget()?;
        b.check(
            "simulation.record_dt",
            "recorded samples",
            s.t_end / s.record_dt,
            budget::SAMPLES,
        )?;
        if let Integrator::Rk4 { dt } = integrator {
            b.check("simulation.dt", "RK4 steps", s.t_end / dt, budget::STEPS)?;
        }
        if let Some(hz) = s.control_rate_hz {
            b.check(
                "simulation.control_rate_hz",
                "control updates",
                s.t_end * hz,
                budget::CONTROL_UPDATES,
            )?;
        }
        if s.reference_table {
            b.check(
                "simulation.reference_table_dt",
                "reference table nodes",
                s.t_end / s.reference_table_dt,
                budget::TABLE_NODES,
            )?;
        }
        Ok(cfg)
    }

    /// The reference's sizes against the budget: a circle's turns over the horizon, a Cartesian path's IK nodes.
    fn check_reference_budget(&self) -> Result<(), ScenarioError> {
        let b = self.budget()?;
        let t_end = self.simulation.t_end;
        if !(t_end > 0.0 && t_end.is_finite()) {
            // `simulation.t_end` itself is reported by the simulation settings' check.
            return Ok(());
        }
        match &self.reference {
            ReferenceSection::Circle { frequency_hz, .. } => b.check(
                "reference.frequency_hz",
                "turns over the horizon",
                frequency_hz.abs() * t_end,
                budget::TURNS,
            ),
            ReferenceSection::CartesianCircle {
                frequency_hz,
                node_dt,
                also,
                ..
            } => {
                b.check(
                    "reference.frequency_hz",
                    "turns over the horizon",
                    frequency_hz.abs() * t_end,
                    budget::TURNS,
                )?;
                for (k, c) in also.iter().enumerate() {
                    b.check(
                        &format!("reference.also[{k}].frequency_hz"),
                        "turns over the horizon",
                        c.frequency_hz.abs() * t_end,
                        budget::TURNS,
                    )?;
                }
                let dt = node_dt.unwrap_or(1e-3);
                if !(dt > 0.0 && dt.is_finite()) {
                    return Err(invalid(
                        "reference.node_dt",
                        format!("must be positive, got {dt}"),
                    ));
                }
                b.check(
                    "reference.node_dt",
                    "inverse-kinematics nodes",
                    t_end / dt,
                    budget::IK_NODES,
                )
            }
            _ => Ok(()),
        }
    }

    /// The budget of this scenario (`simulation.budget_scale`).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for a scale that is not positive and finite.
    pub fn budget(&self) -> Result<Budget, ScenarioError> {
        Budget::new(self.simulation.budget_scale)
    }

    fn effects<const N: usize>(
        &self,
        efforts: &[Option<f64>],
    ) -> Result<armctl_sim::effects::Effects<N>, ScenarioError> {
        use armctl_sim::effects::{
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
            let counts_per_rev = opt(&s.counts_per_rev, "effects.sensors.counts_per_rev")?;
            if let Some(c) = counts_per_rev
                .iter()
                .flatten()
                .find(|c| !(**c >= 1.0 && **c <= 1e12))
            {
                return Err(invalid(
                    "effects.sensors.counts_per_rev",
                    format!("an encoder has 1 to 1e12 counts per revolution, got {c}"),
                ));
            }
            fx.sensors = Sensors {
                counts_per_rev,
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
            let samples = rate * self.simulation.t_end;
            if ratio.round() > samples.max(1.0) {
                return Err(invalid(
                    "effects.gravity_rate_hz",
                    format!(
                        "{} Hz refreshes the gravity term less than once over the {} s run (at least {} Hz)",
                        value_text(hz),
                        self.simulation.t_end,
                        value_text(rate / samples.max(1.0).floor())
                    ),
                ));
            }
            fx.gravity_divider = Some(ratio.round() as usize);
        }
        Ok(fx)
    }

    #[allow(clippy::too_many_arguments)]
    fn finish<const N: usize, D: armctl_dynamics::Dynamics<N>>(
        &self,
        plant: D,
        model: Option<D>,
        robot_file: Option<u64>,
        exact: impl FnOnce(&D) -> Result<Box<dyn Reference<N>>, ScenarioError>,
        effects: armctl_sim::effects::Effects<N>,
        cache: Option<&mut BuildCache>,
    ) -> Result<ArmSetup<N, D>, ScenarioError> {
        let cfg = self.sim_config()?;
        effects.validate(&cfg.timing, self.controller.law)?;
        let make = |shared: bool| -> Result<Arc<ReferenceBundle<N>>, ScenarioError> {
            let exact = exact(&plant)?;
            exact.validate(0.0, cfg.t_end)?;
            let start = exact.sample(0.0);
            let description = exact.describe();
            let reference = if self.simulation.reference_table && !exact.is_set_point() {
                LoopReference::Table(
                    Tabulated::new(exact, 0.0, cfg.t_end, self.simulation.reference_table_dt)
                        .map_err(|e| match e {
                            armctl_control::ControlError::Parameter { name, reason }
                                if name == "max_spacing" =>
                            {
                                invalid("simulation.reference_table_dt", reason)
                            }
                            armctl_control::ControlError::Parameter { name, reason }
                                if name == "t1" =>
                            {
                                invalid("simulation.t_end", reason)
                            }
                            other => other.into(),
                        })?,
                )
            } else {
                LoopReference::Exact(exact)
            };
            Ok(Arc::new(ReferenceBundle {
                reference: Arc::new(reference),
                grid: shared.then(Default::default),
                start,
                description,
            }))
        };
        let bundle = match cache {
            Some(cache) => cache.bundle(
                ReferenceKey {
                    dof: N,
                    robot: self.robot.clone(),
                    robot_file,
                    reference: self.reference.clone(),
                    t_end: cfg.t_end,
                    table: self.simulation.reference_table,
                    table_dt: self.simulation.reference_table_dt,
                    initial_q: match &self.reference {
                        ReferenceSection::Quintic { start: None, .. }
                        | ReferenceSection::CartesianCircle { seed: None, .. } => {
                            self.initial.q.clone()
                        }
                        _ => None,
                    },
                },
                || make(true),
            )?,
            None => make(false)?,
        };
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
            grid: bundle.grid.clone(),
            watch: None,
            parallel_recording: false,
            x0,
            cfg,
            steady_fraction: self.simulation.steady_fraction,
            stick_velocity: self.simulation.stick_velocity,
            effects,
        })
    }
}

/// The error for a robot with more independent joints than [`crate::setup::MAX_JOINTS`]: what it has, what runs.
fn too_many_joints(key: &str, path: &Path, model: &armctl_dynamics::model::Model) -> ScenarioError {
    invalid(
        key,
        format!(
            "`{}` has {} independent joints{}; simulation, control, certify and sweeps run arms with 1 to {} (the \
             joint counts compiled in; a dynamic-size path above them is not built yet); `armctl dynamics`, \
             `inspect` and `bench dynamics` take any number",
            path.display(),
            model.nv(),
            if model.has_mimic() {
                format!(" ({} moving, mimic joints coupled)", model.nbodies())
            } else {
                String::new()
            },
            crate::setup::MAX_JOINTS
        ),
    )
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

/// A perturbed planar model that is invalid, blamed on the `[effects.model_error]` key that made it so.
fn model_error_key(e: &armctl_dynamics::DynamicsError) -> ScenarioError {
    let name = match e {
        armctl_dynamics::DynamicsError::InvalidParameter { name, .. } => name.as_str(),
        _ => "",
    };
    let key = match name {
        "l1" | "l2" => "effects.model_error.length",
        "lc1" | "lc2" => "effects.model_error.com",
        "m1" | "m2" => "effects.model_error.mass",
        "i1" | "i2" => "effects.model_error.inertia",
        _ => "effects.model_error",
    };
    invalid(
        key,
        format!("the controller's perturbed model is invalid: {e}"),
    )
}
