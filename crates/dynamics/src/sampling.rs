//! A small deterministic pseudo-random generator (SplitMix64) for seeded sample states in checks and benchmarks.

/// SplitMix64: a 64-bit state advanced by a fixed odd increment and mixed; reproducible from its seed.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator starting from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// The next number, uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The next number, uniform in [-scale, scale).
    #[inline]
    pub fn symmetric(&mut self, scale: f64) -> f64 {
        scale * (2.0 * self.next_f64() - 1.0)
    }
}

/// Seeded joint states `[q, v, a]` for benchmarks and cross-engine timing: a 64-bit linear congruential generator
/// (Knuth's MMIX constants) whose top 53 bits map to `[-1, 1)`, `q = 3 u`, `v = 2 u`, `a = 2 u`, drawn state by
/// state in that order. `scripts/peers/pinocchio_timing.cpp` implements the same sequence, so armctl, dynibo and
/// Pinocchio are timed on identical inputs.
pub fn benchmark_states(n: usize, count: usize, seed: u64) -> Vec<[Vec<f64>; 3]> {
    let mut s = seed;
    let mut next = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..count)
        .map(|_| {
            let q = (0..n).map(|_| 3.0 * next()).collect();
            let v = (0..n).map(|_| 2.0 * next()).collect();
            let a = (0..n).map(|_| 2.0 * next()).collect();
            [q, v, a]
        })
        .collect()
}
