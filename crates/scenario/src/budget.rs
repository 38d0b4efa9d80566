//! Budgets: every size a scenario derives from its values is checked against a stated limit before anything is
//! allocated or looped over, so that a typo (`reference_table_dt = 1e-12`, `control_rate_hz = 1e12`) is a clear
//! error naming its key instead of an abort, a hang or a machine out of memory. `simulation.budget_scale` (and
//! `--budget-scale` on the command line) multiplies every limit, for runs that mean it. (The adaptive integrator
//! has its own fixed limit of 10 million steps per run, every control sample together,
//! `armctl_sim::ode::Dopri5Options::max_steps`, and stops earlier when its pace cannot finish within it.)

use crate::{invalid, ScenarioError};

/// Recorded samples of one run (`t_end / record_dt`): about 170 bytes each for two joints, 340 for seven.
pub const SAMPLES: f64 = 1e6;
/// Fixed steps of one RK4 run (`t_end / dt`).
pub const STEPS: f64 = 1e8;
/// Control updates of one sampled run (`t_end * control_rate_hz`).
pub const CONTROL_UPDATES: f64 = 1e8;
/// Nodes of the reference table (`t_end / reference_table_dt`).
pub const TABLE_NODES: f64 = 1e6;
/// Inverse-kinematics nodes of a Cartesian path (`t_end / node_dt`), each one IK solve.
pub const IK_NODES: f64 = 1e6;
/// Turns of a circle over the horizon (`|frequency_hz| * t_end`).
pub const TURNS: f64 = 1e6;

/// The limits of one scenario: the constants above times `simulation.budget_scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    scale: f64,
}

impl Budget {
    /// The budget with every limit times `scale` (must be positive and finite).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `simulation.budget_scale`.
    pub fn new(scale: f64) -> Result<Self, ScenarioError> {
        if !(scale > 0.0 && scale.is_finite()) {
            return Err(invalid(
                "simulation.budget_scale",
                format!("must be positive and finite, got {scale}"),
            ));
        }
        Ok(Self { scale })
    }

    /// Checks that `count` (what `key` makes, described by `what`) is within `limit` times the scale.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `key`, the count, the limit and how to raise it.
    pub fn check(
        &self,
        key: &str,
        what: &str,
        count: f64,
        limit: f64,
    ) -> Result<(), ScenarioError> {
        let max = limit * self.scale;
        if count.is_nan() {
            // A NaN (or an infinite value times zero) in the key's value: no count to speak of.
            return Err(invalid(
                key,
                format!("must be a finite number: it gives no count of {what} (NaN)"),
            ));
        }
        if count > max {
            return Err(invalid(
                key,
                format!(
                    "makes {count:.3e} {what}, over the budget of {max:.3e}; raise it with \
                     `simulation.budget_scale` (or `--budget-scale`) if you mean it"
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_over_the_budget_or_nan_name_the_key() {
        let b = Budget::new(1.0).unwrap();
        assert!(b.check("k", "turns", TURNS, TURNS).is_ok());
        let over = b.check("reference.frequency_hz", "turns", 2.0 * TURNS, TURNS);
        let msg = over.unwrap_err().to_string();
        assert!(
            msg.contains("reference.frequency_hz") && msg.contains("over the budget"),
            "{msg}"
        );
        let nan = b.check("reference.frequency_hz", "turns", f64::NAN, TURNS);
        let msg = nan.unwrap_err().to_string();
        assert!(
            msg.contains("reference.frequency_hz") && msg.contains("must be a finite number"),
            "{msg}"
        );
        assert!(Budget::new(10.0)
            .unwrap()
            .check("k", "turns", 2.0 * TURNS, TURNS)
            .is_ok());
    }
}
