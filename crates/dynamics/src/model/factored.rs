//! Parent-from-body transforms kept as a product of elementary steps, for algorithms that move many quantities
//! across each joint (CRBA).
//!
//! `X = translate(p) . R_origin . R_joint`. Most URDF joints turn about a coordinate axis of their own frame
//! (`axis = 0 0 1`, `1 0 0`, `0 -1 0`, ...), and most origins are the identity or a turn about one coordinate axis
//! (`rpy` with two zero angles, e.g. the `+-pi/2` twists of the Panda and the UR5). A turn about coordinate axis `k`
//! mixes only the two other coordinates, so applying it to a vector costs 4 multiplications instead of 9, and to a
//! symmetric matrix about 15 instead of 75. Origins of any other rotation are multiplied in as one full matrix
//! together with the joint's turn, exactly as [`super::parent_from_body`] forms it.
//!
//! The structure (which axis, which kind of origin) depends only on the joint's axis and origin rotation, so
//! [`super::Data::new`] classifies every joint once ([`JointStructure`]); the angles are read from `q` and from the
//! origin matrix at every call. The steps reproduce [`super::parent_from_body`] up to rounding (tested).

use super::spatial::{axis_angle, Inertia};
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
    let (xu, xw) = (x[U], x[W]);
    x[U] = c * xu - s * xw;
    x[W] = s * xu + c * xw;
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

    /// `R a` and `R b`.
    #[inline(always)]
    fn vec2(&self, a: &mut Vector3<f64>, b: &mut Vector3<f64>) {
        match *self {
            Rot::None => {}
            Rot::X(c, s) => {
                plane_vec::<1, 2>(c, s, a);
                plane_vec::<1, 2>(c, s, b);
            }
            Rot::Y(c, s) => {
                plane_vec::<2, 0>(c, s, a);
                plane_vec::<2, 0>(c, s, b);
            }
            Rot::Z(c, s) => {
                plane_vec::<0, 1>(c, s, a);
                plane_vec::<0, 1>(c, s, b);
            }
            Rot::Matrix(r) => {
                *a = r * *a;
                *b = r * *b;
            }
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

/// `R I R^T` for symmetric `I`: the six distinct entries `r_a . (I r_b)` with the rows `r_a` of `R`.
#[inline]
pub(crate) fn rotate_symmetric(r: &Matrix3<f64>, i: &Matrix3<f64>) -> Matrix3<f64> {
    let rt = r.transpose();
    let irt = i * rt;
    let e = |a: usize, b: usize| rt.column(a).dot(&irt.column(b));
    let (e01, e02, e12) = (e(0, 1), e(0, 2), e(1, 2));
    Matrix3::new(e(0, 0), e01, e02, e01, e(1, 1), e12, e02, e12, e(2, 2))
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
        let o = &j.origin;
        let origin = match st.origin {
            OriginKind::Identity => Rot::None,
            OriginKind::Axis(k) => {
                let (u, w) = ((k + 1) % 3, (k + 2) % 3);
                Rot::about(k, o.rot[(u, u)], o.rot[(w, u)])
            }
            OriginKind::General => Rot::Matrix(o.rot),
        };
        match st.motion {
            MotionKind::Prismatic => Factored {
                first: Rot::None,
                second: origin,
                pos: o.pos + o.rot * (j.axis * q),
            },
            MotionKind::RevoluteAxis { k, sign } if st.origin != OriginKind::General => {
                let (s, c) = crate::trig::sin_cos(q);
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

    /// A force `(n, f)` in body coordinates, expressed in parent coordinates: `f' = R f`, `n' = R n + p x f'`.
    #[inline(always)]
    pub fn force_to_parent(
        &self,
        n: &Vector3<f64>,
        f: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (mut n, mut f) = (*n, *f);
        self.first.vec2(&mut n, &mut f);
        self.second.vec2(&mut n, &mut f);
        (n + self.pos.cross(&f), f)
    }

    /// The same inertia expressed in the parent frame: rotated (`h' = R h`, `I' = R I R^T`), then its origin
    /// moved by `-p` (`h'' = h' + m p`, `I'' = I' + 2 (p . z) 1 - (p z^T + z p^T)` with `z = h' + m p / 2`).
    #[inline(always)]
    pub fn inertia_to_parent(&self, ic: &Inertia) -> Inertia {
        let (mut h, mut i) = (ic.h, ic.i);
        self.first.inertia(&mut h, &mut i);
        self.second.inertia(&mut h, &mut i);
        let p = &self.pos;
        let z = h + p * (0.5 * ic.m);
        let pz = 2.0 * p.dot(&z);
        let e = |a: usize, b: usize| p[a] * z[b] + z[a] * p[b];
        let (e01, e02, e12) = (e(0, 1), e(0, 2), e(1, 2));
        i[(0, 0)] += pz - e(0, 0);
        i[(1, 1)] += pz - e(1, 1);
        i[(2, 2)] += pz - e(2, 2);
        i[(0, 1)] -= e01;
        i[(1, 0)] -= e01;
        i[(0, 2)] -= e02;
        i[(2, 0)] -= e02;
        i[(1, 2)] -= e12;
        i[(2, 1)] -= e12;
        Inertia {
            m: ic.m,
            h: h + p * ic.m,
            i,
        }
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
                        let (a, b) = (x.force_to_parent(&n, &f), fx.force_to_parent(&n, &f));
                        assert!((a.0 - b.0).norm() < TOL && (a.1 - b.1).norm() < TOL);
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
