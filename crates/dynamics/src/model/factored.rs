//! Parent-from-body transforms kept as a product of elementary steps, for algorithms that move many quantities
//! across each joint (CRBA).
//!
//! `X = translate(p) . R_origin . R_joint`. Most URDF joints turn about a coordinate axis of their own frame
//! (`axis = 0 0 1`, `1 0 0`, `0 -1 0`, ...), and most origins are the identity or a turn about one coordinate axis
//! (`rpy` with two zero angles, e.g. the `+-pi/2` twists of the Panda and the UR5). A turn about coordinate axis `k`
//! mixes only the two other coordinates, so applying it to a vector costs 4 multiplications instead of 9, and to a
//! symmetric matrix about 15 instead of 75. Origins of any other rotation are multiplied in as one full matrix
//! together with the joint's turn, exactly as `parent_from_body` forms it.
//!
//! The structure (which axis, which kind of origin) depends only on the joint's axis and origin rotation, so
//! the model's [`super::Topology`] classifies every joint once ([`JointStructure`]); the angles are read from `q` and from the
//! origin matrix at every call. The steps reproduce `parent_from_body` up to rounding (tested).

use super::spatial::{axis_angle, rotate_symmetric, Inertia};
use super::{Joint, JointType};
use nalgebra::{Matrix3, Vector3};

/// How the origin rotation of a joint is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OriginKind {
    /// Exactly the identity.
    Identity,
    /// Exactly a turn about coordinate axis `k` (0, 1, 2 = x, y, z): entries `(k, k) = 1`, zeros in row and column
    /// `k` elsewhere, and the 2 x 2 block of a rotation.
    Axis(usize),
    /// Any other rotation.
    General,
}

/// How the joint itself moves its body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionKind {
    /// Revolute about `sign * e_k`, `sign = +-1`.
    RevoluteAxis {
        /// Coordinate axis 0, 1, 2.
        k: usize,
        /// `+1.0` or `-1.0`.
        sign: f64,
    },
    /// Revolute about any other unit axis.
    Revolute,
    /// Prismatic along the joint axis.
    Prismatic,
}

/// The structure of one joint's parent-from-body transform, found once per model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointStructure {
    /// The origin's rotation.
    pub origin: OriginKind,
    /// The joint's motion.
    pub motion: MotionKind,
}

/// Classifies the joint (exact comparisons only; anything else takes the general path).
pub fn classify(j: &Joint) -> JointStructure {
    let r = &j.origin.rot;
    let axis_origin = (0..3).find(|&k| {
        let (u, w) = ((k + 1) % 3, (k + 2) % 3);
        r[(k, k)] == 1.0
            && r[(k, u)] == 0.0
            && r[(k, w)] == 0.0
            && r[(u, k)] == 0.0
            && r[(w, k)] == 0.0
            && r[(u, u)] == r[(w, w)]
            && r[(w, u)] == -r[(u, w)]
    });
    let origin = if *r == Matrix3::identity() {
        OriginKind::Identity
    } else if let Some(k) = axis_origin {
        OriginKind::Axis(k)
    } else {
        OriginKind::General
    };
    let a = &j.axis;
    let motion = match j.kind {
        JointType::Prismatic => MotionKind::Prismatic,
        JointType::Revolute => (0..3)
            .find(|&k| a[k].abs() == 1.0 && a[(k + 1) % 3] == 0.0 && a[(k + 2) % 3] == 0.0)
            .map_or(MotionKind::Revolute, |k| MotionKind::RevoluteAxis {
                k,
                sign: a[k],
            }),
    };
    JointStructure { origin, motion }
}

/// A turn in the coordinate plane `(U, W)` by cosine `c` and sine `s`: `x_U' = c x_U - s x_W`,
/// `x_W' = s x_U + c x_W`, the third coordinate `K` unchanged (a right-handed turn about `e_K` with `(K, U, W)`
/// cyclic). The indices are constants so that the vectors stay in registers.
#[inline(always)]
fn plane_vec<const U: usize, const W: usize>(c: f64, s: f64, x: &mut Vector3<f64>) {
    (x[U], x[W]) = turn(c, s, x[U], x[W]);
}

/// The two mixed coordinates of [`plane_vec`]: `(c x_u - s x_w, s x_u + c x_w)`.
#[inline(always)]
fn turn(c: f64, s: f64, xu: f64, xw: f64) -> (f64, f64) {
    (c * xu - s * xw, s * xu + c * xw)
}

/// `R I R^T` for symmetric `I` and the turn of [`plane_vec`] (written back symmetric).
#[inline(always)]
fn plane_sym<const K: usize, const U: usize, const W: usize>(c: f64, s: f64, i: &mut Matrix3<f64>) {
    let (a, b, d) = (i[(U, U)], i[(W, W)], i[(U, W)]);
    let (e, f) = (i[(U, K)], i[(W, K)]);
    let (cc, ss, cs) = (c * c, s * s, c * s);
    let t = 2.0 * cs * d;
    let uu = cc * a + ss * b - t;
    let ww = ss * a + cc * b + t;
    let uw = cs * (a - b) + (cc - ss) * d;
    let uk = c * e - s * f;
    let wk = s * e + c * f;
    i[(U, U)] = uu;
    i[(W, W)] = ww;
    i[(U, W)] = uw;
    i[(W, U)] = uw;
    i[(U, K)] = uk;
    i[(K, U)] = uk;
    i[(W, K)] = wk;
    i[(K, W)] = wk;
}

/// One rotation step: nothing, a turn about `e_x`, `e_y` or `e_z` by `(cos, sin)`, or a full matrix.
#[derive(Debug, Clone, Copy)]
enum Rot {
    None,
    X(f64, f64),
    Y(f64, f64),
    Z(f64, f64),
    Matrix(Matrix3<f64>),
}

impl Rot {
    /// The turn about `e_k` with cosine `c` and sine `s`.
    #[inline(always)]
    fn about(k: usize, c: f64, s: f64) -> Self {
        match k {
            0 => Rot::X(c, s),
            1 => Rot::Y(c, s),
            _ => Rot::Z(c, s),
        }
    }

    /// `R h` and `R I R^T` (symmetric `I`).
    #[inline(always)]
    fn inertia(&self, h: &mut Vector3<f64>, i: &mut Matrix3<f64>) {
        match *self {
            Rot::None => {}
            Rot::X(c, s) => {
                plane_vec::<1, 2>(c, s, h);
                plane_sym::<0, 1, 2>(c, s, i);
            }
            Rot::Y(c, s) => {
                plane_vec::<2, 0>(c, s, h);
                plane_sym::<1, 2, 0>(c, s, i);
            }
            Rot::Z(c, s) => {
                plane_vec::<0, 1>(c, s, h);
                plane_sym::<2, 0, 1>(c, s, i);
            }
            Rot::Matrix(r) => {
                *h = r * *h;
                *i = rotate_symmetric(&r, i);
            }
        }
    }
}

/// A rotation step with its kind known at compile time, so that a loop over many columns carries no branch
/// ([`Factored::move_columns`]).
trait Step: Copy {
    /// `x <- R x` for `L` vectors at once (`x[a][l]`: coordinate `a` of vector `l`).
    fn vec<const L: usize>(self, x: &mut [[f64; L]; 3]);
}

#[derive(Clone, Copy)]
struct NoTurn;
#[derive(Clone, Copy)]
struct Turn<const U: usize, const W: usize>(f64, f64);
#[derive(Clone, Copy)]
struct Full(Matrix3<f64>);

impl Step for NoTurn {
    #[inline(always)]
    fn vec<const L: usize>(self, _: &mut [[f64; L]; 3]) {}
}
impl<const U: usize, const W: usize> Step for Turn<U, W> {
    #[inline(always)]
    fn vec<const L: usize>(self, x: &mut [[f64; L]; 3]) {
        let (c, s) = (self.0, self.1);
        for l in 0..L {
            (x[U][l], x[W][l]) = turn(c, s, x[U][l], x[W][l]);
        }
    }
}
impl Step for Full {
    #[inline(always)]
    fn vec<const L: usize>(self, x: &mut [[f64; L]; 3]) {
        let r = &self.0;
        for l in 0..L {
            let (a, b, c) = (x[0][l], x[1][l], x[2][l]);
            x[0][l] = r[(0, 0)] * a + r[(0, 1)] * b + r[(0, 2)] * c;
            x[1][l] = r[(1, 0)] * a + r[(1, 1)] * b + r[(1, 2)] * c;
            x[2][l] = r[(2, 0)] * a + r[(2, 1)] * b + r[(2, 2)] * c;
        }
    }
}

impl Step for Rot {
    #[inline(always)]
    fn vec<const L: usize>(self, x: &mut [[f64; L]; 3]) {
        match self {
            Rot::None => {}
            Rot::X(c, s) => Turn::<1, 2>(c, s).vec(x),
            Rot::Y(c, s) => Turn::<2, 0>(c, s).vec(x),
            Rot::Z(c, s) => Turn::<0, 1>(c, s).vec(x),
            Rot::Matrix(r) => Full(r).vec(x),
        }
    }
}

/// Forces stored by component: `cols[0..3]` the moments, `cols[3..6]` the forces, one entry per column, all of
/// the same length.
pub type Columns<'a> = [&'a mut [f64]; 6];

/// Moves the `L` columns starting at `c0` to the parent frame: `x <- b a x` for both halves, then `n += pos x f`.
#[inline(always)]
fn move_lanes<A: Step, B: Step, const L: usize>(
    a: A,
    b: B,
    pos: &Vector3<f64>,
    cols: &mut Columns<'_>,
    c0: usize,
) {
    let mut n = [[0.0; L]; 3];
    let mut f = [[0.0; L]; 3];
    for r in 0..3 {
        n[r].copy_from_slice(&cols[r][c0..c0 + L]);
        f[r].copy_from_slice(&cols[r + 3][c0..c0 + L]);
    }
    a.vec(&mut n);
    a.vec(&mut f);
    b.vec(&mut n);
    b.vec(&mut f);
    let (px, py, pz) = (pos.x, pos.y, pos.z);
    for l in 0..L {
        n[0][l] += py * f[2][l] - pz * f[1][l];
        n[1][l] += pz * f[0][l] - px * f[2][l];
        n[2][l] += px * f[1][l] - py * f[0][l];
    }
    for r in 0..3 {
        cols[r][c0..c0 + L].copy_from_slice(&n[r]);
        cols[r + 3][c0..c0 + L].copy_from_slice(&f[r]);
    }
}

/// Moves every column of `cols` to the parent frame, two at a time (one SSE2 register per coordinate pair).
#[inline(always)]
fn move_all<A: Step, B: Step>(a: A, b: B, pos: &Vector3<f64>, mut cols: Columns<'_>) {
    let len = cols[0].len();
    let mut c = 0;
    while c + 2 <= len {
        move_lanes::<A, B, 2>(a, b, pos, &mut cols, c);
        c += 2;
    }
    if c < len {
        move_lanes::<A, B, 1>(a, b, pos, &mut cols, c);
    }
}

/// The parent-from-body transform of one joint at one position, as steps: the joint's turn (`first`), then the
/// origin's rotation (`second`), then the translation `pos` (child origin in parent coordinates).
#[derive(Debug, Clone, Copy)]
pub struct Factored {
    first: Rot,
    second: Rot,
    pos: Vector3<f64>,
}

impl Factored {
    /// The transform of joint `j` (structure `st`, from [`classify`]) at position `q`.
    #[inline(always)]
    pub fn new(j: &Joint, st: &JointStructure, q: f64) -> Self {
        Self::with_sin_cos(j, st, q, crate::trig::sin_cos(q))
    }

    /// [`Factored::new`] with `(sin q, cos q)` given (used only by a revolute joint about a coordinate axis).
    /// Inlined: returned through memory, its steps were written in pieces and read back whole (a store-forwarding
    /// stall in CRBA's loop).
    #[inline(always)]
    pub fn with_sin_cos(j: &Joint, st: &JointStructure, q: f64, sin_cos: (f64, f64)) -> Self {
        let o = &j.origin;
        let origin = match st.origin {
            OriginKind::Identity => Rot::None,
            // Cosine and sine at (u, u) and (w, u) for (k, u, w) cyclic.
            OriginKind::Axis(0) => Rot::X(o.rot[(1, 1)], o.rot[(2, 1)]),
            OriginKind::Axis(1) => Rot::Y(o.rot[(2, 2)], o.rot[(0, 2)]),
            OriginKind::Axis(_) => Rot::Z(o.rot[(0, 0)], o.rot[(1, 0)]),
            OriginKind::General => Rot::Matrix(o.rot),
        };
        match st.motion {
            MotionKind::Prismatic => Factored {
                first: Rot::None,
                second: origin,
                pos: o.pos + o.rot * (j.axis * q),
            },
            MotionKind::RevoluteAxis { k, sign } if st.origin != OriginKind::General => {
                let (s, c) = sin_cos;
                Factored {
                    first: Rot::about(k, c, s * sign),
                    second: origin,
                    pos: o.pos,
                }
            }
            MotionKind::RevoluteAxis { .. } => Factored {
                first: Rot::None,
                second: Rot::Matrix(super::parent_from_body(j, q).rot),
                pos: o.pos,
            },
            MotionKind::Revolute => Factored {
                first: Rot::None,
                second: Rot::Matrix(o.rot * axis_angle(&j.axis, q)),
                pos: o.pos,
            },
        }
    }

    /// Every force of `cols` (stored by component) expressed in parent coordinates: `f' = R f`,
    /// `n' = R n + p x f'`. The kinds of the two
    /// rotation steps are matched once for all the columns, so that the loop is straight-line code.
    #[inline(always)]
    pub fn move_columns(&self, cols: Columns<'_>) {
        let p = &self.pos;
        // Straight-line loops for a joint turn about a coordinate axis with an origin that is the identity or a
        // turn about a coordinate axis; any other pair of steps takes one loop that branches per column.
        macro_rules! second {
            ($a:expr) => {
                match self.second {
                    Rot::None => move_all($a, NoTurn, p, cols),
                    Rot::X(c, s) => move_all($a, Turn::<1, 2>(c, s), p, cols),
                    Rot::Y(c, s) => move_all($a, Turn::<2, 0>(c, s), p, cols),
                    Rot::Z(c, s) => move_all($a, Turn::<0, 1>(c, s), p, cols),
                    Rot::Matrix(_) => move_all(self.first, self.second, p, cols),
                }
            };
        }
        match self.first {
            Rot::X(c, s) => second!(Turn::<1, 2>(c, s)),
            Rot::Y(c, s) => second!(Turn::<2, 0>(c, s)),
            Rot::Z(c, s) => second!(Turn::<0, 1>(c, s)),
            Rot::None | Rot::Matrix(_) => move_all(self.first, self.second, p, cols),
        }
    }

    /// The same inertia expressed in the parent frame: rotated (`h' = R h`, `I' = R I R^T`), then its origin
    /// moved by `-p` (`h'' = h' + m p`, `I'' = I' + 2 (p . z) 1 - (p z^T + z p^T)` with `z = h' + m p / 2`).
    #[inline(always)]
    pub fn inertia_to_parent(&self, ic: &Inertia) -> Inertia {
        let (mut h, mut i) = (ic.h, ic.i);
        self.first.inertia(&mut h, &mut i);
        self.second.inertia(&mut h, &mut i);
        Inertia::shifted(ic.m, &h, &i, &self.pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::spatial::{rpy, Transform};
    use crate::model::{parent_from_body, Joint, JointType};

    /// Rounding-level agreement with the full-matrix transforms.
    const TOL: f64 = 1e-13;

    fn joint(kind: JointType, axis: Vector3<f64>, rot: Matrix3<f64>) -> Joint {
        Joint {
            name: "j".into(),
            kind,
            continuous: false,
            axis,
            parent: None,
            origin: Transform {
                rot,
                pos: Vector3::new(0.3, -0.2, 0.45),
            },
            limits: None,
            effort: None,
            velocity: None,
            damping: 0.0,
            friction: 0.0,
            mimic: None,
        }
    }

    #[test]
    fn steps_reproduce_the_full_transform() {
        let skew = Vector3::new(0.3, -0.5, 0.8).normalize();
        let axes = [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
            -Vector3::z(),
            skew,
        ];
        let rots = [
            (Matrix3::identity(), OriginKind::Identity),
            (
                rpy(-std::f64::consts::FRAC_PI_2, 0.0, 0.0),
                OriginKind::Axis(0),
            ),
            (rpy(0.0, 1.2, 0.0), OriginKind::Axis(1)),
            (rpy(0.0, 0.0, -0.785), OriginKind::Axis(2)),
            (rpy(0.2, -0.4, 1.1), OriginKind::General),
        ];
        let ic = Inertia::from_com(
            2.5,
            &Vector3::new(0.05, -0.1, 0.2),
            &Matrix3::new(0.3, 0.01, -0.02, 0.01, 0.25, 0.03, -0.02, 0.03, 0.2),
        );
        let (n, f) = (Vector3::new(0.7, -1.3, 2.1), Vector3::new(-0.4, 0.9, 1.6));
        let mut checked = 0;
        for kind in [JointType::Revolute, JointType::Prismatic] {
            for axis in &axes {
                for (rot, origin) in &rots {
                    let j = joint(kind, *axis, *rot);
                    let st = classify(&j);
                    assert_eq!(st.origin, *origin);
                    let straight = kind == JointType::Revolute && axis != &skew;
                    assert_eq!(
                        matches!(st.motion, MotionKind::RevoluteAxis { .. }),
                        straight
                    );
                    for q in [-2.7, -0.4, 0.0, 0.9, 3.1] {
                        let x = parent_from_body(&j, q);
                        let fx = Factored::new(&j, &st, q);
                        // Three columns (a pair and a single) by component: column k is (n, f) * (k + 1).
                        let mut store = [[0.0; 3]; 6];
                        for (r, row) in store.iter_mut().enumerate() {
                            for (k, e) in row.iter_mut().enumerate() {
                                *e = if r < 3 { n[r] } else { f[r - 3] } * (k + 1) as f64;
                            }
                        }
                        let [s0, s1, s2, s3, s4, s5] = &mut store;
                        fx.move_columns([s0, s1, s2, s3, s4, s5]);
                        for k in 0..3 {
                            let w = (k + 1) as f64;
                            let m = x.force_to_parent(&(n * w), &(f * w));
                            for r in 0..3 {
                                assert!((store[r][k] - m.0[r]).abs() < TOL);
                                assert!((store[r + 3][k] - m.1[r]).abs() < TOL);
                            }
                        }
                        let (a, b) = (ic.to_parent(&x), fx.inertia_to_parent(&ic));
                        assert!((a.m - b.m).abs() < TOL);
                        assert!((a.h - b.h).norm() < TOL);
                        assert!(
                            (a.i - b.i).norm() < TOL,
                            "{:?} {:?} {q}: {}",
                            axis,
                            origin,
                            a.i - b.i
                        );
                        assert_eq!(b.i, b.i.transpose());
                        checked += 1;
                    }
                }
            }
        }
        assert_eq!(checked, 2 * 7 * 5 * 5);
    }
}
