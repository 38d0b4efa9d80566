use armctl_control::reference::{CircleParams, PlanarCircle};
use armctl_control::{ControlLaw, Controller, Gains};
use armctl_dynamics::planar2::{ElbowBranch, Planar2};
use armctl_sim::*;
use nalgebra::Vector2;
fn main() {
    let arm = Planar2::thesis();
    let r0 = PlanarCircle::new(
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
    let r = armctl_control::reference::Tabulated::new(Box::new(r0), 0.0, 5.0, 1e-3).unwrap();
    let gains = Gains::diagonal(&Vector2::new(800.0, 600.0), &Vector2::new(140.0, 120.0)).unwrap();
    let sys = ClosedLoop {
        plant: &arm,
        model: &arm,
        controller: Controller {
            law: ControlLaw::PdGravityTracking,
            gains,
        },
        reference: &r,
    };
    let x0 = ArmState {
        q: Vector2::zeros(),
        v: Vector2::zeros(),
    };
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let cfg = SimConfig {
        integrator: if args[0] > 0.0 {
            Integrator::Dopri5 {
                rtol: args[0],
                atol: args[1],
                h_max: f64::INFINITY,
            }
        } else {
            Integrator::Rk4 { dt: args[1] }
        },
        record_dt: args.get(2).copied().unwrap_or(1e-3),
        ..SimConfig::default()
    };
    let tight_cfg = SimConfig {
        integrator: Integrator::Dopri5 {
            rtol: 1e-11,
            atol: 1e-13,
            h_max: f64::INFINITY,
        },
        ..SimConfig::default()
    };
    let mut tight = Trajectory::default();
    simulate(&sys, x0, &tight_cfg, &mut tight).unwrap();
    let mut tr = Trajectory::default();
    let t0 = std::time::Instant::now();
    let n: u32 = std::env::var("RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    for _ in 0..n {
        simulate(&sys, x0, &cfg, &mut tr).unwrap();
    }
    let st = simulate(&sys, x0, &cfg, &mut tr).unwrap();
    let dev = if tr.len() != tight.len() {
        0.0
    } else {
        tr.q.iter()
            .zip(&tight.q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    };
    println!(
        "{:?} per run; steps {} evals {} dev {:.2e}",
        t0.elapsed() / n,
        st.ode.accepted,
        st.ode.rhs_evals,
        dev
    );
}
