//! Dynamics of a URDF robot from Rust: parse the bundled UR5, then M(q), G(q), inverse dynamics (RNEA) and forward
//! dynamics (ABA) at one state, with one preallocated workspace (`Data`) reused by every call.
//!
//! `cargo run --release -p armctl-dynamics --example urdf_dynamics`

// An example is a program: it prints (the crate's library code never does).
#![allow(clippy::print_stdout)]

use armctl_dynamics::algorithms::{aba::aba, crba::crba, rnea};
use armctl_dynamics::model::{urdf, Data};
use nalgebra::Vector3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/urdf/ur5.urdf");
    let text = armctl_dynamics::read_text(std::path::Path::new(path))?;
    let model = urdf::parse(&text, Vector3::new(0.0, 0.0, -9.81))?;
    let mut data = Data::new(&model);
    let n = model.nv();
    let q: Vec<f64> = (0..n).map(|i| 0.3 * i as f64 - 0.5).collect();
    let v = vec![0.1; n];
    let m = crba(&model, &mut data, &q)?.to_vec();
    println!(
        "{n} joints; M(q) diagonal: {:?}",
        (0..n).map(|i| m[i * n + i]).collect::<Vec<_>>()
    );
    let g = rnea::gravity(&model, &mut data, &q)?.to_vec();
    println!("G(q) = {g:.4?} N m");
    // tau = M a + C v + G for a = 0.5 rad/s^2, then ABA gives a back.
    let a = vec![0.5; n];
    let tau = rnea::rnea(&model, &mut data, &q, &v, &a)?.to_vec();
    let back = aba(&model, &mut data, &q, &v, &tau)?;
    let err = back
        .iter()
        .zip(&a)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    println!("RNEA then ABA returns the accelerations to {err:.1e}");
    Ok(())
}
