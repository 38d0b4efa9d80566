//! armctl against dynibo, one criterion group per algorithm x robot (`rnea/panda`, ...), each with the functions
//! `armctl` and `dynibo`, on the seeded states of the library (the same ones the Pinocchio timing program uses).
//! dynibo has no Coriolis matrix, so that group has armctl alone; its `nle` is one inverse-dynamics pass with zero
//! joint acceleration (what Pinocchio's `nonLinearEffects` computes).

use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::coriolis_matrix;
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian_at;
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::Data;
use armctl_peer_bench::{model, states, urdf_path, ROBOTS, STATES};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    for (name, tip) in ROBOTS {
        let m = model(name);
        let n = m.nv();
        let all = states(n);
        let zeros = vec![0.0; n];
        let mut d = Data::new(&m);
        let peer = dynibo::RobotModel::from_urdf(urdf_path(name)).expect("dynibo loads the URDF");
        let mut r = peer.robot();
        assert_eq!(r.joint_count(), n, "{name}: joint count");
        let link = r.link_id(tip).expect("tip link");
        let mut out = vec![0.0; n];
        let mut mat = vec![0.0; n * n];
        let mut jac = vec![0.0; 6 * n];
        let mut k = 0usize;
        let mut next = || {
            k = (k + 1) % STATES;
            k
        };
        macro_rules! group {
            ($alg:literal, |$s:ident| $ours:expr $(, $theirs:expr)?) => {{
                let mut g = c.benchmark_group(format!("{}/{}", $alg, name));
                g.bench_function("armctl", |b| {
                    b.iter(|| {
                        let $s = &all[next()];
                        black_box($ours)
                    })
                });
                $(
                    let mut theirs = $theirs;
                    g.bench_function("dynibo", |b| {
                        b.iter(|| {
                            let $s = &all[next()];
                            black_box(theirs($s))
                        })
                    });
                )?
                g.finish();
            }};
        }
        group!(
            "rnea",
            |s| rnea(&m, &mut d, &s[0], &s[1], &s[2]).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.inverse_dynamics(&s[0], &s[1], &s[2], &[], &mut out)
                    .unwrap();
                out[0]
            }
        );
        group!(
            "crba",
            |s| crba(&m, &mut d, &s[0]).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.mass_matrix(&s[0], &mut mat).unwrap();
                mat[0]
            }
        );
        group!(
            "aba",
            |s| aba(&m, &mut d, &s[0], &s[1], &s[2]).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.forward_dynamics(&s[0], &s[1], &s[2], &[], &mut out)
                    .unwrap();
                out[0]
            }
        );
        group!(
            "gravity",
            |s| gravity(&m, &mut d, &s[0]).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.gravity(&s[0], &[], &mut out).unwrap();
                out[0]
            }
        );
        group!(
            "nle",
            |s| nonlinear_effects(&m, &mut d, &s[0], &s[1]).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.inverse_dynamics(&s[0], &s[1], &zeros, &[], &mut out)
                    .unwrap();
                out[0]
            }
        );
        group!("coriolis", |s| coriolis_matrix(&m, &mut d, &s[0], &s[1])
            .unwrap()[0]);
        group!(
            "jacobian",
            |s| frame_jacobian_at(&m, &mut d, &s[0], tip).unwrap()[0],
            |s: &[Vec<f64>; 3]| {
                r.jacobian(&s[0], link, &mut jac).unwrap();
                jac[0]
            }
        );
    }
}

criterion_group! {
    name = peers;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(peers);
