//! Criterion benchmarks of the thesis scenario: one right-hand-side evaluation, one RK4 step, one
//! Dormand-Prince run of the whole 5 s scenario (default settings), and the same with the exact reference.

use armctl_control::reference::{CircleParams, PlanarCircle};
use armctl_control::{ControlLaw, Controller, Gains, Reference};
use armctl_dynamics::planar2::{ElbowBranch, Planar2};
use armctl_dynamics::Dynamics;
use armctl_scenario::Scenario;
use armctl_sim::ode::{rk4_step, OdeSystem};
use armctl_sim::{ArmState, Trajectory};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector2;
use std::hint::black_box;

/// The closed-loop right-hand side of the thesis scenario, written out as the simulator evaluates it.
struct Rhs<'a> {
    arm: &'a Planar2,
    ws: <Planar2 as Dynamics<2>>::Workspace,
    controller: Controller<2>,
    reference: &'a dyn Reference<2>,
}

impl OdeSystem<ArmState<2>> for Rhs<'_> {
    fn derivative(&mut self, t: f64, x: &ArmState<2>) -> ArmState<2> {
        let r = self.reference.sample(t);
        let tau = self
            .controller
            .torque(self.arm, &mut self.ws, &x.q, &x.v, &r);
        ArmState {
            q: x.v,
            v: self.arm.forward_dynamics(&mut self.ws, &x.q, &x.v, &tau),
        }
    }
}

fn benches(c: &mut Criterion) {
    let arm = Planar2::thesis();
    let circle = PlanarCircle::new(
        arm.clone(),
        CircleParams {
            center: [0.2, 0.2],
            radius: 0.075,
            frequency_hz: 2.0,
            phase: 0.0,
            branch: ElbowBranch::ElbowDown,
        },
    )
    .unwrap();
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let controller = Controller {
        law: ControlLaw::PdGravityTracking,
        gains,
    };
    let mut rhs = Rhs {
        arm: &arm,
        ws: arm.workspace(),
        controller,
        reference: &circle,
    };
    let x = ArmState {
        q: Vector2::new(0.4, 1.3),
        v: Vector2::new(0.5, -2.0),
    };
    let mut t = 0.0;
    c.bench_function("thesis/rhs_eval_exact_reference", |b| {
        b.iter(|| {
            t += 1.37e-4;
            black_box(rhs.derivative(black_box(t), black_box(&x)))
        })
    });
    c.bench_function("thesis/rk4_step_exact_reference", |b| {
        b.iter(|| {
            t += 1.37e-4;
            black_box(rk4_step(&mut rhs, black_box(t), black_box(&x), 1e-4))
        })
    });
    c.bench_function("thesis/reference_circle_exact", |b| {
        b.iter(|| {
            t += 1.37e-4;
            black_box(circle.sample(black_box(t)))
        })
    });
    // Built without a cache: every run is cold.
    let setup = Scenario::thesis().build().unwrap();
    let mut traj = Trajectory::default();
    setup.simulate_into(&mut traj).unwrap();
    c.bench_function("thesis/run_5s_default", |b| {
        b.iter(|| black_box(setup.simulate_into(&mut traj).unwrap()))
    });
    let mut exact = Scenario::thesis();
    exact.simulation.reference_table = false;
    let exact = exact.build().unwrap();
    c.bench_function("thesis/run_5s_exact_reference", |b| {
        b.iter(|| black_box(exact.simulate_into(&mut traj).unwrap()))
    });
}

criterion_group! {
    name = sim;
    config = Criterion::default().sample_size(50);
    targets = benches
}
criterion_main!(sim);
