//! What every model target asserts: an accepted model evaluates to finite numbers at seeded states (or refuses
//! with an error), never panics.

use armctl_dynamics::algorithms::{aba::aba, crba::crba, rnea::rnea};
use armctl_dynamics::model::{Data, Model};

/// Models with more coordinates than this are only parsed (keeps each input fast).
const MAX_EVAL_NV: usize = 64;

pub fn check_model(model: &Model) {
    let n = model.nv();
    if n > MAX_EVAL_NV {
        return;
    }
    let mut data = Data::new(model);
    for k in 0..3 {
        let q: Vec<f64> = (0..n).map(|i| ((i + k) as f64 * 0.37).sin()).collect();
        let v: Vec<f64> = (0..n).map(|i| ((i * 3 + k) as f64 * 0.11).cos()).collect();
        let tau = rnea(model, &mut data, &q, &v, &v)
            .expect("sizes are right")
            .to_vec();
        let m = crba(model, &mut data, &q)
            .expect("sizes are right")
            .to_vec();
        // Finite inputs of a valid model give finite torques and inertias.
        if model.mass().is_finite() && model.mass() < 1e12 {
            assert!(
                tau.iter().all(|x| x.is_finite()),
                "rnea not finite: {tau:?}"
            );
            assert!(m.iter().all(|x| x.is_finite()), "crba not finite");
        }
        // aba refuses singular (massless) models with an error; otherwise its result is finite.
        if let Ok(a) = aba(model, &mut data, &q, &v, &tau) {
            if model.mass() < 1e12 {
                assert!(a.iter().all(|x| x.is_finite()), "aba not finite: {a:?}");
            }
        }
    }
}
