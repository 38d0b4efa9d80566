use armctl_control::reference::{CircleParams, PlanarCircle};
use armctl_control::{ControlLaw, Controller, Gains};
use armctl_dynamics::planar2::{ElbowBranch, Planar2};
use armctl_sim::*;
use nalgebra::Vector2;
fn main() {
    let arm = Planar2::thesis();
    let r = PlanarCircle::new(arm.clone(), CircleParams{center:[0.2,0.2], radius:0.075, frequency_hz:2.0, phase:0.0, branch: ElbowBranch::ElbowDown}).unwrap();
    let gains = Gains::diagonal(&Vector2::new(800.0,600.0), &Vector2::new(140.0,120.0)).unwrap();
    for law in ControlLaw::ALL {
    let sys = ClosedLoop{plant:&arm, model:&arm, controller: Controller{law, gains}, reference:&r};
    let x0 = ArmState{q:Vector2::zeros(), v:Vector2::zeros()};
    let mut tight = Trajectory::default();
    let cfg_t = SimConfig{integrator: Integrator::Dopri5{rtol:1e-11, atol:1e-13, h_max: f64::INFINITY}, ..SimConfig::default()};
    let st = simulate(&sys, x0, &cfg_t, &mut tight).unwrap();
    for (name, integ) in [("dp 1e-6", Integrator::Dopri5{rtol:1e-6,atol:1e-8,h_max:f64::INFINITY}),("dp 1e-7", Integrator::Dopri5{rtol:1e-7,atol:1e-9,h_max:f64::INFINITY}),("dp 1e-8", Integrator::DEFAULT), ("rk4 1e-4", Integrator::Rk4{dt:1e-4}), ("rk4 2.5e-4", Integrator::Rk4{dt:2.5e-4})] {
        let cfg = SimConfig{integrator: integ, ..SimConfig::default()};
        let mut tr = Trajectory::default();
        let t0 = std::time::Instant::now();
        let s = simulate(&sys, x0, &cfg, &mut tr);
        let el = t0.elapsed();
        match s { Ok(s) => {
        let dev = tr.q.iter().zip(&tight.q).map(|(a,b)| (a-b).abs()).fold(0.0, f64::max);
        println!("{law} {name}: {:?} steps {} rej {} evals {} maxdev {:.2e}", el, s.ode.accepted, s.ode.rejected, s.ode.rhs_evals, dev);}
        Err(e) => println!("{law} {name}: {e}") }
    }
    let m = Metrics::compute(&tight, 0.6).unwrap();
    println!("tight steps {} : {}", st.ode.accepted, serde_json::to_string(&m).unwrap());
    }
}
