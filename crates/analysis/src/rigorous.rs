//! RIGOROUS robot constants of any URDF/DH model by interval arithmetic and branch-and-bound (docs/theory.md §8.1-8.3).
//!
//! The model algorithms are written once more here, generic over the scalar ([`Num`]): the composite rigid body
//! algorithm for `M(q)` and the gravity pass for `G(q)`. Run on [`Jet`]`<`[`Interval`]`, N>` over a box `Q` of joint
//! angles they enclose `M` (or `G`) and every partial derivative over the whole box; run on [`Interval`] at the
//! box centre `c` they enclose the centre value. From these, per box:
//! * `M(Q)` is enclosed by the naive evaluation met with the mean-value form `M(c) + sum_l dM/dq_l(Q) [-r_l, r_l]`,
//!   an interval matrix `[A +- R]`; Weyl's inequality gives `lambda_min >= lambda_min(A) - |R|_F` and
//!   `lambda_max <= lambda_max(A) + |R|_F`.
//! * The Christoffel matrices `(Gamma_k)_ij = (d_i M_kj + d_j M_ki - d_k M_ij) / 2` are enclosed from the derivative
//!   parts, and `k_C <= sqrt(sum_k |Gamma_k|_2^2)` (§8.2) with `|Gamma_k|_2 <= |mid|_2 + |R_k|_F`.
//! * `G(Q)` by the mean-value form, `|G| <= sqrt(sum_i max|G_i|^2)`, and `dG/dq` (the symmetric Hessian of the
//!   potential) as for `Gamma_k`, which bounds `k_g`.
//!
//! * For up to [`TAYLOR_DIMS`] searched coordinates, the composite rigid body algorithm also runs on degree-2
//!   Taylor models ([`Taylor2`]: value, linear and quadratic dependence on the box coordinates kept, the rest in a
//!   rigorous remainder), and the eigenvalue bounds of the congruent `L^-1 M L^-T` take the linear part at the
//!   box's vertices; per box the tighter of the two enclosures counts. On the UR5 it proves
//!   `lambda_min > 0` on boxes three times as wide as the interval enclosure does (half-width 0.3 rad against 0.1).
//!
//! The symmetric eigenvalues of the midpoint matrices are computed in floating point and moved outwards by
//! [`EIG_MARGIN`] times the matrix's Frobenius norm (a backward-stable solver is off by a few `n eps |A|`).
//! `M` and `C` do not depend on the angles of joints attached to the base, so those coordinates are fixed at 0.
//! Branch-and-bound: the box whose bound is furthest (relatively) from the best value sampled so far at box centres
//! is bisected along the coordinate with the largest `width x |dM/dq_l|`; the search stops when every box is within
//! the tolerance of the samples (so the bound is within the tolerance of the true extremum) or at the box budget.
//! The result is the bound over all remaining boxes: valid whatever the budget, only looser when it runs out.

use crate::interval::{Interval, Jet, Num, Taylor2};
use armctl_dynamics::model::{JointType, Model};
use nalgebra::DMatrix;
use std::collections::BinaryHeap;

/// Relative outward move of floating-point eigenvalues, times the Frobenius norm of the matrix.
pub const EIG_MARGIN: f64 = 1e-12;

type V3<T> = [T; 3];
type M3<T> = [[T; 3]; 3];

fn v_add<T: Num>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn v_scale<T: Num>(a: V3<T>, s: T) -> V3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

fn dot<T: Num>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross<T: Num>(a: V3<T>, b: V3<T>) -> V3<T> {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn m_v<T: Num>(m: &M3<T>, v: V3<T>) -> V3<T> {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

fn mt_v<T: Num>(m: &M3<T>, v: V3<T>) -> V3<T> {
    std::array::from_fn(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}

fn cst_v<T: Num>(v: &nalgebra::Vector3<f64>) -> V3<T> {
    [T::cst(v.x), T::cst(v.y), T::cst(v.z)]
}

/// A transform (rows of the rotation, origin) in the generic scalar.
#[derive(Clone, Copy)]
struct Xf<T> {
    rot: M3<T>,
    pos: V3<T>,
}

/// A spatial inertia (mass, first moment, rotational inertia about the origin) in the generic scalar.
#[derive(Clone, Copy)]
struct In<T> {
    m: T,
    h: V3<T>,
    i: M3<T>,
}

impl<T: Num> In<T> {
    fn of(i: &armctl_dynamics::model::spatial::Inertia) -> Self {
        In {
            m: T::cst(i.m),
            h: cst_v(&i.h),
            i: std::array::from_fn(|r| std::array::from_fn(|c| T::cst(i.i[(r, c)]))),
        }
    }

    fn add(&self, o: &Self) -> Self {
        In {
            m: self.m + o.m,
            h: v_add(self.h, o.h),
            i: std::array::from_fn(|r| v_add(self.i[r], o.i[r])),
        }
    }

    /// In the parent frame of `x`: `h' = R h + m p`, `I' = R I R^T + 2 (p . z) 1 - p z^T - z p^T`, `z = R h + m p / 2`.
    fn moved_to_parent(&self, x: &Xf<T>) -> Self {
        let rh = m_v(&x.rot, self.h);
        let p = x.pos;
        let z = v_add(rh, v_scale(p, self.m.scale(0.5)));
        let pz = dot(p, z).scale(2.0);
        // (R I R^T)_ab = r_a . (I r_b), with r_a the rows of R.
        let ir: [V3<T>; 3] = std::array::from_fn(|b| m_v(&self.i, x.rot[b]));
        let i = std::array::from_fn(|a| {
            std::array::from_fn(|b| {
                let e = dot(x.rot[a], ir[b]) - (p[a] * z[b] + z[a] * p[b]);
                if a == b {
                    e + pz
                } else {
                    e
                }
            })
        });
        In {
            m: self.m,
            h: v_add(rh, v_scale(p, self.m)),
            i,
        }
    }
}

/// Each body's rotational inertia about its centre of mass, `I_c = I_o - (|h|^2 1 - h h^T) / m` (`h = m c`), in
/// floating point, with a bound `err` of its rounding: the true `I_c` lies between `I_c - err 1` and
/// `I_c + err 1`. `None` when a body has a negative mass, or a first moment without mass.
fn rotational_inertias(model: &Model) -> Option<Vec<(nalgebra::Matrix3<f64>, f64)>> {
    use nalgebra::Matrix3;
    model
        .inertias
        .iter()
        .map(|b| {
            let h2 = b.h.norm_squared();
            let shift = if b.m > 0.0 {
                b.h * b.h.transpose() / b.m - Matrix3::identity() * (h2 / b.m)
            } else if b.m == 0.0 && h2 == 0.0 {
                Matrix3::zeros()
            } else {
                return None;
            };
            // Each entry is a few rounded operations on terms at most max|I_o| + 2 |h|^2 / m: 16 eps of that per
            // entry, three entries per row (Gershgorin), doubled for the shift by `err` itself.
            let scale = b.i.abs().max() + if b.m > 0.0 { 2.0 * h2 / b.m } else { 0.0 };
            Some((b.i + shift, 96.0 * f64::EPSILON * scale + f64::MIN_POSITIVE))
        })
        .collect()
}

/// An upper bound of `lambda_max(M(q))` over every configuration (docs/theory.md §8.1): body `b`'s centre of mass
/// moves at `|v_b| <= sum_j d_bj |q_j'|` over the joints `j` on its path to the base, with `d_bj` the length of
/// the chain from joint `j`'s origin to the centre of mass (the joint origins' offsets and `|c_b|`: rotations keep
/// lengths), and turns at `|w_b| <= sum_j |q_j'|`. So `q'^T M q' <= |q'|^T B |q'|` with the non-negative
/// `B = sum_b (m_b d_b d_b^T + lambda_max(I_c,b) e_b e_b^T)` (`e_b` the path's indicator), and
/// `lambda_M <= lambda_max(B)` (Perron: the largest quadratic form of a non-negative matrix on the unit sphere is
/// taken at a non-negative vector). Mimic joints: `|q_b'| = |multiplier| |q_c'|`, so `B` is reduced by the
/// absolute multipliers. `lambda_max(B)` is bounded above by the smaller of the largest row sum and the
/// floating-point eigenvalue with [`EIG_MARGIN`], and a relative 1e-12 covers the rounding of `B`. `None` when a
/// joint is prismatic (its offset is not bounded by the origins) or a mass is negative.
pub fn lambda_max_ceiling(model: &Model) -> Option<f64> {
    let rot = rotational_inertias(model)?;
    let (nb, nv) = (model.nbodies(), model.nv());
    if nb == 0 || model.joints.iter().any(|j| j.kind != JointType::Revolute) {
        return None;
    }
    let coords = &model.topology().coordinates;
    let mut b = DMatrix::<f64>::zeros(nv, nv);
    let (mut d, mut e) = (vec![0.0; nv], vec![0.0; nv]);
    for (k, (inertia, (ic, err))) in model.inertias.iter().zip(&rot).enumerate() {
        d.iter_mut().for_each(|x| *x = 0.0);
        e.iter_mut().for_each(|x| *x = 0.0);
        let com = if inertia.m > 0.0 {
            inertia.h.norm() / inertia.m
        } else {
            0.0
        };
        // Walk to the base: the chain's length from each joint's origin to the centre of mass.
        let (mut length, mut j) = (com, Some(k));
        while let Some(i) = j {
            let c = &coords[i];
            d[c.index] += length * c.multiplier.abs();
            e[c.index] += c.multiplier.abs();
            length += model.joints[i].origin.pos.norm();
            j = model.joints[i].parent;
        }
        let ic = DMatrix::from_fn(3, 3, |r, c| ic[(r, c)]);
        let top = eig_range(&ic).1 + err;
        for r in 0..nv {
            for c in 0..nv {
                b[(r, c)] += inertia.m * d[r] * d[c] + top.max(0.0) * e[r] * e[c];
            }
        }
    }
    let top = nonnegative_lambda_max(&b) * (1.0 + 1e-12);
    top.is_finite().then_some(top)
}

/// An upper bound of `lambda_max` of a symmetric matrix with non-negative entries: the smaller of its largest row
/// sum and the floating-point eigenvalue moved up by [`EIG_MARGIN`] (the caller covers the rounding of `b`).
fn nonnegative_lambda_max(b: &DMatrix<f64>) -> f64 {
    let rows = b.row_iter().map(|r| r.sum()).fold(0.0f64, f64::max);
    rows.min(eig_range(b).1)
}

/// A lower bound of `lambda_min(M(q))` over every configuration, from the rotational inertias alone
/// (docs/theory.md §8.1): with `mu_b > 0` a lower bound of the smallest eigenvalue of body `b`'s rotational inertia
/// about its centre of mass, the kinetic energy is at least `sum_b mu_b |w_b|^2 / 2`, and a revolute joint's rate
/// is `|qd_b| = |w_b - w_parent(b)|` (unit axes, the base at rest). Over every set of body rates `w`, not only those
/// the axes allow, `sum_b mu_b |w_b|^2 >= |qd|^2 / lambda_max(T D^-1 T^T)`, where `T = 1 + P` (`P_bp = 1` for body
/// `b`'s parent `p`: the signs of `1 - P` flip away by depth parity on a tree) and `D = diag(mu)`. So
/// `lambda_min(M) >= 1 / lambda_max(T D^-1 T^T)` at every `q`: no search, and exact for a chain of parallel axes
/// (the relaxation's worst case). A mimic joint's rate is its multiplier times its coordinate's, and each
/// coordinate's own body has multiplier 1, so the bound carries over to the coordinates. `lambda_max` is bounded
/// above by the smaller of the largest row sum (`T D^-1 T^T` is non-negative) and the floating-point eigenvalue
/// with [`EIG_MARGIN`]. `None` when a joint is prismatic or a body has no rotational inertia (`mu_b = 0`): the
/// translational energy the bound drops is then needed.
pub fn lambda_min_floor(model: &Model) -> Option<f64> {
    let rot = rotational_inertias(model)?;
    let n = model.nbodies();
    if n == 0 || model.joints.iter().any(|j| j.kind != JointType::Revolute) {
        return None;
    }
    let mut inv_mu = Vec::with_capacity(n);
    for (ic, err) in &rot {
        let ic = DMatrix::from_fn(3, 3, |r, c| ic[(r, c)]);
        let mu = eig_range(&ic).0 - err;
        if !(mu > 0.0) {
            return None;
        }
        inv_mu.push((1.0 / mu).next_up());
    }
    let t = DMatrix::from_fn(n, n, |r, c| {
        if r == c || model.joints[r].parent == Some(c) {
            1.0
        } else {
            0.0
        }
    });
    let b = &t * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(inv_mu)) * t.transpose();
    // Sums of at most 2 + children non-negative products: a relative n eps covers their rounding.
    let top = nonnegative_lambda_max(&b) * (1.0 + 4.0 * n as f64 * f64::EPSILON);
    (top.is_finite() && top > 0.0).then(|| (1.0 / top).next_down())
}

/// Parent-to-body transform of joint `j` at `q`: origin then Rodrigues' rotation (or the translation).
fn joint_xf<T: Num>(j: &armctl_dynamics::model::Joint, q: T) -> Xf<T> {
    let o = &j.origin;
    let orot: M3<f64> = std::array::from_fn(|r| std::array::from_fn(|c| o.rot[(r, c)]));
    let opos = cst_v(&o.pos);
    match j.kind {
        JointType::Revolute => {
            let (s, c) = q.sin_cos();
            let one_c = T::cst(1.0) - c;
            let a = [j.axis.x, j.axis.y, j.axis.z];
            let k = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]];
            let k2: M3<f64> = std::array::from_fn(|r| {
                std::array::from_fn(|c| (0..3).map(|m| k[r][m] * k[m][c]).sum())
            });
            // Rj = 1 + s K + (1 - cos) K^2; then O Rj, skipping the zero constants.
            let term = |r: usize, c: usize| {
                let mut e = T::cst(if r == c { 1.0 } else { 0.0 });
                if k[r][c] != 0.0 {
                    e = e + s.scale(k[r][c]);
                }
                if k2[r][c] != 0.0 {
                    e = e + one_c.scale(k2[r][c]);
                }
                e
            };
            let rj: M3<T> = std::array::from_fn(|r| std::array::from_fn(|c| term(r, c)));
            let rot = std::array::from_fn(|r| {
                std::array::from_fn(|c| {
                    let mut e = T::cst(0.0);
                    for m in 0..3 {
                        if orot[r][m] != 0.0 {
                            e = e + rj[m][c].scale(orot[r][m]);
                        }
                    }
                    e
                })
            });
            Xf { rot, pos: opos }
        }
        JointType::Prismatic => {
            let rot = std::array::from_fn(|r| std::array::from_fn(|c| T::cst(orot[r][c])));
            let d = m_v(&rot, cst_v(&j.axis));
            Xf {
                rot,
                pos: v_add(opos, v_scale(d, q)),
            }
        }
    }
}

/// `S^T (n, f)` for joint `j`.
fn project<T: Num>(j: &armctl_dynamics::model::Joint, n: V3<T>, f: V3<T>) -> T {
    let a = cst_v(&j.axis);
    match j.kind {
        JointType::Revolute => dot(a, n),
        JointType::Prismatic => dot(a, f),
    }
}

/// Workspace of the generic algorithms.
struct Ws<T> {
    xf: Vec<Xf<T>>,
    comp: Vec<In<T>>,
    up: Vec<V3<T>>,
    out: Vec<T>,
    /// Body positions expanded from the coordinates (mimic joints).
    qb: Vec<T>,
    /// Projection scratch (mimic joints).
    red: Vec<T>,
}

impl<T: Num> Ws<T> {
    /// A workspace for `model` (sized by its bodies).
    fn new(model: &Model) -> Self {
        let n = model.nbodies();
        let z = T::cst(0.0);
        let zv = [z; 3];
        Ws {
            xf: vec![
                Xf {
                    rot: [zv; 3],
                    pos: zv
                };
                n
            ],
            comp: vec![
                In {
                    m: z,
                    h: zv,
                    i: [zv; 3]
                };
                n
            ],
            up: vec![zv; n],
            out: vec![z; n * n],
            qb: vec![z; n],
            red: vec![z; n * n],
        }
    }

    /// Body positions `q_b = multiplier q[index] + offset` from the coordinates (a model with mimic joints).
    fn expand(&mut self, model: &Model, q: &[T]) {
        for (o, c) in self.qb.iter_mut().zip(&model.topology().coordinates) {
            *o = q[c.index].scale(c.multiplier) + T::cst(c.offset);
        }
    }

    /// `M(q)` of the coordinates into `out[..nv * nv]` (row-major nv x nv): the bodies' `M_b` at the expanded
    /// positions projected as `G^T M_b G` when the model has mimic joints.
    fn crba(&mut self, model: &Model, q: &[T]) {
        if !model.has_mimic() {
            return self.crba_bodies(model, q);
        }
        self.expand(model, q);
        let qb = std::mem::take(&mut self.qb);
        self.crba_bodies(model, &qb);
        self.qb = qb;
        let (nb, nv) = (model.nbodies(), model.nv());
        let c = &model.topology().coordinates;
        self.red.iter_mut().for_each(|x| *x = T::cst(0.0));
        for r in 0..nb {
            for s in 0..nb {
                let e = c[r].index * nv + c[s].index;
                self.red[e] =
                    self.red[e] + self.out[r * nb + s].scale(c[r].multiplier * c[s].multiplier);
            }
        }
        self.out[..nv * nv].copy_from_slice(&self.red[..nv * nv]);
    }

    /// `G(q)` of the coordinates into `out[..nv]` (`G^T G_b` with mimic joints).
    fn gravity(&mut self, model: &Model, q: &[T]) {
        if !model.has_mimic() {
            return self.gravity_bodies(model, q);
        }
        self.expand(model, q);
        let qb = std::mem::take(&mut self.qb);
        self.gravity_bodies(model, &qb);
        self.qb = qb;
        let nv = model.nv();
        self.red[..nv].iter_mut().for_each(|x| *x = T::cst(0.0));
        for (b, c) in model.topology().coordinates.iter().enumerate() {
            self.red[c.index] = self.red[c.index] + self.out[b].scale(c.multiplier);
        }
        self.out[..nv].copy_from_slice(&self.red[..nv]);
    }

    /// `M_b(q_b)` of the bodies into `out` (row-major nbodies x nbodies), as `armctl_dynamics::algorithms::crba`.
    fn crba_bodies(&mut self, model: &Model, q: &[T]) {
        let n = model.nbodies();
        for (i, j) in model.joints.iter().enumerate() {
            self.xf[i] = joint_xf(j, q[i]);
            self.comp[i] = In::of(&model.inertias[i]);
        }
        self.out.iter_mut().for_each(|x| *x = T::cst(0.0));
        for i in (0..n).rev() {
            let ic = self.comp[i];
            let j = &model.joints[i];
            let a = cst_v(&j.axis);
            let (mut fnn, mut ff) = match j.kind {
                JointType::Revolute => (m_v(&ic.i, a), v_scale(cross(ic.h, a), T::cst(-1.0))),
                JointType::Prismatic => (cross(ic.h, a), v_scale(a, ic.m)),
            };
            self.out[i * n + i] = project(j, fnn, ff);
            let mut k = i;
            while let Some(p) = model.joints[k].parent {
                let x = &self.xf[k];
                let fp = m_v(&x.rot, ff);
                fnn = v_add(m_v(&x.rot, fnn), cross(x.pos, fp));
                ff = fp;
                let m = project(&model.joints[p], fnn, ff);
                self.out[i * n + p] = m;
                self.out[p * n + i] = m;
                k = p;
            }
            if let Some(p) = j.parent {
                let moved = ic.moved_to_parent(&self.xf[i]);
                self.comp[p] = self.comp[p].add(&moved);
            }
        }
    }

    /// `G_b(q_b)` of the bodies into `out[..nbodies]`, as `armctl_dynamics::algorithms::rnea::gravity`.
    fn gravity_bodies(&mut self, model: &Model, q: &[T]) {
        let n = model.nbodies();
        for (i, j) in model.joints.iter().enumerate() {
            let x = joint_xf(j, q[i]);
            let up = match j.parent {
                Some(p) => self.up[p],
                None => cst_v(&(-model.gravity)),
            };
            self.up[i] = mt_v(&x.rot, up);
            self.xf[i] = x;
            let c = In::of(&model.inertias[i]);
            self.comp[i].m = c.m;
            self.comp[i].h = c.h;
        }
        for i in (0..n).rev() {
            let j = &model.joints[i];
            let (m, h, up) = (self.comp[i].m, self.comp[i].h, self.up[i]);
            self.out[i] = project(j, cross(h, up), v_scale(up, m));
            if let Some(p) = j.parent {
                let x = self.xf[i];
                self.comp[p].m = self.comp[p].m + m;
                self.comp[p].h = v_add(self.comp[p].h, v_add(m_v(&x.rot, h), v_scale(x.pos, m)));
            }
        }
    }
}

/// The default box budget of the interval branch-and-bound (`--rigor-boxes`).
pub const DEFAULT_MAX_BOXES: usize = 1000;

/// The largest box budget accepted (`--rigor-boxes`): the search keeps about half its boxes as leaves, each with
/// its box and bounds (2.7 GB of memory at 3 million boxes on the UR5), so this keeps it below about 5 GB.
pub const MAX_BOXES: usize = 5_000_000;

/// Checks a box budget given by a user: 1 to [`MAX_BOXES`].
///
/// # Errors
/// [`RigorError::Budget`] outside that range.
pub fn check_budget(max_boxes: usize) -> Result<(), RigorError> {
    if (1..=MAX_BOXES).contains(&max_boxes) {
        Ok(())
    } else {
        Err(RigorError::Budget(max_boxes))
    }
}

/// Budget and tolerance of the branch-and-bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigorOptions {
    /// Stop when every bound is within this relative distance of the best sampled value.
    pub tol: f64,
    /// Most boxes evaluated per search.
    pub max_boxes: usize,
}

impl Default for RigorOptions {
    fn default() -> Self {
        Self {
            tol: 0.02,
            max_boxes: DEFAULT_MAX_BOXES,
        }
    }
}

/// A rigorous bound, the best value sampled at box centres on the other side of it, and the search's size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// The rigorous bound (a lower bound for an infimum, an upper bound for a supremum).
    pub bound: f64,
    /// The best value found at a box centre: the true extremum lies between it and `bound`.
    pub sample: f64,
}

impl Bound {
    /// `|bound - sample| / |sample|`: how far the bound may be from the true extremum, relatively.
    pub fn gap(&self) -> f64 {
        (self.bound - self.sample).abs() / self.sample.abs().max(f64::MIN_POSITIVE)
    }
}

/// The rigorous inertia and Coriolis constants of a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaBounds {
    /// `inf lambda_min(M)` (lower bound).
    pub lambda_m: Bound,
    /// `sup lambda_max(M)` (upper bound).
    pub lambda_big_m: Bound,
    /// `k_C` by the Gamma-bound (upper bound).
    pub k_c: Bound,
    /// Boxes evaluated.
    pub boxes: usize,
    /// Whether every bound reached the tolerance within the budget.
    pub converged: bool,
    /// Number of coordinates searched (joints not attached to the base).
    pub dims: usize,
    /// [`lambda_min_floor`] of the model, when it has one: every box's lower bound of `lambda_min` is at least
    /// this, so `lambda_m.bound` is too.
    pub floor: Option<f64>,
    /// [`lambda_max_ceiling`] of the model, when it has one: every box's upper bound of `lambda_max` is at most
    /// this, so `lambda_big_m.bound` is too.
    pub ceiling: Option<f64>,
}

/// The rigorous gravity constants of a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GravityBounds {
    /// `sup |dG/dq|_2` (upper bound).
    pub k_g: Bound,
    /// `sup |G|` (upper bound).
    pub g_bar: Bound,
    /// Boxes evaluated.
    pub boxes: usize,
    /// Whether both bounds reached the tolerance within the budget.
    pub converged: bool,
}

/// Why rigorous constants cannot be computed for a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigorError {
    /// A prismatic joint without position limits has an unbounded range.
    #[error("joint '{0}' is prismatic without position limits: its range is unbounded")]
    UnboundedJoint(String),
    /// Interval evaluation produced no finite bound (a degenerate model).
    #[error("the interval evaluation did not give a finite bound")]
    NotFinite,
    /// A box budget outside 1 to [`MAX_BOXES`].
    #[error("the box budget must be 1 to {MAX_BOXES} (about 0.9 KB of memory per box), got {0}")]
    Budget(usize),
}

/// The coordinate range searched for joint `j`.
fn range(j: &armctl_dynamics::model::Joint) -> Result<(f64, f64), RigorError> {
    match j.kind {
        JointType::Revolute => Ok((-std::f64::consts::PI, std::f64::consts::PI)),
        JointType::Prismatic => j
            .limits
            .ok_or_else(|| RigorError::UnboundedJoint(j.name.clone())),
    }
}

/// A box of the search, ordered by its priority (excess over the samples).
struct Leaf {
    key: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Per-constant bounds of this box (meaning set by the search).
    bounds: [f64; 3],
    split: usize,
}

impl PartialEq for Leaf {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
    }
}
impl Eq for Leaf {}
impl PartialOrd for Leaf {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Leaf {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.key.total_cmp(&o.key)
    }
}

/// Midpoint matrix and an upper bound of the Frobenius norm of the radius matrix of an interval matrix.
fn mid_rad(m: &[Interval], n: usize) -> (DMatrix<f64>, f64) {
    let mut r2 = 0.0f64;
    let mid = DMatrix::from_fn(n, n, |r, c| {
        let e = m[r * n + c];
        r2 += e.radius() * e.radius();
        e.mid()
    });
    (mid, r2.sqrt().next_up() * (1.0 + 1e-15))
}

/// `(lambda_min, lambda_max)` of a symmetric matrix, moved outwards by the eigen-solver margin.
fn eig_range(a: &DMatrix<f64>) -> (f64, f64) {
    let sym = (a + a.transpose()) * 0.5;
    let margin = EIG_MARGIN * sym.norm() + f64::MIN_POSITIVE;
    let e = sym.symmetric_eigenvalues();
    (e.min() - margin, e.max() + margin)
}

/// Bounds of the eigenvalues of every symmetric matrix in the interval matrix `m` (n x n, row-major), by relative
/// perturbation of the midpoint `A = L L^T` (Cholesky): every member is `M = L (1 + F) L^T` with
/// `F = L^-1 E L^-T`, `|E| <= R` entrywise, so `|F|_2 <= phi = | |L^-1| R |L^-1|^T |_F` and
/// `(1 - phi) lambda_min(A) <= lambda_min(M)`, `lambda_max(M) <= (1 + phi) lambda_max(A)`. Relative to `A`, the
/// uncertainty of the large (shoulder) entries does not swamp the small (wrist) eigenvalues. When `A` is not
/// positive definite or `phi >= 1`, the plain Weyl bounds `lambda(A) -+ |R|_F` are returned. `L` and `L^-1` are
/// computed in floating point: `R` takes twice the residual `|A - L L^T|` on top, and `phi` is inflated by a
/// relative 1e-10, far above the rounding of these small products.
fn eig_bounds(m: &[Interval], n: usize) -> (f64, f64) {
    let (mid, rad) = mid_rad(m, n);
    let (emin, emax) = eig_range(&mid);
    let weyl = (emin - rad, emax + rad);
    let Some(chol) = mid.clone().cholesky() else {
        return weyl;
    };
    let Some(linv) = chol.l().try_inverse() else {
        return weyl;
    };
    let abs_linv = linv.abs();
    // The radius, plus the factorisation's residual |A - L L^T| (M = L (1 + F) L^T must hold exactly).
    let l = chol.l();
    let residual = (&mid - &l * l.transpose()).abs();
    let r = DMatrix::from_fn(n, n, |i, j| m[i * n + j].radius() + residual[(i, j)] * 2.0);
    let f = &abs_linv * r * abs_linv.transpose();
    let phi = f.norm() * (1.0 + 1e-10);
    if phi >= 1.0 {
        return weyl;
    }
    let rel = ((1.0 - phi) * emin, (1.0 + phi) * emax);
    (rel.0.max(weyl.0), rel.1.min(weyl.1))
}

/// The most searched coordinates for which [`inertia_bounds`] also runs the degree-2 Taylor models
/// ([`Taylor2`], one noise symbol per coordinate: `1 + d + d^2` coefficients per number) and their eigenvalue
/// bound, whose vertex step takes `2^d` eigenvalue problems. The UR5 has 5, the Panda 6; above, the search uses
/// the interval enclosures alone.
pub const TAYLOR_DIMS: usize = 6;

/// The widest box (largest half-width, rad) on which the Taylor models run: on wider ones their remainders swamp the
/// bound (on the UR5 it proves nothing from a half-width of 0.4), so the search skips the cost there.
pub const TAYLOR_MAX_HALF_WIDTH: f64 = 0.5;

/// Eigenvalue bounds of every `M` in a matrix of degree-2 Taylor models (`m`: n x n, row-major), that is
/// `M = A + sum_l A_l e_l + sum_{l <= k} B_lk e_l e_k + E` with `e in [-1, 1]^D` and `|E| <= R` entrywise.
/// Congruence with `X = L^-1` (`A = L L^T` in floating point; any nonsingular `X` is valid): `G = X M X^T` has
/// the point coefficients `G_0 = X A X^T`, `P_l = X A_l X^T`, `Q_lk = X B_lk X^T`, so the model's cancellations
/// survive and the large (shoulder) entries' dependence on the angles does not swamp the small (wrist)
/// eigenvalues. The squares `e_l^2 in [0, 1]` put `Q_ll / 2` into the centre and `|Q_ll|_2 / 2` into the spread;
/// the products `e_l e_k` add `|Q_lk|_2`. `lambda_min` of the affine part `G_0' + sum_l P_l e_l` is concave
/// (`lambda_max` convex), so its extremes over the box are at the `2^k` vertices (`k` the noise symbols in use).
/// Weyl's inequality moves them by the spread and by `|X E X^T|_2 <= | |X| R |X|^T |_F`, plus the rounding of the
/// products (a relative `4 n eps` of `|X| (|A| + sum |A_l| + sum |B_lk|) |X|^T`, and `n eps` of the coefficient
/// sums); the floating-point eigenvalues by the solver margin. Finally `lambda_min(M) >= lambda_min(G) / |X|_2^2`
/// and `lambda_max(M) <= lambda_max(G) / sigma_min(X)^2` (both from `X X^T` with the margin). `None` when `A` is
/// not positive definite or the lower bound is not positive.
fn eig_bounds_taylor<const D: usize>(m: &[Taylor2<D>], n: usize) -> Option<(f64, f64)> {
    let a = DMatrix::from_fn(n, n, |i, j| m[i * n + j].c);
    let x = a.clone().cholesky()?.l().try_inverse()?;
    let xt = x.transpose();
    let abs_x = x.abs();
    let g = 4.0 * n as f64 * f64::EPSILON;
    let congruent = |f: &dyn Fn(&Taylor2<D>) -> f64| {
        let b = DMatrix::from_fn(n, n, |i, j| f(&m[i * n + j]));
        &x * b * &xt
    };
    let used = |f: &dyn Fn(&Taylor2<D>) -> f64| m.iter().any(|e| f(e) != 0.0);
    let mut centre = &x * &a * &xt;
    let mut coef_abs = DMatrix::<f64>::zeros(n, n);
    let mut linear = Vec::new();
    for l in 0..D {
        if used(&|e| e.a[l]) {
            let p = congruent(&|e| e.a[l]);
            coef_abs += p.abs();
            linear.push(p);
        }
    }
    let mut spread = 0.0;
    for l in 0..D {
        for k in l..D {
            if !used(&|e| e.b[l][k]) {
                continue;
            }
            let q = congruent(&|e| e.b[l][k]);
            coef_abs += q.abs();
            if l == k {
                spread += 0.5 * sym_norm(&q);
                centre += q * 0.5;
            } else {
                spread += sym_norm(&q);
            }
        }
    }
    let inner = DMatrix::from_fn(n, n, |i, j| {
        let e = &m[i * n + j];
        e.r + g * e.coef_mass()
    });
    let rad = (&abs_x * inner * abs_x.transpose() + coef_abs * (n as f64 * f64::EPSILON)).norm()
        * (1.0 + 1e-10)
        + spread * (1.0 + 1e-10);
    let (mut gmin, mut gmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut gv = centre.clone();
    for v in 0..1usize << linear.len() {
        gv.copy_from(&centre);
        for (k, p) in linear.iter().enumerate() {
            if v >> k & 1 == 1 {
                gv += p;
            } else {
                gv -= p;
            }
        }
        let (lo, hi) = eig_range(&gv);
        gmin = gmin.min(lo);
        gmax = gmax.max(hi);
    }
    let (gmin, gmax) = (gmin - rad, gmax + rad);
    let (smin, smax) = eig_range(&(&x * &xt));
    (gmin > 0.0 && smin > 0.0).then(|| (gmin / smax, gmax / smin))
}

/// The spectral norm of a symmetric matrix, rounded up by the solver margin.
fn sym_norm(a: &DMatrix<f64>) -> f64 {
    let (lo, hi) = eig_range(a);
    lo.abs().max(hi.abs())
}

/// The Christoffel matrices from the partial derivatives `dm[(a * n + b) * n + l] = d M_ab / d q_l`.
fn christoffel<T: Num>(dm: &[T], n: usize, k: usize, i: usize, j: usize) -> T {
    let d = |a: usize, b: usize, l: usize| dm[(a * n + b) * n + l];
    (d(k, j, i) + d(k, i, j) - d(i, j, k)).scale(0.5)
}

/// The variables of one box `[lo, hi]`: the coordinates as jets over the box, the centre (as numbers and as point
/// intervals) and the offsets from the centre, `[-r, r]` with `r` rounded up.
struct BoxVars<const N: usize> {
    jets: Vec<Jet<Interval, N>>,
    centre: Vec<f64>,
    centre_iv: Vec<Interval>,
    offset: Vec<Interval>,
}

impl<const N: usize> BoxVars<N> {
    fn new(lo: &[f64], hi: &[f64]) -> Self {
        let centre: Vec<f64> = (0..N).map(|i| 0.5 * lo[i] + 0.5 * hi[i]).collect();
        BoxVars {
            jets: (0..N)
                .map(|i| Jet::var(Interval::new(lo[i], hi[i]), i))
                .collect(),
            centre_iv: centre.iter().map(|&x| Interval::point(x)).collect(),
            offset: (0..N)
                .map(|i| Interval::symmetric((centre[i] - lo[i]).max(hi[i] - centre[i]).next_up()))
                .collect(),
            centre,
        }
    }
}

/// The workspaces that enclose `M(Q)` over a box.
struct MEnclosure<const N: usize> {
    /// `M` and its partial derivatives over the box (`out` holds them after [`MEnclosure::eig_bounds`]).
    jet: Ws<Jet<Interval, N>>,
    /// `M` at the box centre.
    iv: Ws<Interval>,
    /// The degree-2 Taylor models (arms of at most [`TAYLOR_DIMS`] searched coordinates).
    taylor: Option<Ws<Taylor2<TAYLOR_DIMS>>>,
    /// The interval enclosure of `M` (n x n).
    menc: Vec<Interval>,
}

impl<const N: usize> MEnclosure<N> {
    fn new(model: &Model, taylor: bool) -> Self {
        MEnclosure {
            jet: Ws::new(model),
            iv: Ws::new(model),
            taylor: taylor.then(|| Ws::new(model)),
            menc: vec![Interval::point(0.0); N * N],
        }
    }

    /// `(lower bound of lambda_min, upper bound of lambda_max)` of `M` over the box `bx`: the naive enclosure met
    /// with the mean-value form ([`eig_bounds`]), and where `tq` (the box's Taylor variables) is given, the tighter
    /// of that and [`eig_bounds_taylor`].
    fn eig_bounds(
        &mut self,
        model: &Model,
        bx: &BoxVars<N>,
        tq: Option<&[Taylor2<TAYLOR_DIMS>]>,
    ) -> (f64, f64) {
        let n = N;
        self.jet.crba(model, &bx.jets);
        self.iv.crba(model, &bx.centre_iv);
        for e in 0..n * n {
            let jet = self.jet.out[e];
            let mut mv = self.iv.out[e];
            for l in 0..n {
                mv = mv + jet.d[l] * bx.offset[l];
            }
            self.menc[e] = jet.v.meet(mv);
        }
        let (mut emin, mut emax) = eig_bounds(&self.menc, n);
        if let (Some(ws), Some(tq)) = (self.taylor.as_mut(), tq) {
            ws.crba(model, tq);
            if let Some((lo, hi)) = eig_bounds_taylor(&ws.out[..n * n], n) {
                (emin, emax) = (emin.max(lo), emax.min(hi));
            }
        }
        (emin, emax)
    }
}

/// Rigorous `lambda_m`, `lambda_M` and `k_C` of `model` (`N = model.nv()`).
///
/// # Errors
/// [`RigorError`] for a prismatic joint without limits, a non-finite evaluation or a budget above
/// [`MAX_BOXES`].
///
/// # Panics
/// When `N != model.nv()` (a caller error).
pub fn inertia_bounds<const N: usize>(
    model: &Model,
    opts: &RigorOptions,
) -> Result<InertiaBounds, RigorError> {
    assert_eq!(model.nv(), N, "inertia_bounds::<N> with N = nv");
    check_budget(opts.max_boxes)?;
    let n = N;
    let mut lo = vec![0.0; n];
    let mut hi = vec![0.0; n];
    // A coordinate that moves only bodies attached to the base does not change M: fixed at 0.
    let mut moves_inner = vec![false; n];
    for (j, c) in model.joints.iter().zip(&model.topology().coordinates) {
        moves_inner[c.index] |= j.parent.is_some();
    }
    let mut dims = 0;
    for (i, j) in model.coordinate_joints().enumerate() {
        if moves_inner[i] {
            (lo[i], hi[i]) = range(j)?;
            dims += 1;
        }
    }
    let mut pt_ws = Ws::<Jet<f64, N>>::new(model);
    // The searched coordinates' noise symbols of the degree-2 Taylor models (at most TAYLOR_DIMS of them).
    let symbols: Vec<Option<usize>> = {
        let mut next = 0;
        moves_inner
            .iter()
            .map(|&m| {
                m.then(|| {
                    next += 1;
                    next - 1
                })
            })
            .collect()
    };
    let taylor = dims <= TAYLOR_DIMS;
    let (floor, ceiling) = (lambda_min_floor(model), lambda_max_ceiling(model));
    let mut enc = MEnclosure::<N>::new(model, taylor);
    let mut tq = vec![Taylor2::<TAYLOR_DIMS>::cst(0.0); n];
    let mut dm = vec![Interval::point(0.0); n * n * n];
    let mut dm_pt = vec![0.0; n * n * n];
    // Bounds per box: [lambda_min lower, lambda_max upper, k_C upper]; samples: the same at the centre.
    let mut eval = |lo: &[f64], hi: &[f64]| -> ([f64; 3], [f64; 3], usize) {
        let bx = BoxVars::<N>::new(lo, hi);
        let (qc, r) = (&bx.centre, &bx.offset);
        let narrow = taylor && r.iter().all(|x| x.hi <= TAYLOR_MAX_HALF_WIDTH);
        if narrow {
            for (l, t) in tq.iter_mut().enumerate() {
                *t = match symbols[l] {
                    Some(k) => Taylor2::var(qc[l], r[l].hi, k),
                    None => Taylor2::cst(qc[l]),
                };
            }
        }
        let tq = narrow.then_some(&tq[..]);
        let (mut emin, mut emax) = enc.eig_bounds(model, &bx, tq);
        if let Some(f) = floor {
            emin = emin.max(f);
        }
        if let Some(c) = ceiling {
            emax = emax.min(c);
        }
        let mut influence = vec![0.0; n];
        for e in 0..n * n {
            let jet = enc.jet.out[e];
            for l in 0..n {
                influence[l] += jet.d[l].mag() * (hi[l] - lo[l]);
                dm[e * n + l] = jet.d[l];
            }
        }
        let mut kc2 = 0.0;
        let mut gam = vec![Interval::point(0.0); n * n];
        for k in 0..n {
            for i in 0..n {
                for j in 0..n {
                    gam[i * n + j] = christoffel(&dm, n, k, i, j);
                }
            }
            let (gmid, grad) = mid_rad(&gam, n);
            let b = sym_norm(&gmid) + grad;
            kc2 += b * b;
        }
        // Samples at the centre: floating-point M and Gamma.
        let qp: Vec<Jet<f64, N>> = (0..n).map(|i| Jet::var(qc[i], i)).collect();
        pt_ws.crba(model, &qp);
        let mc = DMatrix::from_fn(n, n, |r, c| pt_ws.out[r * n + c].v);
        let e = mc.symmetric_eigenvalues();
        for e in 0..n * n {
            for l in 0..n {
                dm_pt[e * n + l] = pt_ws.out[e].d[l];
            }
        }
        let mut kc_s2 = 0.0;
        for k in 0..n {
            let g = DMatrix::from_fn(n, n, |i, j| christoffel(&dm_pt, n, k, i, j));
            let e = g.symmetric_eigenvalues();
            let s = e.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            kc_s2 += s * s;
        }
        let split = (0..n)
            .filter(|&l| hi[l] > lo[l])
            .max_by(|&a, &b| influence[a].total_cmp(&influence[b]))
            .unwrap_or(0);
        (
            // The relative 1e-12 covers the rounding of the sum of squares and of the square root.
            [emin, emax, (kc2 * (1.0 + 1e-12)).sqrt()],
            [e.min(), e.max(), kc_s2.sqrt()],
            split,
        )
    };
    let (result, boxes, converged) =
        branch_and_bound(&mut eval, lo, hi, opts, [false, true, true], [true; 3])?;
    Ok(InertiaBounds {
        lambda_m: result[0],
        lambda_big_m: result[1],
        k_c: result[2],
        boxes,
        converged,
        dims,
        floor,
        ceiling,
    })
}

/// Rigorous `k_g` and `G-bar` of `model` over every joint's range (`N = model.nv()`).
///
/// # Errors
/// As [`inertia_bounds`].
///
/// # Panics
/// When `N != model.nv()`.
pub fn gravity_bounds<const N: usize>(
    model: &Model,
    opts: &RigorOptions,
) -> Result<GravityBounds, RigorError> {
    assert_eq!(model.nv(), N, "gravity_bounds::<N> with N = nv");
    check_budget(opts.max_boxes)?;
    let n = N;
    let mut lo = vec![0.0; n];
    let mut hi = vec![0.0; n];
    for (i, j) in model.coordinate_joints().enumerate() {
        (lo[i], hi[i]) = range(j)?;
    }
    let mut jet_ws = Ws::<Jet<Interval, N>>::new(model);
    let mut iv_ws = Ws::<Interval>::new(model);
    let mut pt_ws = Ws::<Jet<f64, N>>::new(model);
    let mut eval = |lo: &[f64], hi: &[f64]| -> ([f64; 3], [f64; 3], usize) {
        let bx = BoxVars::<N>::new(lo, hi);
        jet_ws.gravity(model, &bx.jets);
        iv_ws.gravity(model, &bx.centre_iv);
        let (qc, r) = (&bx.centre, &bx.offset);
        let mut g2 = 0.0;
        let mut influence = vec![0.0; n];
        let mut dg = vec![Interval::point(0.0); n * n];
        for i in 0..n {
            let jet = jet_ws.out[i];
            let mut mv = iv_ws.out[i];
            for l in 0..n {
                mv = mv + jet.d[l] * r[l];
                influence[l] += jet.d[l].mag() * (hi[l] - lo[l]);
                dg[i * n + l] = jet.d[l];
            }
            let m = jet.v.meet(mv).mag();
            g2 += m * m;
        }
        let (mid, rad) = mid_rad(&dg, n);
        let kg = sym_norm(&mid) + rad;
        let qp: Vec<Jet<f64, N>> = (0..n).map(|i| Jet::var(qc[i], i)).collect();
        pt_ws.gravity(model, &qp);
        let gs = (0..n).map(|i| pt_ws.out[i].v.powi(2)).sum::<f64>().sqrt();
        let dgs = DMatrix::from_fn(n, n, |i, l| pt_ws.out[i].d[l]);
        let kgs = dgs.singular_values().max();
        let split = (0..n)
            .filter(|&l| hi[l] > lo[l])
            .max_by(|&a, &b| influence[a].total_cmp(&influence[b]))
            .unwrap_or(0);
        // Slot 0 (an infimum slot) is unused: the search is driven by slots 1 and 2 only.
        (
            [1.0, kg, (g2 * (1.0 + 1e-12)).sqrt()],
            [1.0, kgs, gs],
            split,
        )
    };
    let (result, boxes, converged) = branch_and_bound(
        &mut eval,
        lo,
        hi,
        opts,
        [false, true, true],
        [false, true, true],
    )?;
    Ok(GravityBounds {
        k_g: result[1],
        g_bar: result[2],
        boxes,
        converged,
    })
}

/// One box evaluation: `(lo, hi)` to (bounds, centre samples, coordinate to split).
type BoxEval<'a> = dyn FnMut(&[f64], &[f64]) -> ([f64; 3], [f64; 3], usize) + 'a;

/// The search: `eval(lo, hi)` returns per-box bounds, centre samples and the coordinate to split. Slot `s` is a
/// supremum when `sup[s]`, else an infimum. Returns the bounds over all leaves, the boxes evaluated and whether the
/// tolerance was met.
fn branch_and_bound(
    eval: &mut BoxEval<'_>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    opts: &RigorOptions,
    sup: [bool; 3],
    active: [bool; 3],
) -> Result<([Bound; 3], usize, bool), RigorError> {
    let mut best = [0.0f64; 3];
    let mut have = false;
    let excess = |b: &[f64; 3], best: &[f64; 3]| -> f64 {
        (0..3)
            .filter(|&s| active[s])
            .map(|s| {
                let scale = best[s].abs().max(f64::MIN_POSITIVE);
                if sup[s] {
                    (b[s] - best[s]) / scale
                } else {
                    (best[s] - b[s]) / scale
                }
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut heap = BinaryHeap::new();
    let mut boxes = 0usize;
    let mut push = |lo: Vec<f64>,
                    hi: Vec<f64>,
                    heap: &mut BinaryHeap<Leaf>,
                    best: &mut [f64; 3],
                    have: &mut bool,
                    boxes: &mut usize|
     -> Result<(), RigorError> {
        let (bounds, samples, split) = eval(&lo, &hi);
        *boxes += 1;
        if bounds.iter().any(|b| !b.is_finite()) {
            return Err(RigorError::NotFinite);
        }
        for s in 0..3 {
            let better = if sup[s] {
                samples[s] > best[s]
            } else {
                samples[s] < best[s]
            };
            if !*have || better {
                best[s] = samples[s];
            }
        }
        *have = true;
        heap.push(Leaf {
            key: f64::INFINITY,
            lo,
            hi,
            bounds,
            split,
        });
        Ok(())
    };
    push(lo, hi, &mut heap, &mut best, &mut have, &mut boxes)?;
    let mut converged = false;
    while let Some(mut leaf) = heap.pop() {
        let e = excess(&leaf.bounds, &best);
        if let Some(top) = heap.peek() {
            if e < top.key {
                // Stale key: re-queue with the current excess (keys only ever decrease).
                leaf.key = e;
                heap.push(leaf);
                continue;
            }
        }
        if e <= opts.tol {
            leaf.key = e;
            heap.push(leaf);
            converged = true;
            break;
        }
        if boxes + 2 > opts.max_boxes || leaf.hi[leaf.split] <= leaf.lo[leaf.split] {
            leaf.key = e;
            heap.push(leaf);
            break;
        }
        let s = leaf.split;
        let m = 0.5 * leaf.lo[s] + 0.5 * leaf.hi[s];
        let (mut hi_a, mut lo_b) = (leaf.hi.clone(), leaf.lo.clone());
        hi_a[s] = m;
        lo_b[s] = m;
        push(leaf.lo, hi_a, &mut heap, &mut best, &mut have, &mut boxes)?;
        push(lo_b, leaf.hi, &mut heap, &mut best, &mut have, &mut boxes)?;
    }
    let mut result = [Bound {
        bound: 0.0,
        sample: 0.0,
    }; 3];
    for s in 0..3 {
        let bound = heap.iter().map(|l| l.bounds[s]).fold(
            if sup[s] {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            },
            |a, b| {
                if sup[s] {
                    a.max(b)
                } else {
                    a.min(b)
                }
            },
        );
        result[s] = Bound {
            bound,
            sample: best[s],
        };
    }
    Ok((result, boxes, converged))
}

#[cfg(test)]
mod tests {
    use super::*;
    use armctl_dynamics::algorithms::{crba::crba, rnea::gravity};
    use armctl_dynamics::model::{urdf, Data};

    const TOL: f64 = 1e-11;

    fn model(name: &str) -> Model {
        let path = format!(
            "{}/../../assets/urdf/{name}.urdf",
            env!("CARGO_MANIFEST_DIR")
        );
        urdf::parse(
            &std::fs::read_to_string(path).unwrap(),
            armctl_dynamics::GRAVITY_Z_UP,
        )
        .unwrap()
    }

    #[test]
    fn generic_algorithms_in_f64_equal_the_engine() {
        for name in ["planar2", "ur5", "panda"] {
            let m = model(name);
            let n = m.nv();
            let mut d = Data::new(&m);
            let mut ws = Ws::<f64>::new(&m);
            let q: Vec<f64> = (0..n).map(|i| 0.7 * i as f64 - 1.3).collect();
            ws.crba(&m, &q);
            let want = crba(&m, &mut d, &q).unwrap();
            for k in 0..n * n {
                assert!((ws.out[k] - want[k]).abs() < TOL, "{name} M[{k}]");
            }
            ws.gravity(&m, &q);
            let want = gravity(&m, &mut d, &q).unwrap();
            for k in 0..n {
                assert!((ws.out[k] - want[k]).abs() < TOL * 100.0, "{name} G[{k}]");
            }
        }
    }

    /// Every sampled `M(q)`, `G(q)` and their central-difference derivatives lie in the enclosures of random boxes.
    #[test]
    fn interval_enclosures_contain_sampled_values() {
        const N: usize = 6;
        const H: f64 = 1e-6;
        const FD_SLACK: f64 = 1e-5;
        let m = model("ur5");
        let mut d = Data::new(&m);
        let mut ws = Ws::<Jet<Interval, N>>::new(&m);
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(5);
        for _ in 0..30 {
            let lo: Vec<f64> = (0..N).map(|_| rng.symmetric(3.0)).collect();
            let w: Vec<f64> = (0..N).map(|_| 0.4 * (rng.symmetric(1.0) + 1.0)).collect();
            let q: Vec<Jet<Interval, N>> = (0..N)
                .map(|i| Jet::var(Interval::new(lo[i], lo[i] + w[i]), i))
                .collect();
            ws.crba(&m, &q);
            let enc_m: Vec<_> = ws.out.clone();
            ws.gravity(&m, &q);
            let enc_g: Vec<_> = ws.out[..N].to_vec();
            for _ in 0..10 {
                let x: Vec<f64> = (0..N)
                    .map(|i| lo[i] + w[i] * 0.5 * (rng.symmetric(1.0) + 1.0))
                    .collect();
                let mx = crba(&m, &mut d, &x).unwrap().to_vec();
                let gx = gravity(&m, &mut d, &x).unwrap().to_vec();
                for k in 0..N * N {
                    assert!(
                        enc_m[k].v.contains(mx[k]),
                        "M[{k}] = {} outside {:?}",
                        mx[k],
                        enc_m[k].v
                    );
                }
                for k in 0..N {
                    assert!(enc_g[k].v.contains(gx[k]), "G[{k}]");
                }
                for l in 0..N {
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[l] += H;
                    xm[l] -= H;
                    let mp = crba(&m, &mut d, &xp).unwrap().to_vec();
                    let mm = crba(&m, &mut d, &xm).unwrap().to_vec();
                    for k in 0..N * N {
                        let fd = (mp[k] - mm[k]) / (2.0 * H);
                        let e = enc_m[k].d[l];
                        assert!(
                            e.lo - FD_SLACK <= fd && fd <= e.hi + FD_SLACK,
                            "dM[{k}]/dq{l} = {fd} outside {e:?}"
                        );
                    }
                }
            }
        }
    }

    /// The polynomial part of a Taylor model at the noise values `e`.
    fn poly_at<const D: usize>(t: &Taylor2<D>, e: &[f64]) -> f64 {
        let mut v = t.c;
        for l in 0..D {
            v += t.a[l] * e[l];
            for k in l..D {
                v += t.b[l][k] * e[l] * e[k];
            }
        }
        v
    }

    #[test]
    fn taylor_models_of_sin_and_cos_enclose_the_functions() {
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(17);
        for _ in 0..2000 {
            let c = rng.symmetric(10.0);
            let w = 0.45 * (rng.symmetric(1.0) + 1.0) + 1e-9;
            // y = x + 0.3 x^2: a model with linear and quadratic parts (and a product's remainder).
            let x = Taylor2::<2>::var(c, w, 0) + Taylor2::var(0.0, 0.01, 1);
            let y = x + (x * x).scale(0.3);
            let (s, co) = y.sin_cos();
            for _ in 0..20 {
                let e = [rng.symmetric(1.0), rng.symmetric(1.0)];
                let xv = c + w * e[0] + 0.01 * e[1];
                let yv = xv + 0.3 * xv * xv;
                assert!(
                    (yv - poly_at(&y, &e)).abs() <= y.r,
                    "y at {e:?}: {yv} vs {} +- {}",
                    poly_at(&y, &e),
                    y.r
                );
                for (f, t) in [(yv.sin(), &s), (yv.cos(), &co)] {
                    assert!(
                        (f - poly_at(t, &e)).abs() <= t.r,
                        "sin/cos at c {c}, w {w}, e {e:?}: {f} vs {} +- {}",
                        poly_at(t, &e),
                        t.r
                    );
                }
            }
        }
    }

    /// `M` of the Taylor-model CRBA encloses the engine's `M` at every sampled point of random boxes.
    fn taylor_crba_encloses<const N: usize>(name: &str) {
        let m = model(name);
        let mut d = Data::new(&m);
        let mut ws = Ws::<Taylor2<N>>::new(&m);
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(23);
        for _ in 0..20 {
            let c: Vec<f64> = (0..N).map(|_| rng.symmetric(3.0)).collect();
            let w: Vec<f64> = (0..N).map(|_| 0.25 * (rng.symmetric(1.0) + 1.0)).collect();
            let q: Vec<Taylor2<N>> = (0..N).map(|i| Taylor2::var(c[i], w[i], i)).collect();
            ws.crba(&m, &q);
            for _ in 0..20 {
                let e: Vec<f64> = (0..N).map(|_| rng.symmetric(1.0)).collect();
                let x: Vec<f64> = (0..N).map(|i| c[i] + w[i] * e[i]).collect();
                let mx = crba(&m, &mut d, &x).unwrap();
                for (k, &v) in mx.iter().enumerate() {
                    let t = &ws.out[k];
                    assert!(
                        (v - poly_at(t, &e)).abs() <= t.r,
                        "{name} M[{k}] = {v} outside {} +- {}",
                        poly_at(t, &e),
                        t.r
                    );
                }
            }
        }
    }

    #[test]
    fn taylor_model_crba_encloses_the_engine() {
        taylor_crba_encloses::<6>("ur5");
        taylor_crba_encloses::<7>("panda");
    }

    #[test]
    fn taylor_eigenvalue_bounds_contain_the_sampled_eigenvalues() {
        const N: usize = 6;
        let m = model("ur5");
        let mut d = Data::new(&m);
        let mut ws = Ws::<Taylor2<N>>::new(&m);
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(29);
        let mut proved = [0; 5];
        for (hk, h) in [0.02, 0.05, 0.1, 0.2, 0.3].into_iter().enumerate() {
            for _ in 0..10 {
                let c: Vec<f64> = (0..N).map(|_| rng.symmetric(3.0)).collect();
                let q: Vec<Taylor2<N>> = (0..N).map(|i| Taylor2::var(c[i], h, i)).collect();
                ws.crba(&m, &q);
                let Some((lo, hi)) = eig_bounds_taylor(&ws.out, N) else {
                    continue;
                };
                proved[hk] += 1;
                // Random points, and vertices (where the extremes of the affine part are).
                for p in 0..200 {
                    let x: Vec<f64> = (0..N)
                        .map(|i| {
                            let e = rng.symmetric(1.0);
                            c[i] + h * if p % 2 == 0 { e } else { e.signum() }
                        })
                        .collect();
                    let mx = crba(&m, &mut d, &x).unwrap().to_vec();
                    let ev = DMatrix::from_row_slice(N, N, &mx).symmetric_eigenvalues();
                    assert!(
                        lo <= ev.min() && ev.max() <= hi,
                        "h {h}: {ev} outside [{lo}, {hi}]"
                    );
                }
            }
        }
        // Seeded: [10, 10, 10, 8, 2] boxes proved per half-width.
        assert!(
            proved[..3] == [10, 10, 10] && proved[3] >= 6,
            "the bound proved lambda_min > 0 in only {proved:?} of 10 boxes per half-width"
        );
    }

    #[test]
    fn interval_sin_cos_enclose_the_functions() {
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(9);
        for _ in 0..2000 {
            let a = rng.symmetric(10.0);
            let w = 3.0 * (rng.symmetric(1.0) + 1.0);
            let (s, c) = Interval::new(a, a + w).sin_cos();
            for k in 0..=20 {
                let x = (a + w * k as f64 / 20.0).min(a + w);
                assert!(
                    s.contains(x.sin()) && c.contains(x.cos()),
                    "x = {x} in [{a}, {}]: sin {} in {s:?}, cos {} in {c:?}",
                    a + w,
                    x.sin(),
                    x.cos()
                );
            }
        }
    }

    /// The smallest and largest eigenvalues of the engine's `M` at `q`.
    fn spectrum_at(m: &Model, d: &mut Data, q: &[f64]) -> (f64, f64) {
        let n = m.nv();
        let mx = crba(m, d, q).unwrap().to_vec();
        let e = DMatrix::from_row_slice(n, n, &mx).symmetric_eigenvalues();
        (e.min(), e.max())
    }

    #[test]
    fn floor_and_ceiling_bracket_every_sampled_spectrum() {
        // Reference values of the bundled arms (their sampled extremes: 0.01583 and 4.73, 0.004414 and 4.53).
        for (name, floor_ref, ceiling_ref) in [
            ("ur5", 1.8616e-3, 12.0115),
            ("panda", 5.2504e-4, 13.3632),
            ("dual_panda", 5.2504e-4, 13.3632),
        ] {
            const REF_TOL: f64 = 1e-4;
            let m = model(name);
            let floor = lambda_min_floor(&m).unwrap();
            let ceiling = lambda_max_ceiling(&m).unwrap();
            assert!(
                (floor / floor_ref - 1.0).abs() < REF_TOL
                    && (ceiling / ceiling_ref - 1.0).abs() < REF_TOL,
                "{name}: floor {floor}, ceiling {ceiling}, expected {floor_ref}, {ceiling_ref}"
            );
            let mut d = Data::new(&m);
            let mut rng = armctl_dynamics::sampling::SplitMix64::new(31);
            for _ in 0..500 {
                let q: Vec<f64> = (0..m.nv())
                    .map(|_| rng.symmetric(std::f64::consts::PI))
                    .collect();
                let (lo, hi) = spectrum_at(&m, &mut d, &q);
                assert!(
                    floor <= lo && hi <= ceiling,
                    "{name}: spectrum [{lo}, {hi}] outside [{floor}, {ceiling}] at {q:?}"
                );
            }
        }
    }

    /// On a planar chain stretched out straight every centre of mass's speed bound is met with equality: the ceiling
    /// is `lambda_max(M(0))`, the largest over all `q` (the thesis arm: 1.2207).
    #[test]
    fn ceiling_is_exact_on_a_straight_planar_chain() {
        const EXACT_TOL: f64 = 1e-10;
        let m = model("planar2");
        let ceiling = lambda_max_ceiling(&m).unwrap();
        let (_, hi) = spectrum_at(&m, &mut Data::new(&m), &[0.0, 0.0]);
        assert!(
            ceiling >= hi && ceiling <= hi * (1.0 + EXACT_TOL),
            "ceiling {ceiling}, lambda_max(M(0)) {hi}"
        );
    }

    /// Bodies without mass whose rotational inertias are isotropic, on parallel axes: `M` is exactly the
    /// rotational energy the floor keeps, and the relaxation's freedom of direction is no freedom, so the floor is
    /// `lambda_min(M)` itself (here constant in `q`).
    #[test]
    fn rotational_floor_is_exact_on_a_chain_of_parallel_axes() {
        // Exact but for the eigenvalue margins (EIG_MARGIN times the norms).
        const EXACT_TOL: f64 = 1e-10;
        let mu = [0.3, 0.05, 0.2, 0.01];
        let mut xml = String::from("<robot name=\"spin\"><link name=\"base\"/>");
        for (k, u) in mu.iter().enumerate() {
            let parent = if k == 0 {
                "base".to_string()
            } else {
                format!("l{k}")
            };
            xml += &format!(
                "<link name=\"l{c}\"><inertial><mass value=\"0\"/><inertia ixx=\"{u}\" iyy=\"{u}\" izz=\"{u}\" \
                 ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link><joint name=\"j{c}\" type=\"revolute\">\
                 <parent link=\"{parent}\"/><child link=\"l{c}\"/><origin xyz=\"0.4 0.1 0\"/><axis xyz=\"0 0 1\"/>\
                 <limit effort=\"1\" velocity=\"1\" lower=\"-3\" upper=\"3\"/></joint>",
                c = k + 1
            );
        }
        xml += "</robot>";
        let m = urdf::parse(&xml, armctl_dynamics::GRAVITY_Z_UP).unwrap();
        let floor = lambda_min_floor(&m).unwrap();
        let mut d = Data::new(&m);
        for q in [[0.0; 4], [0.3, -1.0, 2.0, 0.5]] {
            let lm = spectrum_at(&m, &mut d, &q).0;
            assert!(
                floor <= lm && floor >= lm * (1.0 - EXACT_TOL),
                "floor {floor}, lambda_min {lm}"
            );
        }
    }

    /// A mimic joint's body turns at its multiplier times its coordinate's rate: the floor of the bodies holds for
    /// the coordinates, and the ceiling with the multipliers' magnitudes.
    #[test]
    fn floor_and_ceiling_hold_with_mimic_joints() {
        let link = |name: &str, m: f64, i: [f64; 3]| {
            format!(
                "<link name=\"{name}\"><inertial><origin xyz=\"0.1 0.02 0\"/><mass value=\"{m}\"/><inertia \
                 ixx=\"{}\" iyy=\"{}\" izz=\"{}\" ixy=\"0.001\" ixz=\"0\" iyz=\"0\"/></inertial></link>",
                i[0], i[1], i[2]
            )
        };
        let joint = |name: &str, parent: &str, child: &str, axis: &str, extra: &str| {
            format!(
                "<joint name=\"{name}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
                 <origin xyz=\"0.3 0 0.1\" rpy=\"0.3 0 0\"/><axis xyz=\"{axis}\"/><limit effort=\"1\" velocity=\"1\" \
                 lower=\"-3\" upper=\"3\"/>{extra}</joint>"
            )
        };
        let xml = format!(
            "<robot name=\"mimic\"><link name=\"base\"/>{}{}{}{}{}{}{}</robot>",
            link("a", 2.0, [0.02, 0.03, 0.025]),
            link("b", 1.0, [0.01, 0.012, 0.008]),
            link("c", 0.4, [0.004, 0.003, 0.005]),
            joint("j1", "base", "a", "0 1 0", ""),
            joint("j2", "a", "b", "0 0 1", ""),
            joint(
                "j3",
                "b",
                "c",
                "1 0 0",
                "<mimic joint=\"j2\" multiplier=\"-0.5\" offset=\"0.2\"/>"
            ),
            ""
        );
        let m = urdf::parse(&xml, armctl_dynamics::GRAVITY_Z_UP).unwrap();
        assert!(m.has_mimic() && m.nv() == 2);
        let floor = lambda_min_floor(&m).unwrap();
        let ceiling = lambda_max_ceiling(&m).unwrap();
        let mut d = Data::new(&m);
        let mut rng = armctl_dynamics::sampling::SplitMix64::new(37);
        let mut seen = f64::INFINITY;
        for _ in 0..500 {
            let q: Vec<f64> = (0..2)
                .map(|_| rng.symmetric(std::f64::consts::PI))
                .collect();
            let (lm, hi) = spectrum_at(&m, &mut d, &q);
            seen = seen.min(lm);
            assert!(
                floor > 0.0 && floor <= lm,
                "floor {floor} above lambda_min {lm} at {q:?}"
            );
            assert!(
                hi <= ceiling,
                "ceiling {ceiling} below lambda_max {hi} at {q:?}"
            );
        }
        // Reference values (the floor is loose here: these bodies' translational energy dominates).
        const REF_TOL: f64 = 1e-4;
        assert!(
            (floor / 1.71368e-3 - 1.0).abs() < REF_TOL && seen > 0.0624,
            "floor {floor}, smallest sampled lambda_min {seen}"
        );
    }

    #[test]
    fn rotational_floor_needs_revolute_joints_with_rotational_inertia() {
        // The Panda's fingers are prismatic.
        assert_eq!(lambda_min_floor(&model("panda_fingers")), None);
        assert_eq!(lambda_max_ceiling(&model("panda_fingers")), None);
        let point_masses = "<robot name=\"p\"><link name=\"base\"/><link name=\"a\"><inertial><mass value=\"1\"/>\
            <inertia ixx=\"0\" iyy=\"0\" izz=\"0\" ixy=\"0\" ixz=\"0\" iyz=\"0\"/></inertial></link>\
            <joint name=\"j\" type=\"revolute\"><parent link=\"base\"/><child link=\"a\"/><origin xyz=\"0 0 0\"/>\
            <axis xyz=\"0 0 1\"/><limit effort=\"1\" velocity=\"1\" lower=\"-3\" upper=\"3\"/></joint></robot>";
        let m = urdf::parse(point_masses, armctl_dynamics::GRAVITY_Z_UP).unwrap();
        assert_eq!(lambda_min_floor(&m), None);
    }
}
