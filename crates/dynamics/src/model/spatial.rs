//! Spatial algebra in 3-vector pairs (Featherstone's conventions, without 6 x 6 matrices).
//!
//! A motion vector is `(w, v)`: angular velocity and the linear velocity of the frame origin. A force vector is
//! `(n, f)`: moment about the frame origin and force. A [`Transform`] from frame `p` to frame `c` is the rotation
//! `rot` (axes of `c` in `p`) and the origin `pos` of `c` in `p`.

use nalgebra::{Matrix3, Vector3};

/// A motion `(w, v)` or force `(n, f)` vector as its two halves.
pub type Pair = (Vector3<f64>, Vector3<f64>);

/// A rigid transform: child axes `rot` and child origin `pos`, both expressed in the parent frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Rotation: columns are the child's axes in parent coordinates.
    pub rot: Matrix3<f64>,
    /// Child origin in parent coordinates.
    pub pos: Vector3<f64>,
}

impl Transform {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }

    /// `self` followed by `next` (next expressed in self's child frame).
    pub fn then(&self, next: &Transform) -> Transform {
        Transform {
            rot: self.rot * next.rot,
            pos: self.pos + self.rot * next.pos,
        }
    }

    /// A motion vector in parent coordinates, expressed in child coordinates.
    #[inline]
    pub fn motion_to_child(
        &self,
        w: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let e = self.rot.transpose();
        (e * w, e * (v - self.pos.cross(w)))
    }

    /// A force vector in child coordinates, expressed in parent coordinates.
    #[inline]
    pub fn force_to_parent(
        &self,
        n: &Vector3<f64>,
        f: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let fp = self.rot * f;
        (self.rot * n + self.pos.cross(&fp), fp)
    }
}

/// Rotation of URDF `rpy`: `Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    let k = axis.cross_matrix();
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// `R I R^T` for symmetric `I`: the six distinct entries `r_a . (I r_b)` with the rows `r_a` of `R`.
#[inline]
pub fn rotate_symmetric(r: &Matrix3<f64>, i: &Matrix3<f64>) -> Matrix3<f64> {
    let rt = r.transpose();
    let irt = i * rt;
    let e = |a: usize, b: usize| rt.column(a).dot(&irt.column(b));
    let (e01, e02, e12) = (e(0, 1), e(0, 2), e(1, 2));
    Matrix3::new(e(0, 0), e01, e02, e01, e(1, 1), e12, e02, e12, e(2, 2))
}

/// `|x|^2 I - x x^T`.
fn k_matrix(x: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * x.norm_squared() - x * x.transpose()
}

/// Spatial inertia about a frame's origin: mass `m`, first moment `h = m c` and rotational inertia `i` about the
/// origin, all in that frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass (kg).
    pub m: f64,
    /// First moment `m c` (kg m).
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin (kg m^2).
    pub i: Matrix3<f64>,
}

impl Inertia {
    /// Zero inertia.
    pub fn zero() -> Self {
        Self {
            m: 0.0,
            h: Vector3::zeros(),
            i: Matrix3::zeros(),
        }
    }

    /// From mass, centre of mass `c` and rotational inertia `i_com` about the centre of mass (frame axes).
    pub fn from_com(m: f64, c: &Vector3<f64>, i_com: &Matrix3<f64>) -> Self {
        Self {
            m,
            h: c * m,
            i: i_com + k_matrix(c) * m,
        }
    }

    /// The same inertia expressed in the parent frame of `x` (the inertia lives in `x`'s child frame): rotated
    /// (`h' = R h`, `I' = R I R^T`, [`rotate_symmetric`]), then moved to the parent origin ([`Self::shifted`]).
    #[inline]
    pub fn to_parent(&self, x: &Transform) -> Inertia {
        Inertia::shifted(
            self.m,
            &(x.rot * self.h),
            &rotate_symmetric(&x.rot, &self.i),
            &x.pos,
        )
    }

    /// The inertia of mass `m` whose first moment `h` and rotational inertia `i` are taken about a point `-p` (in
    /// the axes of the result), re-expressed about the origin: `h' = h + m p` and
    /// `I' = I + 2 (p . z) 1 - (p z^T + z p^T)` with `z = h + m p / 2` (the parallel-axis shift of the first moment
    /// and the mass in one symmetric term).
    #[inline(always)]
    pub fn shifted(m: f64, h: &Vector3<f64>, i: &Matrix3<f64>, p: &Vector3<f64>) -> Inertia {
        let z = h + p * (0.5 * m);
        let pz = 2.0 * p.dot(&z);
        let e = |a: usize, b: usize| i[(a, b)] - (p[a] * z[b] + z[a] * p[b]);
        let (e00, e11, e22) = (e(0, 0) + pz, e(1, 1) + pz, e(2, 2) + pz);
        let (e01, e02, e12) = (e(0, 1), e(0, 2), e(1, 2));
        Inertia {
            m,
            h: h + p * m,
            i: Matrix3::new(e00, e01, e02, e01, e11, e12, e02, e12, e22),
        }
    }

    /// Sum of two inertias in the same frame.
    pub fn add(&self, o: &Inertia) -> Inertia {
        Inertia {
            m: self.m + o.m,
            h: self.h + o.h,
            i: self.i + o.i,
        }
    }

    /// The momentum `I (w, v)`: `(i w + h x v, m v - h x w)`.
    #[inline]
    pub fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (self.i * w + self.h.cross(v), v * self.m - self.h.cross(w))
    }
}

/// A symmetric 6 x 6 spatial inertia kept as its 3 x 3 blocks, `[[a, b], [b^T, c]]` (`a`, `c` symmetric), acting
/// on a motion `(w, v)` as the force `(a w + b v, b^T w + c v)`: the articulated inertias of ABA. A rigid body's
/// inertia is `a = i`, `b = [h]x`, `c = m 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Articulated {
    /// Angular-angular block (symmetric).
    pub a: Matrix3<f64>,
    /// Angular-linear block.
    pub b: Matrix3<f64>,
    /// Linear-linear block (symmetric).
    pub c: Matrix3<f64>,
}

impl Articulated {
    /// Zero inertia.
    pub fn zero() -> Self {
        Self {
            a: Matrix3::zeros(),
            b: Matrix3::zeros(),
            c: Matrix3::zeros(),
        }
    }

    /// The rigid body's inertia in block form.
    #[inline]
    pub fn of(i: &Inertia) -> Self {
        Self {
            a: i.i,
            b: i.h.cross_matrix(),
            c: Matrix3::from_diagonal_element(i.m),
        }
    }

    /// The force `(a w + b v, b^T w + c v)`.
    #[inline(always)]
    pub fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (self.a * w + self.b * v, self.b.tr_mul(w) + self.c * v)
    }

    /// `self - (un, uf) (un, uf)^T / d` (a rank-one update, kept symmetric).
    #[inline(always)]
    pub fn minus_outer(&self, un: &Vector3<f64>, uf: &Vector3<f64>, d: f64) -> Self {
        let (sn, sf) = (un / d, uf / d);
        Self {
            a: self.a - sn * un.transpose(),
            b: self.b - sn * uf.transpose(),
            c: self.c - sf * uf.transpose(),
        }
    }

    /// `X^T self X` for the motion transform `X` from parent to child of `x` (`[[E, 0], [-E [r]x, E]]`,
    /// `E = rot^T`, `r = pos`): the same inertia seen from the parent. Rotated, `a1 = R a R^T` and alike with
    /// `R = rot`; then moved by `r`: `a2 = a1 + [r]x b1^T - b1 [r]x - [r]x c1 [r]x`, `b2 = b1 + [r]x c1`, `c2 = c1`.
    #[inline(always)]
    pub fn to_parent(&self, x: &Transform) -> Self {
        let r = &x.rot;
        let a1 = rotate_symmetric(r, &self.a);
        let b1 = r * self.b * r.transpose();
        let c1 = rotate_symmetric(r, &self.c);
        let rx = x.pos.cross_matrix();
        let rc = rx * c1;
        let t = rx * b1.transpose();
        Self {
            a: a1 + t + t.transpose() - rc * rx,
            b: b1 + rc,
            c: c1,
        }
    }

    /// The sum of two inertias in the same frame.
    #[inline(always)]
    pub fn add(&self, o: &Self) -> Self {
        Self {
            a: self.a + o.a,
            b: self.b + o.b,
            c: self.c + o.c,
        }
    }
}
