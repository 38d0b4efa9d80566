//! The plan of a sweep: axes, distributions, run ids, seeds and shards.

use super::keypath::KeyPath;
use super::SweepError;

/// How a random axis draws its value from `u` uniform in (0, 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Distribution {
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Normal with this mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
    },
    /// `exp` of a uniform on `[ln lo, ln hi]`.
    LogUniform {
        /// Lower bound (> 0).
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
}

impl Distribution {
    /// The value at quantile `u` in (0, 1).
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            Distribution::Uniform { lo, hi } => lo + u * (hi - lo),
            Distribution::Normal { mean, std } => mean + std * normal_quantile(u),
            Distribution::LogUniform { lo, hi } => (lo.ln() + u * (hi.ln() - lo.ln())).exp(),
        }
    }
}

/// The standard normal quantile `Phi^-1(u)`, `u` in (0, 1): Acklam's rational approximation (relative error below
/// 1.15e-9, ample for drawing samples).
pub fn normal_quantile(u: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const LOW: f64 = 0.02425;
    if u < LOW {
        let q = (-2.0 * u.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if u <= 1.0 - LOW {
        let q = u - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - u).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    }
}

/// How random axes are sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// Independent uniform quantiles per sample and axis.
    Random,
    /// Latin hypercube: each axis's `samples` strata are used once each, in a seeded random order.
    LatinHypercube,
}

/// One grid axis.
#[derive(Debug, Clone)]
pub struct GridAxis {
    /// The scenario key.
    pub key: KeyPath,
    /// Its values, in order.
    pub values: Vec<toml::Value>,
}

/// One random axis.
#[derive(Debug, Clone)]
pub struct RandomAxis {
    /// The scenario key.
    pub key: KeyPath,
    /// Its distribution.
    pub dist: Distribution,
}

/// The first output of SplitMix64 seeded with `z`: a bijective 64-bit mix.
pub(crate) fn mix(z: u64) -> u64 {
    armctl_dynamics::sampling::SplitMix64::new(z).next_u64()
}

pub(crate) fn hash3(a: u64, b: u64, c: u64) -> u64 {
    mix(mix(mix(a) ^ b) ^ c)
}

/// Uniform in the open interval (0, 1) from 64 random bits.
pub(crate) fn open_unit(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

/// Domain tags of the hashes.
pub(crate) const TAG_SEED: u64 = 0x5EED;
pub(crate) const TAG_DRAW: u64 = 0xD4A3;
pub(crate) const TAG_LHS: u64 = 0x1A75;

/// One point of the sweep: its id and the values of every axis (grid axes first).
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Run id.
    pub id: u64,
    /// Axis values, in [`crate::sweep::Sweep::param_names`] order.
    pub values: Vec<toml::Value>,
    /// The run's noise seed (`effects.seed`).
    pub seed: u64,
}

/// Run `id` of a sweep with grid axes of `sizes` (first slowest) and `samples` draws per grid point: its grid
/// indices (row-major) and its sample index.
pub fn split_id(id: u64, samples: u64, sizes: &[usize]) -> (Vec<usize>, u64) {
    let sample = id % samples;
    let mut g = id / samples;
    let mut idx = vec![0; sizes.len()];
    for (a, &n) in sizes.iter().enumerate().rev() {
        let n = n as u64;
        idx[a] = (g % n) as usize;
        g /= n;
    }
    (idx, sample)
}

/// `--shard K/N`: runs with `id % N == K - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// K, from 1 to `count`.
    pub index: u64,
    /// N.
    pub count: u64,
}

impl Shard {
    /// The whole sweep (`1/1`).
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `K/N` with `1 <= K <= N`.
    ///
    /// # Errors
    /// [`SweepError::Invalid`] naming `--shard`.
    pub fn parse(text: &str) -> Result<Self, SweepError> {
        let bad = |reason: String| SweepError::Invalid {
            source_name: "command line".into(),
            key: "--shard".into(),
            reason,
        };
        let (k, n) = text
            .split_once('/')
            .ok_or_else(|| bad(format!("`{text}` is not of the form K/N (e.g. 2/8)")))?;
        let k: u64 = k
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{k}` in `{text}` is not a whole number")))?;
        let n: u64 = n
            .trim()
            .parse()
            .map_err(|_| bad(format!("`{n}` in `{text}` is not a whole number")))?;
        if n == 0 {
            return Err(bad(format!(
                "`{text}`: the shard count N must be at least 1"
            )));
        }
        if k == 0 || k > n {
            return Err(bad(format!(
                "`{text}`: the shard index K must be between 1 and {n} (shards are numbered from 1)"
            )));
        }
        Ok(Self { index: k, count: n })
    }

    /// Whether run `id` belongs to this shard.
    pub fn contains(&self, id: u64) -> bool {
        id % self.count == self.index - 1
    }

    /// Runs of this shard among `total`.
    pub fn len(&self, total: u64) -> u64 {
        let r = self.index - 1;
        if total <= r {
            0
        } else {
            (total - 1 - r) / self.count + 1
        }
    }

    /// Whether this shard holds no run of `total`.
    pub fn is_empty(&self, total: u64) -> bool {
        self.len(total) == 0
    }

    /// The ids of this shard among `total`, ascending.
    pub fn ids(&self, total: u64) -> impl Iterator<Item = u64> {
        (self.index - 1..total).step_by(self.count as usize)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}
