//! The build cache of sweeps: the loop reference (a Cartesian path's inverse kinematics and every reference's
//! table) is shared by setups whose reference depends on nothing that changed.
//!
//! A sweep builds thousands of scenarios that differ only in gains, initial states or effects. Each worker keeps
//! one [`BuildCache`] and passes it to [`Scenario::build_with`](crate::Scenario::build_with); a build whose
//! [`ReferenceKey`] equals the last one's takes its reference, and runs of setups built from one cached reference
//! also share `FK(q_d)` on the record grid (filled by the first complete run). The results are identical to
//! [`Scenario::build`](crate::Scenario::build), which uses no cache.

use crate::schema::{ReferenceSection, RobotSection};
use armctl_control::RefSample;
use std::any::Any;
use std::hash::{Hash, Hasher};
use std::sync::{Arc, OnceLock};

/// Everything a loop reference depends on: the robot (its section and the contents of its file), the reference
/// section, the joint count, the horizon, the table settings, and the initial joint angles when the reference takes
/// its start from them.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceKey {
    /// The joint count.
    pub dof: usize,
    /// The robot section as written.
    pub robot: RobotSection,
    /// FNV-1a of the robot file's contents (URDF or DH table), `None` for the closed-form arm.
    pub robot_file: Option<u64>,
    /// The reference section as written.
    pub reference: ReferenceSection,
    /// `simulation.t_end` (s).
    pub t_end: f64,
    /// `simulation.reference_table`.
    pub table: bool,
    /// `simulation.reference_table_dt` (s).
    pub table_dt: f64,
    /// `initial.q`, when the reference depends on it (a quintic move without `start`, a Cartesian circle without
    /// `seed`); `None` otherwise, so that runs differing only in their initial state share the reference.
    pub initial_q: Option<Vec<f64>>,
}

impl Eq for ReferenceKey {}

impl Hash for ReferenceKey {
    fn hash<H: Hasher>(&self, h: &mut H) {
        self.dof.hash(h);
        self.robot_file.hash(h);
        self.t_end.to_bits().hash(h);
        self.table.hash(h);
        self.table_dt.to_bits().hash(h);
        if let Some(q) = &self.initial_q {
            q.iter().for_each(|x| x.to_bits().hash(h));
        }
        // The sections have floats; their TOML text is exact (shortest round-trip numbers) and equal for equal
        // sections.
        toml::to_string(&self.robot).unwrap_or_default().hash(h);
        toml::to_string(&self.reference).unwrap_or_default().hash(h);
    }
}

/// The reference and `FK(q_d)` on the record grid of the first complete run, written once after it (a run on
/// another grid finds no sample whose time matches and computes its own).
pub(crate) type GridCache<const N: usize> = OnceLock<armctl_sim::ReferenceGrid<N>>;

/// The loop reference of a setup with what building needs from the exact one.
pub(crate) struct ReferenceBundle<const N: usize> {
    pub(crate) reference: Arc<crate::setup::LoopReference<N>>,
    /// The shared reference and `FK(q_d)` on the record grid: only for setups built through a cache.
    pub(crate) grid: Option<Arc<GridCache<N>>>,
    pub(crate) start: RefSample<N>,
    pub(crate) description: String,
}

/// The last reference built through this cache (one per sweep worker).
#[derive(Default)]
pub struct BuildCache {
    last: Option<(ReferenceKey, Box<dyn Any + Send>)>,
    hits: u64,
    misses: u64,
}

impl std::fmt::Debug for BuildCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BuildCache")
            .field("key", &self.last.as_ref().map(|(k, _)| k))
            .field("hits", &self.hits)
            .field("misses", &self.misses)
            .finish()
    }
}

impl BuildCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// `(hits, misses)` so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.hits, self.misses)
    }

    /// The bundle for `key`: the cached one when the key is the last one's, else `make()`'s (then cached).
    pub(crate) fn bundle<const N: usize, E>(
        &mut self,
        key: ReferenceKey,
        make: impl FnOnce() -> Result<Arc<ReferenceBundle<N>>, E>,
    ) -> Result<Arc<ReferenceBundle<N>>, E> {
        if let Some((k, b)) = &self.last {
            if *k == key {
                if let Some(b) = b.downcast_ref::<Arc<ReferenceBundle<N>>>() {
                    self.hits += 1;
                    return Ok(b.clone());
                }
            }
        }
        self.misses += 1;
        let b = make()?;
        self.last = Some((key, Box::new(b.clone())));
        Ok(b)
    }
}
