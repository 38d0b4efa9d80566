//! Values that parse but make no physical sense are refused before anything runs, every refusal names the key the
//! user wrote (not a parameter derived from it), and a sweep's identity covers the files its runs read.

use armctl_scenario::sweep::{edit, KeyPath, Sweep};
use armctl_scenario::Scenario;
use std::path::Path;

fn edited(base: &Scenario, pairs: &[(&str, toml::Value)]) -> Scenario {
    let table = match toml::Value::try_from(base).unwrap() {
        toml::Value::Table(t) => t,
        _ => unreachable!(),
    };
    let pairs: Vec<(KeyPath, toml::Value)> = pairs
        .iter()
        .map(|(k, v)| (KeyPath::parse(k).unwrap(), v.clone()))
        .collect();
    let mut sc = edit(&table, &pairs, "test").unwrap();
    sc.base_dir = base.base_dir.clone();
    sc
}

fn error_of(base: &Scenario, pairs: &[(&str, toml::Value)]) -> String {
    match edited(base, pairs).build() {
        Ok(_) => panic!("{pairs:?} was accepted"),
        Err(e) => e.to_string(),
    }
}

fn f(x: f64) -> toml::Value {
    toml::Value::Float(x)
}

#[test]
fn implausible_values_are_refused_naming_the_key() {
    let thesis = Scenario::thesis();
    let rate = ("simulation.control_rate_hz", f(1000.0));
    for (pairs, key, also) in [
        (
            vec![("effects.model_error.length", f(-1.0))],
            "effects.model_error.length",
            "`l1` = 0",
        ),
        (
            vec![(
                "effects.model_error.com",
                toml::Value::Array(vec![f(0.0), f(-2.0)]),
            )],
            "effects.model_error.com",
            "`lc2`",
        ),
        (
            vec![("robot.lc2", f(1e200))],
            "`lc2` = 1e200",
            "[0, 1000] m",
        ),
        (vec![("robot.g", f(1e300))], "`g` = 1e300", "m/s^2"),
        (vec![("robot.m1", f(1e30))], "`m1` = 1e30", "kg"),
        (
            vec![rate.clone(), ("effects.sensors.counts_per_rev", f(0.5))],
            "effects.sensors.counts_per_rev",
            "got 0.5",
        ),
        (
            vec![rate.clone(), ("effects.gravity_rate_hz", f(1e-300))],
            "effects.gravity_rate_hz",
            "1e-300 Hz",
        ),
    ] {
        let e = error_of(&thesis, &pairs);
        assert!(e.contains(key) && e.contains(also), "{pairs:?}: {e}");
    }
    // in range: accepted
    edited(
        &thesis,
        &[
            rate.clone(),
            ("effects.gravity_rate_hz", f(10.0)),
            ("effects.sensors.counts_per_rev", f(4096.0)),
        ],
    )
    .build()
    .unwrap();
}

#[test]
fn urdf_scenario_gravity_is_validated() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/panda-sinusoid.toml");
    let panda = Scenario::from_file(&root).unwrap();
    for g in [[0.0, f64::NAN, -9.81], [0.0, 0.0, 1e300]] {
        let list = toml::Value::Array(g.iter().map(|x| f(*x)).collect());
        let e = error_of(&panda, &[("robot.gravity", list)]);
        assert!(
            e.contains("robot.gravity") && e.contains("finite numbers of magnitude"),
            "{e}"
        );
    }
}

/// The sweep fingerprint covers the contents of the files the runs read: editing a mass in the URDF changes it,
/// so a resumed or merged sweep can never mix runs of two robots.
#[test]
fn the_sweep_fingerprint_covers_the_robot_file() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = std::env::temp_dir().join(format!("armctl-fp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = std::fs::read_to_string(root.join("assets/urdf/planar2.urdf")).unwrap();
    std::fs::write(dir.join("arm.urdf"), &urdf).unwrap();
    let scenario = std::fs::read_to_string(root.join("scenarios/planar2-urdf.toml"))
        .unwrap()
        .replace("../assets/urdf/planar2.urdf", "arm.urdf");
    std::fs::write(dir.join("base.toml"), scenario).unwrap();
    let sweep = "name = \"fp\"\nscenario = \"base.toml\"\n[[grid]]\nkey = \"controller.gain_scale\"\nvalues = [1.0, 2.0]\n";
    let fp = || {
        Sweep::from_toml(sweep, "fp.toml", Some(&dir), "fp")
            .unwrap()
            .fingerprint()
    };
    let before = fp();
    assert_eq!(before, fp(), "the fingerprint is deterministic");
    let first_mass = urdf.find("<mass value=\"").unwrap() + "<mass value=\"".len();
    let mut edited = urdf.clone();
    edited.insert(first_mass, '1');
    std::fs::write(dir.join("arm.urdf"), edited).unwrap();
    assert_ne!(before, fp(), "a changed URDF must change the fingerprint");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The line a TOML parse error points at (`line N, column C` of the message).
fn error_position(text: &str) -> (usize, usize) {
    let err = Scenario::from_toml(text, "t.toml").unwrap_err().to_string();
    let at = err
        .split("at line ")
        .nth(1)
        .unwrap_or_else(|| panic!("no position in {err}"));
    let (line, rest) = at.split_once(", column ").unwrap();
    let column: String = rest.chars().take_while(char::is_ascii_digit).collect();
    (line.parse().unwrap(), column.parse().unwrap())
}

#[test]
fn errors_in_the_type_selected_reference_table_point_at_the_key_not_the_header() {
    let base = armctl_scenario::THESIS_TOML;
    let line_of =
        |text: &str, start: &str| 1 + text.lines().position(|l| l.starts_with(start)).unwrap();
    for (from, to, column) in [
        ("radius = 0.075", "radius = \"x\"", 10),
        ("radius = 0.075", "radus = 0.075", 1),
        ("type = \"circle\"", "type = \"circl\"", 8),
        ("center = [0.2, 0.2]", "center = [0.2, 0.2, 0.1]", 10),
    ] {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let expected = (line_of(&text, to), column);
        assert_eq!(error_position(&text), expected, "{to}");
    }
    // Errors elsewhere keep toml's own position.
    let text = base.replacen("m2 = 5.0", "m2 = \"five\"", 1);
    assert_eq!(error_position(&text), (line_of(&text, "m2 ="), 6));
}

/// One set of defaults: a scenario file without a `[simulation]` key runs with the engine's own settings, so a
/// library run (`SimConfig::default()`) and the CLI agree.
#[test]
fn scenario_defaults_are_the_engines() {
    let section = armctl_scenario::SimulationSection::default();
    let engine = armctl_sim::SimConfig::default();
    assert_eq!(section.t_end, engine.t_end);
    assert_eq!(section.record_dt, engine.record_dt);
    assert_eq!(section.blowup_limit, engine.blowup_limit);
    assert_eq!(section.lyapunov_alpha, engine.lyapunov_alpha);
    let armctl_sim::Integrator::Auto { rtol, atol, .. } = engine.integrator else {
        panic!("the engine's default integrator is `auto`");
    };
    assert_eq!((section.rtol, section.atol), (rtol, atol));
    assert_eq!(section.integrator, "auto");
}
