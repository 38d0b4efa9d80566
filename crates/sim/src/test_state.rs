//! A state of `K` numbers for the integrators' unit tests.

use crate::ode::OdeState;

/// `K` numbers, with Hairer's error norm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Arr<const K: usize>(pub [f64; K]);

impl<const K: usize> OdeState for Arr<K> {
    fn add_scaled(&self, h: f64, k: &Self) -> Self {
        Arr(std::array::from_fn(|i| self.0[i] + h * k.0[i]))
    }
    fn scale(&self, s: f64) -> Self {
        Arr(self.0.map(|x| x * s))
    }
    fn error_norm(err: &Self, y0: &Self, y1: &Self, rtol: f64, atol: f64) -> f64 {
        let mut sum = 0.0;
        for i in 0..K {
            let s = atol + rtol * y0.0[i].abs().max(y1.0[i].abs());
            sum += (err.0[i] / s).powi(2);
        }
        (sum / K as f64).sqrt()
    }
    fn is_finite(&self) -> bool {
        self.0.iter().all(|x| x.is_finite())
    }
    fn max_abs(&self) -> f64 {
        self.0.iter().fold(0.0, |m, x| m.max(x.abs()))
    }
    fn dim(&self) -> usize {
        K
    }
    fn get(&self, i: usize) -> f64 {
        self.0[i]
    }
    fn set(&mut self, i: usize, x: f64) {
        self.0[i] = x;
    }
}
