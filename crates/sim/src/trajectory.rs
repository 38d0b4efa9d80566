//! Recorded samples of a run, stored column by column (`n` values per sample for joint quantities).

/// The recorded trajectory. Joint quantities hold `n` values per sample, sample-major
/// (`q[i * n + j]` is joint `j` at sample `i`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Number of joints.
    pub n: usize,
    /// Sample times (s).
    pub t: Vec<f64>,
    /// Joint positions `q` (rad).
    pub q: Vec<f64>,
    /// Desired positions `q_d` (rad).
    pub q_ref: Vec<f64>,
    /// Joint velocities `q'` (rad/s).
    pub v: Vec<f64>,
    /// Desired velocities `q_d'` (rad/s).
    pub v_ref: Vec<f64>,
    /// Applied joint torques (N m).
    pub tau: Vec<f64>,
    /// Tip position in the world (m).
    pub tip: Vec<[f64; 3]>,
    /// Tip position of the reference configuration `FK(q_d)` (m).
    pub tip_ref: Vec<[f64; 3]>,
    /// Lyapunov function `V` of thesis eq. 4.3.7 (with the run's `alpha`).
    pub lyapunov: Vec<f64>,
    /// Largest `|tau_j|` per joint over every applied torque of the run, not only the recorded ones (N m): every
    /// held sample under sampled control, every accepted integrator step under continuous control.
    pub tau_peak: Vec<f64>,
    /// Seconds each joint spent at its torque limit, over every applied torque (held samples times their hold;
    /// under continuous control, the accepted steps with the limit crossings located on the dense output).
    pub time_saturated: Vec<f64>,
}

impl Trajectory {
    /// An empty trajectory for `n` joints with room for `samples` samples.
    pub fn with_capacity(n: usize, samples: usize) -> Self {
        let mut t = Self {
            n,
            ..Self::default()
        };
        t.reset(n, samples);
        t
    }

    /// Clears the samples, keeping (and if needed growing) the allocation.
    pub fn reset(&mut self, n: usize, samples: usize) {
        self.n = n;
        for col in [
            &mut self.q,
            &mut self.q_ref,
            &mut self.v,
            &mut self.v_ref,
            &mut self.tau,
        ] {
            col.clear();
            col.reserve(n * samples);
        }
        self.t.clear();
        self.t.reserve(samples);
        self.lyapunov.clear();
        self.lyapunov.reserve(samples);
        self.tip.clear();
        self.tip.reserve(samples);
        self.tip_ref.clear();
        self.tip_ref.reserve(samples);
        for col in [&mut self.tau_peak, &mut self.time_saturated] {
            col.clear();
            col.resize(n, 0.0);
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether no sample is recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    fn row(col: &[f64], n: usize, i: usize) -> &[f64] {
        &col[i * n..(i + 1) * n]
    }

    /// `q` at sample `i` (n).
    pub fn q_at(&self, i: usize) -> &[f64] {
        Self::row(&self.q, self.n, i)
    }

    /// `q_d` at sample `i` (n).
    pub fn q_ref_at(&self, i: usize) -> &[f64] {
        Self::row(&self.q_ref, self.n, i)
    }

    /// `q'` at sample `i` (n).
    pub fn v_at(&self, i: usize) -> &[f64] {
        Self::row(&self.v, self.n, i)
    }

    /// `q_d'` at sample `i` (n).
    pub fn v_ref_at(&self, i: usize) -> &[f64] {
        Self::row(&self.v_ref, self.n, i)
    }

    /// Torque at sample `i` (n).
    pub fn tau_at(&self, i: usize) -> &[f64] {
        Self::row(&self.tau, self.n, i)
    }

    /// Position error `e_j = q_j - q_d,j` of joint `j` at sample `i`.
    pub fn error(&self, i: usize, j: usize) -> f64 {
        self.q[i * self.n + j] - self.q_ref[i * self.n + j]
    }

    /// Velocity error `e'_j` of joint `j` at sample `i`.
    pub fn velocity_error(&self, i: usize, j: usize) -> f64 {
        self.v[i * self.n + j] - self.v_ref[i * self.n + j]
    }

    /// `max_j |e_j|` at sample `i`.
    pub fn max_abs_error(&self, i: usize) -> f64 {
        max_abs_difference(self.q_at(i), self.q_ref_at(i))
    }

    /// `|e|^2` at sample `i`.
    pub fn error_norm_squared(&self, i: usize) -> f64 {
        (0..self.n).map(|j| self.error(i, j).powi(2)).sum::<f64>()
    }

    /// `|e'|^2` at sample `i`.
    pub fn velocity_error_norm_squared(&self, i: usize) -> f64 {
        (0..self.n)
            .map(|j| self.velocity_error(i, j).powi(2))
            .sum::<f64>()
    }

    /// Squared distance between the tip and the reference tip at sample `i` (m^2).
    pub fn cartesian_error_squared(&self, i: usize) -> f64 {
        let (a, b) = (self.tip[i], self.tip_ref[i]);
        (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
    }

    /// `|e|` (Euclidean) at sample `i`.
    pub fn error_norm(&self, i: usize) -> f64 {
        (0..self.n)
            .map(|j| self.error(i, j).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// `|e'|` (Euclidean) at sample `i`.
    pub fn velocity_error_norm(&self, i: usize) -> f64 {
        (0..self.n)
            .map(|j| self.velocity_error(i, j).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// Distance between the tip and the reference tip at sample `i` (m).
    pub fn cartesian_error(&self, i: usize) -> f64 {
        let (a, b) = (self.tip[i], self.tip_ref[i]);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }
}

/// `max_j |a_j - b_j|` (0 for empty rows): [`Trajectory::max_abs_error`] of one row, and the metrics' passes.
#[inline]
pub(crate) fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The reference of a run on its record grid, kept from a complete run for later runs with the same reference,
/// plant and record grid (a sweep's runs share it): the recorder reads `q_d`, `q_d'`, `q_d''` and `FK(q_d)` from it
/// instead of evaluating the reference and the forward kinematics at every sample. A sample is used only where its
/// time equals the run's record time bit for bit, so a grid of another run is never misread; the outputs are
/// those of a run without it, bit for bit (the reference is a pure function of time).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceGrid<const N: usize> {
    /// Per record sample: its time (s), the reference there and `FK(q_d)` (m).
    samples: Vec<(f64, armctl_control::RefSample<N>, [f64; 3])>,
}

impl<const N: usize> ReferenceGrid<N> {
    /// The grid of the complete run `out` (`N` joints): its record times and recorded `FK(q_d)`, and `reference`
    /// evaluated at those times (the reference the run used). One allocation of `out.len()` entries.
    pub fn from_run<R: armctl_control::Reference<N> + ?Sized>(
        reference: &R,
        out: &Trajectory,
    ) -> Self {
        Self {
            samples: out
                .t
                .iter()
                .zip(&out.tip_ref)
                .map(|(&t, &tip)| (t, reference.sample(t), tip))
                .collect(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the grid has no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Sample `k` when it exists and its time is `t` exactly: the reference and `FK(q_d)`.
    #[inline]
    pub fn get(&self, k: usize, t: f64) -> Option<(&armctl_control::RefSample<N>, &[f64; 3])> {
        match self.samples.get(k) {
            Some((tk, r, p)) if tk.to_bits() == t.to_bits() => Some((r, p)),
            _ => None,
        }
    }
}
