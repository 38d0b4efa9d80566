//! Sticking of exact-sign Coulomb friction: a velocity band in which a joint can stay at rest.
//!
//! With the exact sign, `F_c sgn(v)` has no value that holds a joint still: as a joint comes to rest the friction
//! flips sign at every step and an ODE solver's steps collapse. Physically, a joint at rest sticks while the torque
//! it needs to stay there is within its Coulomb (or breakaway) level. The band model (after Karnopp, 1985) makes that
//! a right-hand side: a joint whose Coulomb level `L_j > 0` is exact-sign and whose speed is below the band,
//! `|v_j| < v_b`, is a sticking candidate; for the candidates `S`, the friction torques `c_S` are the ones that give
//! `a_S = -v_S / T_s` (the joint is brought to rest within [`STICK_TIME`]), found from the equations of motion with
//! every other joint's friction as it is, as long as `|c_j| <= L_j`; a candidate whose torque would exceed its level
//! breaks away, with its level against the motion it starts (below).
//!
//! With `a0` the accelerations computed with the exact-sign torques `c0 = L sgn(v)` and `W = M(q)^-1`, other Coulomb
//! torques `c` give `a = a0 - W (c - c0)` (only the friction changed); the candidates' condition
//! `(a0 - W (c - c0))_S = -v_S / T_s` is the `|S| x |S|` system `W_SS d_S = a0_S + v_S / T_s` for `d = c - c0`, whose
//! matrix is a principal block of a positive definite matrix. With the levels, `c_S` is the minimiser of the strictly
//! convex `d^T W_SS d / 2 - (a0 + v / T_s)_S^T d` over the box `|c_j| <= L_j`, whose optimality conditions are the
//! friction law: a joint strictly inside its level sticks (`a_j = -v_j / T_s`), one at `+L_j` accelerates at least
//! that fast (`a_j >= -v_j / T_s`: the friction opposes the motion it leaves) and one at `-L_j` at most. The
//! minimiser is unique and continuous in the state; it is found by projected Gauss-Seidel, then solved exactly on the
//! joints it leaves inside their levels. Outside the band nothing changes, so a run without
//! a joint in the band is the exact-sign run, bit for bit. Leaving the band the friction is continuous (a joint at
//! `+L_j` can only leave on the side `v_j > 0`, where the exact sign gives `+L_j` too); entering it, the acceleration
//! jumps once, as it does where the exact sign crosses 0.

use armctl_dynamics::{Dynamics, MatN, VecN};

/// The default sticking band `v_b` (rad/s): a joint with exact-sign Coulomb friction slower than this can stick.
pub const DEFAULT_STICK_VELOCITY: f64 = 1e-3;

/// The time constant `T_s` (s) with which a sticking joint's velocity is brought to 0 (`a = -v / T_s`): a stuck
/// joint moves at most `v_b T_s` (1e-5 rad at the default band), and the mode it adds (`1 / T_s` = 100 1/s) is far
/// below the closed loops' own fast modes, so it never sets the explicit step (1 ms made the planar2 breakaway
/// case of `crates/scenario/tests/runs.rs` take 297 steps with 114 rejected; 10 ms: 222 with 2).
pub const STICK_TIME: f64 = 1e-2;

/// Sweeps of projected Gauss-Seidel at most (each costs `|S| N` operations).
const PGS_SWEEPS: usize = 200;

/// Projected Gauss-Seidel stops when no torque moved by more than this fraction of its level in a sweep.
const PGS_TOL: f64 = 1e-12;

/// The exact-sign Coulomb levels of one loop and its band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stick<const N: usize> {
    /// The band `v_b` (rad/s); 0 turns sticking off (the exact sign everywhere).
    pub band: f64,
    /// The plant's own exact-sign Coulomb levels per joint (N m; 0 where the plant's sign is smoothed).
    pub plant_levels: VecN<N>,
    /// Whether some plant level is positive.
    plant_any: bool,
    /// `band > 0` and `plant_any`: the one test the plain loop makes per evaluation.
    plant_on: bool,
}

impl<const N: usize> Stick<N> {
    /// The sticking model of `plant` with band `band`: the plant's Coulomb levels when its friction uses the exact
    /// sign ([`armctl_dynamics::JointFriction::smoothing`] = 0), else none.
    pub fn of<D: Dynamics<N>>(plant: &D, band: f64) -> Self {
        let jf = plant.joint_friction();
        let plant_levels = if jf.smoothing == 0.0 {
            jf.coulomb.map(f64::abs)
        } else {
            VecN::zeros()
        };
        let plant_any = plant_levels.iter().any(|&l| l > 0.0);
        Self {
            band,
            plant_any,
            plant_on: band > 0.0 && plant_any,
            plant_levels,
        }
    }

    /// Whether the plant itself has an exact-sign Coulomb level (whatever the band).
    pub fn plant_exact(&self) -> bool {
        self.plant_any
    }

    /// Whether a joint can stick, given whether an effect adds exact-sign levels (`extra`): the band is on and some
    /// level is positive.
    #[inline]
    pub fn can_stick(&self, extra: bool) -> bool {
        self.plant_on || (extra && self.band > 0.0)
    }

    /// The accelerations with sticking: `a0` computed at `(q, v)` with the exact-sign Coulomb torques
    /// `levels_j sgn(v_j)` (`levels`: every exact-sign level of joint `j`, the plant's and any effect's, N m)
    /// corrected as in the module docs. Returns `a0` itself when no joint is in the band (or `M(q)` is not
    /// positive definite, which a valid model never gives). Computes `M(q)` and its inverse only when a joint is
    /// in the band; allocates nothing.
    pub fn correct<D: Dynamics<N>>(
        &self,
        plant: &D,
        ws: &mut D::Workspace,
        q: &VecN<N>,
        v: &VecN<N>,
        a0: VecN<N>,
        levels: &VecN<N>,
    ) -> VecN<N> {
        let mut stuck = [false; N];
        let mut any = false;
        for j in 0..N {
            stuck[j] = levels[j] > 0.0 && v[j].abs() < self.band;
            any |= stuck[j];
        }
        if !any {
            return a0;
        }
        let Some(w) = plant.mass_matrix(ws, q).cholesky().map(|c| c.inverse()) else {
            return a0;
        };
        let sign = |x: f64| armctl_dynamics::smooth_sign(x, 0.0);
        let c0 = VecN::<N>::from_fn(|j, _| levels[j] * sign(v[j]));
        let target = VecN::<N>::from_fn(|j, _| -v[j] / STICK_TIME);
        // Projected Gauss-Seidel on the box problem (it converges for a positive definite W): each candidate's
        // torque in turn makes its own condition hold, clamped to its level.
        let mut c = c0;
        let mut a = a0;
        for _ in 0..PGS_SWEEPS {
            let mut change = 0.0f64;
            for j in (0..N).filter(|&j| stuck[j]) {
                let cj = (c[j] + (a[j] - target[j]) / w[(j, j)]).clamp(-levels[j], levels[j]);
                let d = cj - c[j];
                if d != 0.0 {
                    a -= w.column(j) * d;
                    c[j] = cj;
                    change = change.max(d.abs() / levels[j]);
                }
            }
            if change < PGS_TOL {
                break;
            }
        }
        // Then exactly, on the candidates it left inside their levels (the block (W_FF, I): 0 off F), the others
        // at their levels; kept when every torque stays within its level.
        let mut k = MatN::<N>::identity();
        let mut r = VecN::<N>::zeros();
        for i in (0..N).filter(|&i| stuck[i] && c[i].abs() < levels[i]) {
            r[i] = a[i] - target[i];
            for j in (0..N).filter(|&j| stuck[j] && c[j].abs() < levels[j]) {
                k[(i, j)] = w[(i, j)];
            }
        }
        if let Some(kc) = k.cholesky() {
            let exact = c + kc.solve(&r);
            if (0..N).all(|j| exact[j].abs() <= levels[j] || !stuck[j]) {
                c = exact;
            }
        }
        a0 - w * (c - c0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armctl_dynamics::planar2::{Planar2, Planar2Params};

    /// Accelerations agree to this (rad/s^2): a 2 x 2 solve and inverse at unit scale.
    const TOL: f64 = 1e-9;

    fn arm(coulomb: [f64; 2]) -> Planar2 {
        Planar2::new(Planar2Params {
            coulomb,
            ..Planar2Params::default()
        })
        .unwrap()
    }

    /// `M^-1 (tau - C v - G - F)` with the friction `F = viscous v + c` for Coulomb torques `c`.
    fn accel(p: &Planar2, q: &VecN<2>, v: &VecN<2>, tau: &VecN<2>, c: &VecN<2>) -> VecN<2> {
        let mut ws = p.workspace();
        let m = p.mass_matrix(&mut ws, q);
        let jf = p.joint_friction();
        let rhs = tau - p.nonlinear_effects(&mut ws, q, v) - jf.viscous.component_mul(v) - c;
        m.cholesky().unwrap().solve(&rhs)
    }

    #[test]
    fn a_joint_in_the_band_sticks_while_its_torque_is_within_the_level() {
        let p = arm([5.0, 0.0]);
        let st = Stick::of(&p, DEFAULT_STICK_VELOCITY);
        assert!(st.can_stick(false));
        let mut ws = p.workspace();
        let q = VecN::<2>::new(0.3, 0.5);
        let v = VecN::<2>::new(4e-4, 0.2);
        let g = p.gravity(&mut ws, &q);
        // Gravity compensated plus 1.6 N m on the first joint: below its level of 5 N m.
        let tau = g + VecN::<2>::new(1.6, 0.3);
        let a0 = p.forward_dynamics(&mut ws, &q, &v, &tau);
        let a = st.correct(&p, &mut ws, &q, &v, a0, &st.plant_levels);
        // The sticking joint is brought to rest at the band's rate; the other moves under the same equations with
        // the friction torque c_1 that does it, and that c_1 is within the level.
        assert!((a[0] + v[0] / STICK_TIME).abs() < TOL, "{a}");
        let m = p.mass_matrix(&mut ws, &q);
        let jf = p.joint_friction();
        let resid =
            m * a + p.nonlinear_effects(&mut ws, &q, &v) + jf.viscous.component_mul(&v) - tau;
        assert!(
            resid[1].abs() < TOL,
            "joint 2 off its equation by {}",
            resid[1]
        );
        assert!(
            resid[0].abs() <= 5.0,
            "friction {} beyond the level",
            -resid[0]
        );
        assert!(
            a0[0] < 0.0 && (a[0] - a0[0]).abs() > 1.0,
            "the band changed nothing: {a0} {a}"
        );
    }

    #[test]
    fn a_joint_whose_torque_exceeds_the_level_breaks_away_with_the_level_against_it() {
        let p = arm([5.0, 2.0]);
        let st = Stick::of(&p, DEFAULT_STICK_VELOCITY);
        let mut ws = p.workspace();
        let q = VecN::<2>::new(-0.4, 1.1);
        // Both in the band, moving against the torque that will win for the first joint.
        let v = VecN::<2>::new(-3e-4, 2e-4);
        let g = p.gravity(&mut ws, &q);
        let tau = g + VecN::<2>::new(9.0, 0.5);
        let a0 = p.forward_dynamics(&mut ws, &q, &v, &tau);
        let a = st.correct(&p, &mut ws, &q, &v, a0, &st.plant_levels);
        // Joint 1 slips with friction +5 N m (opposing the positive acceleration it gets), joint 2 sticks.
        assert!(a[0] > 0.0);
        assert!((a[1] + v[1] / STICK_TIME).abs() < TOL, "{a}");
        let mut ws2 = p.workspace();
        let m = p.mass_matrix(&mut ws2, &q);
        let jf = p.joint_friction();
        let resid =
            m * a + p.nonlinear_effects(&mut ws2, &q, &v) + jf.viscous.component_mul(&v) - tau;
        assert!(
            (resid[0] + 5.0).abs() < TOL,
            "joint 1's friction {}",
            -resid[0]
        );
        assert!(resid[1].abs() <= 2.0);
    }

    #[test]
    fn outside_the_band_or_with_the_band_off_nothing_changes() {
        let p = arm([5.0, 2.0]);
        let mut ws = p.workspace();
        let q = VecN::<2>::new(0.1, -0.7);
        let tau = VecN::<2>::new(3.0, -1.0);
        let v = VecN::<2>::new(2e-3, -0.5);
        let st = Stick::of(&p, DEFAULT_STICK_VELOCITY);
        let a0 = p.forward_dynamics(&mut ws, &q, &v, &tau);
        assert_eq!(st.correct(&p, &mut ws, &q, &v, a0, &st.plant_levels), a0);
        let want = accel(&p, &q, &v, &tau, &VecN::<2>::new(5.0, -2.0));
        assert!((a0 - want).norm() < TOL);
        assert!(!Stick::of(&p, 0.0).can_stick(false));
        // A smoothed sign has no exact-sign levels.
        let smooth = Planar2::new(Planar2Params {
            coulomb: [5.0, 2.0],
            coulomb_smoothing: 1e-3,
            ..Planar2Params::default()
        })
        .unwrap();
        assert!(!Stick::of(&smooth, DEFAULT_STICK_VELOCITY).can_stick(false));
        assert!(Stick::of(&smooth, DEFAULT_STICK_VELOCITY).can_stick(true));
    }
    /// On random states with both joints in the band, the torques satisfy the friction law (module docs): within
    /// its level a joint sticks, at a level it accelerates away from the sticking rate on the side that level
    /// opposes.
    #[test]
    fn the_sticking_torques_satisfy_the_friction_law_on_random_states() {
        let levels = [4.0, 1.5];
        let p = arm(levels);
        let st = Stick::of(&p, DEFAULT_STICK_VELOCITY);
        let mut ws = p.workspace();
        let jf = p.joint_friction();
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(11);
        let (mut stuck, mut at_level) = (0, 0);
        for _ in 0..2000 {
            let q = VecN::<2>::new(rng.symmetric(3.0), rng.symmetric(3.0));
            let v = VecN::<2>::new(rng.symmetric(1e-3), rng.symmetric(1e-3));
            let g = p.gravity(&mut ws, &q);
            let tau = g + VecN::<2>::new(rng.symmetric(8.0), rng.symmetric(3.0));
            let a0 = p.forward_dynamics(&mut ws, &q, &v, &tau);
            let a = st.correct(&p, &mut ws, &q, &v, a0, &st.plant_levels);
            let m = p.mass_matrix(&mut ws, &q);
            // The friction torque the accelerations imply.
            let c =
                tau - p.nonlinear_effects(&mut ws, &q, &v) - jf.viscous.component_mul(&v) - m * a;
            for j in 0..2 {
                let (l, t) = (levels[j], -v[j] / STICK_TIME);
                let slack = TOL * (1.0 + t.abs() + a[j].abs());
                assert!(
                    c[j].abs() <= l + 1e-9,
                    "joint {j}: friction {} beyond {l}",
                    c[j]
                );
                if c[j].abs() < l - 1e-9 {
                    stuck += 1;
                    assert!(
                        (a[j] - t).abs() < slack,
                        "joint {j} within its level does not stick: {} vs {t}",
                        a[j]
                    );
                } else {
                    at_level += 1;
                    let ok = if c[j] > 0.0 {
                        a[j] >= t - slack
                    } else {
                        a[j] <= t + slack
                    };
                    assert!(
                        ok,
                        "joint {j} at {}: a = {} against the sticking rate {t}",
                        c[j], a[j]
                    );
                }
            }
        }
        assert!(
            stuck > 100 && at_level > 100,
            "{stuck} stuck, {at_level} at a level"
        );
    }
}
