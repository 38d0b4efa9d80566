//! The build cache shares a loop reference between builds exactly when the reference is the same: runs differing in
//! their initial state share it, unless the reference starts from the initial state (a quintic move without `start`).

use armctl_scenario::{BuildCache, Scenario};

fn repo(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
}

#[test]
fn a_reference_that_starts_from_the_initial_state_is_not_shared_across_initial_states() {
    let base = Scenario::from_file(&repo("scenarios/ur5-quintic.toml")).unwrap();
    assert!(
        matches!(
            base.reference,
            armctl_scenario::ReferenceSection::Quintic { start: None, .. }
        ),
        "the bundled UR5 scenario's quintic starts from initial.q"
    );
    let mut cache = BuildCache::new();
    for q0 in [
        [0.0, -1.0, 1.0, 0.0, 0.5, 0.0],
        [0.3, -0.8, 1.2, -0.2, 0.4, 0.1],
    ] {
        let mut sc = base.clone();
        sc.initial.q = Some(q0.to_vec());
        let cached = sc.build_with(&mut cache).unwrap().run().unwrap();
        let fresh = sc.build().unwrap().run().unwrap();
        assert_eq!(
            cached.trajectory.q_ref_at(0),
            &q0[..],
            "q_d(0) is this run's q0"
        );
        assert_eq!(
            cached.metrics, fresh.metrics,
            "cached and fresh builds agree"
        );
    }
    assert_eq!(cache.counts(), (0, 2), "two initial states, two references");
}

#[test]
fn runs_that_differ_in_the_initial_state_share_a_circle() {
    let mut cache = BuildCache::new();
    for q0 in [[0.0, 0.0], [0.2, 0.5], [-0.3, 1.0]] {
        let mut sc = Scenario::thesis();
        sc.initial.q = Some(q0.to_vec());
        sc.simulation.t_end = 1.0;
        let cached = sc.build_with(&mut cache).unwrap().run().unwrap();
        let fresh = sc.build().unwrap().run().unwrap();
        assert_eq!(cached.metrics, fresh.metrics);
    }
    assert_eq!(cache.counts(), (2, 1));
}
