//! The sweep module's own rules (key paths, grids, random draws, shards, the results table), through its public
//! API: kept out of the library's unit tests so that `cargo test` does not compile the whole engine, at every
//! joint count, a second time for a test harness of the library.

use armctl_scenario::sweep::*;
use armctl_scenario::{BuildCache, GainSpec, ReferenceSection, Scenario};
use armctl_sim::Trajectory;

const TOL: f64 = 1e-9;

fn sweep(extra: &str) -> Sweep {
    let text = format!("scenario = \"thesis\"\nseed = 3\n{extra}");
    Sweep::from_toml(&text, "test.toml", None, "test").unwrap()
}

fn err(extra: &str) -> String {
    let text = format!("scenario = \"thesis\"\n{extra}");
    Sweep::from_toml(&text, "test.toml", None, "test")
        .unwrap_err()
        .to_string()
}

#[test]
fn key_paths_set_nested_values_and_list_entries() {
    let mut t: toml::Table = toml::from_str("[a]\nq = [1.0, 2.0]\n").unwrap();
    KeyPath::parse("a.q[1]")
        .unwrap()
        .set(&mut t, toml::Value::Float(5.0))
        .unwrap();
    KeyPath::parse("b.c.d")
        .unwrap()
        .set(&mut t, toml::Value::Integer(4))
        .unwrap();
    KeyPath::parse("a.r[2]")
        .unwrap()
        .set(&mut t, toml::Value::Float(7.0))
        .unwrap();
    assert_eq!(t["a"]["q"][1].as_float(), Some(5.0));
    assert_eq!(t["b"]["c"]["d"].as_integer(), Some(4));
    assert_eq!(t["a"]["r"].as_array().unwrap().len(), 3);
    let e = KeyPath::parse("a.q[0].x")
        .unwrap()
        .set(&mut t, toml::Value::Float(1.0));
    assert!(e.is_ok(), "a number entry is replaced by a table");
    assert!(KeyPath::parse("a..b").is_err());
    assert!(KeyPath::parse("a[x]").is_err());
    let e = KeyPath::parse("b.c.d.e")
        .unwrap()
        .set(&mut t, toml::Value::Float(1.0))
        .unwrap_err();
    assert!(e.contains("not a table"), "{e}");
}

#[test]
fn normal_quantile_matches_reference_values() {
    // Phi^-1 at 0.5, 0.975, 0.999 and 1e-6 (values from the definition, to 12 digits).
    for (u, z) in [
        (0.5, 0.0),
        (0.975, 1.959_963_984_540_054),
        (0.999, 3.090_232_306_167_813),
        (1e-6, -4.753_424_308_822_899),
    ] {
        assert!(
            (normal_quantile(u) - z).abs() < 1e-8 * (1.0 + z.abs()),
            "{u}"
        );
    }
}

#[test]
fn grids_enumerate_row_major_with_exact_end_points() {
    let s = sweep(
        "[[grid]]\nkey = \"controller.kp_scale\"\nlog = { from = 0.25, to = 4.0, count = 5 }\n\
         [[grid]]\nkey = \"controller.type\"\nvalues = [\"pd-gravity\", \"pd\"]\n",
    );
    assert_eq!(s.total(), 10);
    let v = |id: u64| s.point(id).unwrap().values;
    assert_eq!(v(0)[0].as_float(), Some(0.25));
    assert_eq!(v(9)[0].as_float(), Some(4.0));
    assert!((v(4)[0].as_float().unwrap() - 1.0).abs() < TOL);
    assert_eq!(v(1)[1].as_str(), Some("pd"));
    assert_eq!(s.grid_indices(7), (vec![3, 1], 0));
    // The scale multiplies the scenario's gains; the string axis selects the law.
    let sc = s.scenario(&s.point(9).unwrap()).unwrap();
    assert_eq!(sc.controller.kp, GainSpec::Diagonal(vec![3200.0, 2400.0]));
    assert_eq!(sc.controller.kd, GainSpec::Diagonal(vec![140.0, 120.0]));
    assert_eq!(sc.controller.law.name(), "pd");
    assert!(s.point(10).is_err());
}

#[test]
fn random_draws_are_reproducible_and_latin_hypercube_fills_every_stratum() {
    let text = "samples = 10\nsampling = \"latin-hypercube\"\n\
                [[random]]\nkey = \"initial.q[0]\"\nuniform = [-1.0, 1.0]\n\
                [[random]]\nkey = \"initial.q[1]\"\nnormal = [0.0, 0.1]\n";
    let a = sweep(text);
    let b = sweep(text);
    let mut strata = [0usize; 10];
    for id in 0..10 {
        let (pa, pb) = (a.point(id).unwrap(), b.point(id).unwrap());
        assert_eq!(pa, pb);
        let x = pa.values[0].as_float().unwrap();
        strata[((x + 1.0) / 0.2).floor() as usize] += 1;
        let sc = a.scenario(&pa).unwrap();
        assert_eq!(sc.initial.q.as_ref().unwrap()[0], x);
        assert_eq!(sc.effects.seed, pa.seed);
    }
    assert_eq!(strata, [1; 10]);
    // Another sweep seed draws other values and seeds.
    let c = Sweep::from_toml(
        &format!("scenario = \"thesis\"\nseed = 4\n{text}"),
        "t",
        None,
        "t",
    )
    .unwrap();
    assert_ne!(a.point(0).unwrap(), c.point(0).unwrap());
    assert_ne!(a.fingerprint(), c.fingerprint());
}

#[test]
fn common_random_numbers_across_grid_points() {
    let s = sweep(
        "samples = 3\n[[grid]]\nkey = \"controller.kp_scale\"\nvalues = [1.0, 2.0]\n\
         [[random]]\nkey = \"initial.q[0]\"\nuniform = [0.0, 0.1]\n",
    );
    assert_eq!(s.total(), 6);
    for k in 0..3 {
        let (p, q) = (s.point(k).unwrap(), s.point(3 + k).unwrap());
        assert_eq!(p.values[1], q.values[1]);
        assert_ne!(p.seed, q.seed);
    }
}

#[test]
fn shards_partition_the_runs() {
    for total in [0u64, 1, 7, 12] {
        let mut seen = vec![0; total as usize];
        for k in 1..=3 {
            let sh = Shard::parse(&format!("{k}/3")).unwrap();
            let ids: Vec<u64> = sh.ids(total).collect();
            assert_eq!(ids.len() as u64, sh.len(total));
            for id in ids {
                assert!(sh.contains(id));
                seen[id as usize] += 1;
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
    }
    for bad in ["0/3", "4/3", "1/0", "a/3", "3"] {
        let e = Shard::parse(bad).unwrap_err().to_string();
        assert!(e.contains("--shard"), "{e}");
    }
}

#[test]
fn bad_sweeps_name_the_key() {
    let e = err("[[grid]]\nkey = \"controller.kpp\"\nvalues = [1.0]\n");
    assert!(
        e.contains("controller.kpp") && e.contains("unknown field"),
        "{e}"
    );
    let e =
        err("[[grid]]\nkey = \"controller.kp_scale\"\nlog = { from = 1.0, to = 2.0, count = 0 }\n");
    assert!(e.contains("grid[0].log.count"), "{e}");
    let e = err("[[grid]]\nkey = \"controller.kp_scale\"\nvalues = []\n");
    assert!(e.contains("grid[0].values") && e.contains("empty"), "{e}");
    let e = err("samples = 4\n[[random]]\nkey = \"initial.q[0]\"\nuniform = [1.0, 1.0]\n");
    assert!(
        e.contains("random[0].uniform") && e.contains("empty"),
        "{e}"
    );
    let e = err("[[random]]\nkey = \"initial.q[0]\"\nuniform = [0.0, 1.0]\n");
    assert!(e.contains("samples"), "{e}");
    let e = err("[[grid]]\nkey = \"initial.q[0]\"\nvalues = [0.0]\n[[grid]]\nkey = \"initial.q[0]\"\nvalues = [1.0]\n");
    assert!(e.contains("overlaps the axis `initial.q[0]`"), "{e}");
    // The same key written with other spacing, and a key inside another, are the same value.
    let e = err("[[grid]]\nkey = \"initial.q[0]\"\nvalues = [0.0]\n[[grid]]\nkey = \"initial.q[ 0 ]\"\nvalues = [1.0]\n");
    assert!(e.contains("overlaps the axis `initial.q[0]`"), "{e}");
    let e = err("[[grid]]\nkey = \"initial.q[0]\"\nvalues = [0.0]\n[[grid]]\nkey = \"initial.q\"\nvalues = [[1.0, 2.0]]\n");
    assert!(
        e.contains("`initial.q`") && e.contains("`initial.q[0]`"),
        "{e}"
    );
    // Indices and counts are bounded before anything is allocated.
    let e = err("[[grid]]\nkey = \"initial.q[100000000]\"\nvalues = [0.0]\n");
    assert!(e.contains("index 100000000"), "{e}");
    let e = err("[[grid]]\nkey = \"controller.kp_scale\"\nlinear = { from = 1.0, to = 2.0, count = 10000000000 }\n");
    assert!(e.contains("grid[0].linear.count"), "{e}");
    let e = err("samples = 4000000000\nsampling = \"latin-hypercube\"\n[[random]]\nkey = \"initial.q[0]\"\nuniform = [0.0, 1.0]\n");
    assert!(e.contains("Latin hypercube"), "{e}");
    let e = err("[[grid]]\nkey = \"initial.q[2]\"\nvalues = [0.0]\n");
    assert!(e.contains("initial.q[2]"), "{e}");
    let e = err("[[grid]]\nkey = \"controller.kp_scale\"\nvalues = [\"x\"]\n");
    assert!(e.contains("controller.kp_scale"), "{e}");
    let e = Sweep::from_toml("scenario = \"nope\"\n", "t.toml", None, "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope") && e.contains("built-in"), "{e}");
    let e = Sweep::from_toml("scenario = \"thesis\"\naxes = 1\n", "t.toml", None, "t")
        .unwrap_err()
        .to_string();
    assert!(e.contains("t.toml") && e.contains("axes"), "{e}");
}

#[test]
fn cached_references_give_the_same_runs_as_fresh_builds() {
    let mut sc = Scenario::thesis();
    sc.simulation.t_end = 0.5;
    let mut cache = BuildCache::new();
    let _warm = sc.build_with(&mut cache).unwrap();
    let mut other = sc.clone();
    other.controller.kp = GainSpec::Diagonal(vec![1600.0, 1200.0]);
    let reused = other.build_with(&mut cache).unwrap().run().unwrap();
    assert_eq!(
        cache.counts(),
        (1, 1),
        "the second build takes the first one's reference"
    );
    let fresh = other.build().unwrap().run().unwrap();
    assert_eq!(reused.trajectory, fresh.trajectory);
    assert_eq!(reused.metrics, fresh.metrics);
    // The reference tip path recorded by the first run is reused by the next, exactly.
    let setup = other.build_with(&mut cache).unwrap();
    let mut buf = Trajectory::default();
    setup.simulate_into(&mut buf).unwrap();
    setup.simulate_into(&mut buf).unwrap();
    assert_eq!(buf, fresh.trajectory);
    // A different circle is a different reference: nothing stale is reused.
    if let ReferenceSection::Circle { radius, .. } = &mut other.reference {
        *radius = 0.05;
    }
    let reused = other.build_with(&mut cache).unwrap().run().unwrap();
    assert_eq!(cache.counts().1, 2, "a new reference");
    let fresh = other.build().unwrap().run().unwrap();
    assert_eq!(reused.trajectory, fresh.trajectory);
    assert_eq!(reused.metrics, fresh.metrics);
}

#[test]
fn a_run_row_has_one_field_per_column_whatever_its_status() {
    let s = sweep("[[grid]]\nkey = \"simulation.t_end\"\nvalues = [0.2, -1.0]\n");
    let mut traj = Trajectory::default();
    let mut cache = BuildCache::new();
    let cols = s.table().width();
    let ok = s.run(0, &mut traj, &mut cache);
    assert_eq!(ok.status, Status::Ok);
    let bad = s.run(1, &mut traj, &mut cache);
    assert_eq!(bad.status, Status::Error);
    assert!(bad.reason.contains("t_end"), "{}", bad.reason);
    for r in [ok, bad] {
        let line = s.table().row(&r);
        let mut quoted = false;
        let n = 1 + line
            .chars()
            .filter(|c| {
                if *c == '"' {
                    quoted = !quoted;
                }
                *c == ',' && !quoted
            })
            .count();
        assert_eq!(n, cols, "{line}");
    }
}

#[test]
fn csv_split_handles_quotes() {
    let f = split_csv(r#"1,error,"bad, very ""bad""",3"#).unwrap();
    assert_eq!(f, vec!["1", "error", r#"bad, very "bad""#, "3"]);
    assert!(split_csv(r#"1,"open"#).is_none());
}

#[test]
fn the_table_names_every_column_once_with_its_kind() {
    let t = SweepTable::new(
        &[
            ("controller.type".into(), false),
            ("initial.q[0]".into(), true),
        ],
        2,
        "fp",
    );
    let mut names = t.names().to_vec();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), t.width(), "no column twice");
    assert_eq!(
        t.kind(t.index("controller.type").unwrap()),
        ColumnKind::Text
    );
    assert_eq!(t.kind(t.index("initial.q[0]").unwrap()), ColumnKind::Number);
    assert_eq!(t.kind(t.index(STEPS).unwrap()), ColumnKind::Count);
    assert_eq!(t.param_columns(), 3..5);
    assert!(t.index("max_abs_torque_nm_2").is_some() && t.index("max_abs_torque_nm_3").is_none());
}

#[test]
fn any_string_round_trips_through_one_row_and_rows_verify() {
    let t = SweepTable::new(&[("controller.type".into(), false)], 2, "fingerprint-a");
    let text = "pd, \"odd\"\nsecond line\r\\end";
    let rec = RunRecord {
        point: Point {
            id: 7,
            values: vec![toml::Value::String(text.into())],
            seed: 3,
        },
        status: Status::Error,
        reason: "why\nnot".into(),
        metrics: None,
        steps: 0,
    };
    let row = t.row(&rec);
    assert!(!row.contains('\n') && !row.contains('\r'), "{row}");
    let f = t.fields(&row).unwrap();
    assert_eq!(unescape(&f[t.index("controller.type").unwrap()]), text);
    assert_eq!(unescape(&f[t.index(REASON).unwrap()]), "why\nnot");
    // A flipped digit, an edited value, or the same row under another sweep's fingerprint do not verify.
    let flipped = row.replacen("7,", "8,", 1);
    assert!(t.fields(&flipped).unwrap_err().contains("checksum"));
    let other = SweepTable::new(&[("controller.type".into(), false)], 2, "fingerprint-b");
    assert!(other.fields(&row).unwrap_err().contains("checksum"));
}
