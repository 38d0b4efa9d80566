//! Criterion benchmarks: one group per algorithm, one entry per robot (planar2 as URDF, UR5, Panda), on seeded
//! random states; plus the closed-form planar2 for comparison.

use armctl_dynamics::algorithms::aba::{aba, forward_dynamics_cholesky};
use armctl_dynamics::algorithms::coriolis::coriolis_matrix;
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian_at;
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::{urdf, Data, Model};
use armctl_dynamics::planar2::Planar2;
use armctl_dynamics::Dynamics;
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use std::hint::black_box;

fn robot(name: &str) -> Model {
    let path = format!(
        "{}/../../assets/urdf/{name}.urdf",
        env!("CARGO_MANIFEST_DIR")
    );
    urdf::parse(
        &std::fs::read_to_string(path).unwrap(),
        Vector3::new(0.0, 0.0, -9.81),
    )
    .unwrap()
}

fn states(n: usize) -> Vec<[Vec<f64>; 3]> {
    armctl_dynamics::sampling::benchmark_states(n, 64, 7)
}

fn benches(c: &mut Criterion) {
    let robots: Vec<(&str, Model)> = ["planar2", "ur5", "panda", "dual_panda"]
        .iter()
        .map(|r| (*r, robot(r)))
        .collect();
    macro_rules! group {
        ($name:literal, |$m:ident, $d:ident, $s:ident, $tip:ident| $body:expr) => {{
            let mut g = c.benchmark_group($name);
            for (rname, $m) in &robots {
                let mut $d = Data::new($m);
                let all = states($m.nv());
                let $tip = $m.frames.last().unwrap().name.clone();
                let mut k = 0;
                g.bench_function(*rname, |b| {
                    b.iter(|| {
                        k = (k + 1) % all.len();
                        let $s = &all[k];
                        black_box($body)
                    })
                });
            }
            g.finish();
        }};
    }
    group!("rnea", |m, d, s, _tip| rnea(m, &mut d, &s[0], &s[1], &s[2])
        .unwrap()[0]);
    group!("crba", |m, d, s, _tip| crba(m, &mut d, &s[0]).unwrap()[0]);
    group!("aba", |m, d, s, _tip| aba(m, &mut d, &s[0], &s[1], &s[2])
        .unwrap()[0]);
    // Forward dynamics the other way: nle, CRBA, then a Cholesky solve (what the plant of a URDF simulation uses).
    group!("fd_cholesky", |m, d, s, _tip| forward_dynamics_cholesky(
        m, &mut d, &s[0], &s[1], &s[2]
    )
    .unwrap()[0]);
    group!("gravity", |m, d, s, _tip| gravity(m, &mut d, &s[0])
        .unwrap()[0]);
    group!("nle", |m, d, s, _tip| nonlinear_effects(
        m, &mut d, &s[0], &s[1]
    )
    .unwrap()[0]);
    group!("coriolis", |m, d, s, _tip| coriolis_matrix(
        m, &mut d, &s[0], &s[1]
    )
    .unwrap()[0]);
    group!("jacobian", |m, d, s, tip| {
        frame_jacobian_at(m, &mut d, &s[0], &tip).unwrap()[0]
    });
    // The closed form, with a new q at every call (so that its trigonometry cache never hits).
    let arm = Planar2::thesis();
    let mut ws = arm.workspace();
    let v = Vector2::new(0.5, -1.0);
    let mut t = 0.0f64;
    c.bench_function("planar2_closed_form/forward_dynamics", |b| {
        b.iter(|| {
            t += 1e-3;
            let q = Vector2::new(0.3 + t, 1.2 - t);
            black_box(arm.forward_dynamics(&mut ws, black_box(&q), &v, &v))
        })
    });
}

criterion_group! {
    name = dynamics;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(dynamics);
