//! End-to-end tests of the `armctl` binary: outputs of `run` and `compare`, `bench sim --json`, and the error
//! messages for bad input (each must name the file, key, flag or time).

mod common;

use common::{armctl, stderr};
use std::path::Path;

fn temp_dir(name: &str) -> common::TempDir {
    common::temp_dir("cli", name)
}

const HEADER: &str = "t,q1,q2,qd1,qd2,dq1,dq2,dqd1,dqd2,e1,e2,de1,de2,tau1,tau2,y,z,yd,zd,V";

#[test]
fn run_without_arguments_reproduces_the_thesis_experiment() {
    let dir = temp_dir("run");
    let o = armctl(&["run"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("pd-gravity-tracking") && stdout.contains("0.05 rad"),
        "{stdout}"
    );
    let out = dir.join("out/thesis");
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap(), HEADER);
    assert_eq!(lines.count(), 5001);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    for key in [
        "settling_time_s",
        "max_abs_error_rad",
        "steady",
        "max_abs_torque_nm",
        "final_lyapunov",
    ] {
        assert!(metrics.get(key).is_some(), "metrics.json lacks `{key}`");
    }
    for key in ["0.05", "0.02", "0.01", "0.001", "0.0001"] {
        assert!(
            metrics["settling_time_s"].get(key).is_some(),
            "settling_time_s lacks {key}"
        );
    }
    let t05 = metrics["settling_time_s"]["0.05"].as_f64().unwrap();
    assert!((0.6..0.7).contains(&t05), "{t05}");
    assert!(metrics["settling_time_s"]["0.01"].is_null());
    for key in [
        "window_s",
        "rms_error_norm_rad",
        "max_error_norm_rad",
        "max_abs_error_rad",
        "max_cartesian_error_m",
    ] {
        assert!(metrics["steady"].get(key).is_some(), "steady lacks `{key}`");
    }
    for fig in [
        "tracking_errors",
        "q1",
        "q2",
        "speed_errors",
        "dq1",
        "dq2",
        "path",
        "torques",
        "lyapunov",
    ] {
        for ext in ["png", "svg"] {
            let f = out.join(format!("{fig}.{ext}"));
            let size = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
            assert!(size > 1000, "{} missing or empty", f.display());
        }
    }
    // No temporary files are left behind.
    for entry in std::fs::read_dir(&out).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp"), "left over {name}");
    }
}

#[test]
fn flags_override_the_scenario() {
    let dir = temp_dir("flags");
    let o = armctl(
        &[
            "run",
            "--controller",
            "pd-feedforward",
            "--kp",
            "400,300",
            "--kd",
            "70,60",
            "--t-end",
            "1",
            "--out",
            "o",
            "--no-figures",
            "--json",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(m["run"]["controller"], "pd-feedforward");
    assert_eq!(m["run"]["kp"][0][0], 400.0);
    assert_eq!(m["run"]["t_end"], 1.0);
    let csv = std::fs::read_to_string(dir.join("o/trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1002);
}

#[test]
fn compare_ranks_controllers_and_writes_one_folder_each() {
    let dir = temp_dir("compare");
    let o = armctl(
        &[
            "compare",
            "--controllers",
            "pd-gravity-tracking,pd-feedforward,computed-torque",
            "--out",
            "c",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let pos = |name: &str| table.find(name).unwrap_or(usize::MAX);
    // Feedforward laws converge; PD + gravity keeps a band, so it ranks last.
    assert!(
        pos("pd-gravity-tracking") > pos("pd-feedforward"),
        "{table}"
    );
    let csv = std::fs::read_to_string(dir.join("c/compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    for law in ["pd-gravity-tracking", "pd-feedforward", "computed-torque"] {
        assert!(dir.join("c").join(law).join("trajectory.csv").exists());
    }
    assert!(
        dir.join("c/compare_error_norm.png").exists() && dir.join("c/compare_path.svg").exists()
    );
}

#[test]
fn bench_sim_json_has_the_documented_keys() {
    let dir = temp_dir("bench");
    let o = armctl(&["bench", "sim", "--runs", "3", "--json"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let b: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(b["median_s_per_run"].as_f64().unwrap() > 0.0);
    assert!(b["steps_per_run"].as_u64().unwrap() > 100);
    assert!(b["ns_per_step"].as_f64().unwrap() > 0.0);
    assert!(!dir.join("out").exists(), "bench must not write files");
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    std::fs::write(dir.join(name), text).unwrap();
    name.to_string()
}

fn thesis_with(replace: &str, with: &str) -> String {
    let text = armctl_scenario::THESIS_TOML;
    assert!(text.contains(replace), "{replace}");
    text.replace(replace, with)
}

#[test]
fn bad_input_gets_a_clear_error_naming_the_culprit() {
    let dir = temp_dir("errors");
    let cases: Vec<(Vec<String>, &[&str])> = vec![
        (
            vec![
                "run".into(),
                write(
                    &dir,
                    "unknown.toml",
                    &thesis_with("t_end = 5.0", "t_end = 5.0\nhorizon = 3"),
                ),
            ],
            &["unknown.toml", "unknown field `horizon`"],
        ),
        (
            vec![
                "run".into(),
                write(
                    &dir,
                    "len.toml",
                    &thesis_with("kp = [800.0, 600.0]", "kp = [800.0, 600.0, 1.0]"),
                ),
            ],
            &["controller.kp", "expected 2 entries"],
        ),
        (
            vec![
                "run".into(),
                write(
                    &dir,
                    "neg.toml",
                    &thesis_with("kd = [140.0, 120.0]", "kd = [140.0, -1.0]"),
                ),
            ],
            &["controller.kd", "joint 2"],
        ),
        (
            vec![
                "run".into(),
                write(
                    &dir,
                    "reach.toml",
                    &thesis_with("center = [0.2, 0.2]", "center = [0.4, 0.2]"),
                ),
            ],
            &["out of reach at t = ", "point ("],
        ),
        (
            vec![
                "run".into(),
                write(&dir, "mass.toml", &thesis_with("m2 = 5.0", "m2 = -5.0")),
            ],
            &["`m2`", "must be positive"],
        ),
        (
            vec![
                "run".into(),
                write(
                    &dir,
                    "law.toml",
                    &thesis_with("pd-gravity-tracking\"", "pid\""),
                ),
            ],
            &["law.toml", "unknown variant `pid`"],
        ),
        (
            vec!["run".into(), "nosuch.toml".into()],
            &["nosuch.toml", "no scenario file"],
        ),
        (
            vec!["run".into(), "--controller".into(), "pid".into()],
            &["--controller", "unknown controller `pid`"],
        ),
        (
            vec!["run".into(), "--kp".into(), "800,abc".into()],
            &["--kp", "`abc` is not a number"],
        ),
        (
            vec!["run".into(), "--q0".into(), "1,2,3".into()],
            &["`--q0` (scenario key `initial.q`)", "expected 2 entries"],
        ),
        (
            vec!["run".into(), "--t-end".into(), "-1".into()],
            &["`--t-end` (scenario key `simulation.t_end`)"],
        ),
        (
            vec!["run".into(), "--stick-velocity".into(), "-1e-3".into()],
            &["`--stick-velocity` (scenario key `simulation.stick_velocity`)"],
        ),
        (
            vec!["certify".into(), "--stick-velocity".into(), "0".into()],
            &["`--stick-velocity` does nothing here", "--simulate"],
        ),
        (
            vec!["run".into(), "--integrator".into(), "euler".into()],
            &[
                "`--integrator` (scenario key `simulation.integrator`)",
                "euler",
            ],
        ),
        (
            vec!["compare".into(), "--controllers".into(), "pd,foo".into()],
            &["--controllers", "`foo`"],
        ),
    ];
    for (args, needles) in cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = armctl(&refs, &dir);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = stderr(&o);
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        // No sentence is said twice (a cause already inside the message above it is not repeated).
        let sentences: Vec<&str> = err
            .lines()
            .map(|l| l.trim_start().trim_start_matches("caused by: "))
            .filter(|l| l.len() > 10)
            .collect();
        for (i, a) in sentences.iter().enumerate() {
            for b in &sentences[..i] {
                assert!(!b.contains(a), "{args:?} repeats `{a}`: {err}");
            }
        }
    }
    // `--out` naming a file: said once, as what it is.
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let o = armctl(&["run", "--out", file.to_str().unwrap()], &dir);
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(
        err.contains("is a file: the output must be a folder"),
        "{err}"
    );
    assert!(!err.contains("caused by"), "{err}");
    assert!(
        !dir.join("out").exists(),
        "failed runs must not write results"
    );
}

#[test]
fn terminal_reports_fit_in_100_columns() {
    let dir = temp_dir("width");
    let panda = format!(
        "{}/../../scenarios/panda-circle.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    for args in [
        vec!["run", "--out", "o1"],
        vec!["certify", "--out", "o2"],
        vec!["certify", &panda, "--out", "o3"],
        vec!["run", &panda, "--out", "o4", "--t-end", "0.5"],
        vec!["tune", &panda],
        vec!["check-model", "--samples", "50", "--control-rate", "1000"],
    ] {
        let o = armctl(&args, &dir);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(!text.is_empty(), "{args:?}: {}", stderr(&o));
        for line in text.lines() {
            assert!(
                line.chars().count() <= 100,
                "{args:?}: {} columns: {line}",
                line.chars().count()
            );
        }
    }
    // A full gain matrix is printed row by row.
    let o = armctl(
        &[
            "run",
            "--kp",
            "800,10;10,600",
            "--out",
            "o5",
            "--t-end",
            "0.2",
        ],
        &dir,
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("Kp = [800  10]\n                 [ 10 600]"),
        "{text}"
    );
}

#[test]
fn unknown_flags_are_rejected() {
    let dir = temp_dir("flag");
    let o = armctl(&["run", "--kpp", "1"], &dir);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--kpp"));
}

#[test]
fn box_budgets_beyond_the_memory_bound_are_refused() {
    let dir = temp_dir("boxes");
    let too_many = (armctl_analysis::rigorous::MAX_BOXES + 1).to_string();
    for cmd in ["certify", "check-model"] {
        for n in ["0", too_many.as_str()] {
            let o = armctl(&[cmd, "--rigor-boxes", n], &dir);
            assert_eq!(o.status.code(), Some(2), "{cmd} --rigor-boxes {n}");
            assert!(
                stderr(&o).contains("--rigor-boxes")
                    && stderr(&o).contains("box budget must be 1 to"),
                "{}",
                stderr(&o)
            );
        }
    }
}

#[test]
fn scenario_prints_the_embedded_thesis_toml() {
    let dir = temp_dir("scenario");
    let o = armctl(&["scenario"], &dir);
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        armctl_scenario::THESIS_TOML
    );
}

#[test]
fn certify_reports_the_corrected_theorem_with_evidence() {
    let dir = temp_dir("certify");
    let o = armctl(&["certify", "--simulate", "--json", "--out", "c"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Every constant of the thesis scenario is EXACT or RIGOROUS (v_d, a_d by interval branch-and-bound).
    assert_eq!(c["status"], "CERTIFIED");
    assert_eq!(c["constants"]["v_d"]["label"], "RIGOROUS");
    assert_eq!(c["constants"]["a_d"]["label"], "RIGOROUS");
    assert_eq!(c["vacuous"], false);
    for k in ["alpha", "theta", "mu", "c"] {
        assert!(c["knobs"][k].is_number(), "knobs.{k}");
    }
    for k in [
        "lambda_m", "lambda_M", "k_C", "k_g", "v_d", "a_d", "K1", "K2", "K4", "K5", "K6",
    ] {
        let e = &c["constants"][k];
        assert!(
            e["value"].is_number() && e["label"].is_string() && e["method"].is_string(),
            "constants.{k}: {e}"
        );
    }
    for k in [
        "a1", "a2", "eta1", "eta2", "eta3", "eta4", "eta6", "epsilon", "delta", "E_star", "r1",
        "r2", "rate",
    ] {
        assert!(c["certificate"][k].is_number(), "certificate.{k}");
    }
    let r1 = c["certificate"]["r1"].as_f64().unwrap();
    assert!((r1 - 1.54283).abs() < 2e-3, "{r1}");
    assert_eq!(c["simulation"]["violations_4_4"], 0);
    assert!(dir.join("c/certificate.json").exists());
    for f in ["certificate_error", "certificate_v", "certificate_vdot"] {
        assert!(dir.join(format!("c/{f}.png")).exists(), "{f}");
    }
    let text = String::from_utf8_lossy(&o.stdout).to_lowercase();
    assert!(!text.contains("globally exponentially stable"));
}

#[test]
fn certify_scales_knobs_and_failures() {
    let dir = temp_dir("certify2");
    let o = armctl(
        &["certify", "--scale", "0.04", "--no-figures", "--out", "c"],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("STATUS: NOT CERTIFIED") && text.contains("C2 fails"),
        "{text}"
    );
    let o = armctl(
        &[
            "certify",
            "--controller",
            "computed-torque",
            "--no-figures",
            "--out",
            "c",
        ],
        &dir,
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("STATUS: NOT APPLICABLE") && text.contains("does not cover"),
        "{text}"
    );
    let o = armctl(
        &[
            "certify",
            "--alpha",
            "1.5",
            "--json",
            "--no-figures",
            "--out",
            "c",
        ],
        &dir,
    );
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(c["knobs"]["alpha"], 1.5);
    assert!((c["certificate"]["r1"].as_f64().unwrap() - 1.565).abs() < 3e-3);
    let o = armctl(
        &[
            "certify",
            "--optimize",
            "--json",
            "--no-figures",
            "--out",
            "c",
        ],
        &dir,
    );
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(c["certificate"]["r1"].as_f64().unwrap() <= 1.4395);
    let o = armctl(&["certify", "--theta", "1.5"], &dir);
    assert!(!o.status.success() && stderr(&o).contains("theta"));
}

#[test]
fn tune_and_check_model() {
    let dir = temp_dir("tune");
    let o = armctl(
        &[
            "tune",
            "--target-r1",
            "1",
            "--poles",
            "-20,-30;-25+5i",
            "--json",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let t: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!((t["s_min"].as_f64().unwrap() - 0.04445).abs() < 5e-5);
    assert!((t["s_for_target_r1"].as_f64().unwrap() - 1.397).abs() < 0.02);
    let want = [[-30.0, 0.0], [-25.0, -5.0], [-25.0, 5.0], [-20.0, 0.0]];
    for (g, w) in t["achieved_poles"].as_array().unwrap().iter().zip(want) {
        assert!(
            (g[0].as_f64().unwrap() - w[0]).abs() < 1e-9
                && (g[1].as_f64().unwrap() - w[1]).abs() < 1e-9,
            "{g}"
        );
    }
    let o = armctl(&["tune", "--poles", "1,2;-1,-2"], &dir);
    assert!(!o.status.success() && stderr(&o).contains("negative real parts"));
    // General arms: sampled (ESTIMATE) constants for the certified scale, pole placement with the full M(q0).
    for (file, n) in [
        ("scenarios/planar2-urdf.toml", 2),
        ("scenarios/panda-circle.toml", 7),
    ] {
        let o = armctl(
            &[
                "tune",
                &format!("{}/../../{file}", env!("CARGO_MANIFEST_DIR")),
                "--bandwidth",
                "25",
                "--json",
            ],
            &dir,
        );
        assert!(o.status.success(), "{file}: {}", stderr(&o));
        let t: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        // Two joints: the interval search bounds M rigorously and converges; seven: it reaches its budget (valid,
        // loose bounds), so the scales use the labelled estimates.
        let how = t["robot_constants"].as_str().unwrap();
        let want = if n == 2 {
            "lambda_m RIGOROUS"
        } else {
            "lambda_m ESTIMATE"
        };
        assert!(how.contains(want), "{file}: {how}");
        let (got, want) = (
            t["characteristic_polynomial"].as_array().unwrap(),
            t["requested_polynomial"].as_array().unwrap(),
        );
        assert_eq!(got.len(), 2 * n + 1);
        for (g, w) in got.iter().zip(want) {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            assert!((g - w).abs() <= 1e-9 * w.abs(), "{file}: {g} vs {w}");
        }
        assert_eq!(t["kp"].as_array().unwrap().len(), n);
    }
    let o = armctl(
        &[
            "tune",
            &format!(
                "{}/../../scenarios/planar2-urdf.toml",
                env!("CARGO_MANIFEST_DIR")
            ),
            "--bandwidth",
            "25",
            "--at",
            "0,0,0",
        ],
        &dir,
    );
    assert!(!o.status.success() && stderr(&o).contains("expected 2 joint angles"));
    let o = armctl(&["check-model", "--samples", "200"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(text.matches("PASS").count(), 6, "{text}");
}

fn assets(rel: &str) -> String {
    format!("{}/../../assets/{rel}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn dynamics_reproduces_the_reference_vectors_key_by_key() {
    let dir = temp_dir("dynamics");
    for robot in ["ur5", "planar2", "double_pendulum"] {
        let urdf = assets(&format!("urdf/{robot}.urdf"));
        let states = assets(&format!("reference/{robot}.json"));
        let o = armctl(
            &[
                "dynamics", "--urdf", &urdf, "--states", &states, "--out", "d.json",
            ],
            &dir,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let ours: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("d.json")).unwrap()).unwrap();
        let reference: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&states).unwrap()).unwrap();
        assert_eq!(ours["nv"], reference["nv"]);
        let flat = |v: &serde_json::Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .flat_map(|x| match x.as_array() {
                    Some(row) => row.iter().map(|y| y.as_f64().unwrap()).collect::<Vec<_>>(),
                    None => vec![x.as_f64().unwrap()],
                })
                .collect()
        };
        for (a, b) in ours["samples"]
            .as_array()
            .unwrap()
            .iter()
            .zip(reference["samples"].as_array().unwrap())
        {
            for key in [
                "M", "nle", "G", "C", "Mdot", "rnea", "aba", "ee_pos", "ee_rot", "J_ee",
            ] {
                let (x, y) = (flat(&a[key]), flat(&b[key]));
                let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let worst = x
                    .iter()
                    .zip(&y)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
                assert!(worst <= 1e-9 * scale, "{robot} {key}: {worst:e}");
            }
        }
    }
    let o = armctl(
        &[
            "dynamics",
            "--urdf",
            &assets("urdf/ur5.urdf"),
            "--tip",
            "tool0",
            "--states",
            &assets("reference/planar2.json"),
        ],
        &dir,
    );
    assert!(
        !o.status.success()
            && stderr(&o).contains("is not a moving joint of the robot")
            && stderr(&o).contains("the robot's order: [shoulder_pan_joint"),
        "{}",
        stderr(&o)
    );
}

/// A states file in another joint order is read by name: its vectors and every output come in the file's order.
#[test]
fn dynamics_maps_the_states_file_joints_by_name() {
    let dir = temp_dir("dynamics-order");
    let states = assets("reference/ur5.json");
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&states).unwrap()).unwrap();
    let perm = [3usize, 0, 5, 1, 4, 2];
    let joints: Vec<serde_json::Value> = perm
        .iter()
        .map(|&i| reference["joints"][i].clone())
        .collect();
    let samples: Vec<serde_json::Value> = reference["samples"]
        .as_array()
        .unwrap()
        .iter()
        .take(5)
        .map(|s| {
            let mut o = serde_json::Map::new();
            for key in ["q", "v", "a", "tau"] {
                o.insert(
                    key.into(),
                    serde_json::json!(perm.iter().map(|&i| s[key][i].clone()).collect::<Vec<_>>()),
                );
            }
            serde_json::Value::Object(o)
        })
        .collect();
    let doc = serde_json::json!({"gravity": reference["gravity"], "ee_frame": reference["ee_frame"], "joints": joints, "samples": samples});
    std::fs::write(dir.join("s.json"), doc.to_string()).unwrap();
    let urdf = assets("urdf/ur5.urdf");
    let o = armctl(
        &[
            "dynamics", "--urdf", &urdf, "--states", "s.json", "--out", "d.json",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let ours: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("d.json")).unwrap()).unwrap();
    for (k, (a, b)) in ours["samples"]
        .as_array()
        .unwrap()
        .iter()
        .zip(reference["samples"].as_array().unwrap())
        .enumerate()
    {
        for (i, &pi) in perm.iter().enumerate() {
            let near = |x: &serde_json::Value, y: &serde_json::Value| {
                (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-9
            };
            assert!(near(&a["G"][i], &b["G"][pi]), "sample {k} G[{i}]");
            assert!(near(&a["aba"][i], &b["aba"][pi]), "sample {k} aba[{i}]");
            for (j, &pj) in perm.iter().enumerate() {
                assert!(
                    near(&a["M"][i][j], &b["M"][pi][pj]),
                    "sample {k} M[{i}][{j}]"
                );
            }
            for r in 0..6 {
                assert!(
                    near(&a["J_ee"][r][i], &b["J_ee"][r][pi]),
                    "sample {k} J[{r}][{i}]"
                );
            }
        }
        assert_eq!(
            ours["joints"][0]["name"],
            reference["joints"][perm[0]]["name"]
        );
    }
    // A missing joint is an error listing both orders.
    let mut short = doc.clone();
    short["joints"].as_array_mut().unwrap().pop();
    std::fs::write(dir.join("short.json"), short.to_string()).unwrap();
    let o = armctl(
        &["dynamics", "--urdf", &urdf, "--states", "short.json"],
        &dir,
    );
    let e = stderr(&o);
    assert!(
        !o.status.success()
            && e.contains("does not name the robot's joint")
            && e.contains("the states file's order: [")
            && e.contains("the robot's order: ["),
        "{e}"
    );
    // An unknown sample key is an error naming it.
    let mut extra = doc.clone();
    extra["samples"][0]["qq"] = serde_json::json!([0.0]);
    std::fs::write(dir.join("extra.json"), extra.to_string()).unwrap();
    let o = armctl(
        &["dynamics", "--urdf", &urdf, "--states", "extra.json"],
        &dir,
    );
    assert!(
        !o.status.success() && stderr(&o).contains("unknown key `qq`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn inspect_and_bench_dynamics() {
    let dir = temp_dir("inspect");
    let o = armctl(&["inspect", "--urdf", &assets("urdf/ur5.urdf")], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("6 moving joints") && text.contains("shoulder_pan_joint"),
        "{text}"
    );
    let o = armctl(
        &[
            "bench",
            "dynamics",
            "--urdf",
            &assets("urdf/planar2.urdf"),
            "--states",
            "50",
            "--batches",
            "3",
            "--json",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let b: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(b["nv"], 2);
    for k in [
        "rnea", "crba", "aba", "gravity", "nle", "coriolis", "jacobian",
    ] {
        assert!(b["ns_per_call"][k].as_f64().unwrap() > 0.0, "{k}");
    }
    // A joint that moves no inertia (a point mass on its axis): every algorithm but ABA is timed, and a note says why.
    std::fs::write(
        dir.join("point.urdf"),
        "<robot name='p'><link name='a'/><link name='b'><inertial><mass value='1'/><inertia ixx='0.1' iyy='0.1' izz='0.1' ixy='0' ixz='0' iyz='0'/></inertial></link>\
         <link name='c'><inertial><mass value='0.1'/><inertia ixx='0' iyy='0' izz='0' ixy='0' ixz='0' iyz='0'/></inertial></link>\
         <joint name='j1' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 1 0'/></joint>\
         <joint name='j2' type='revolute'><parent link='b'/><child link='c'/><origin xyz='0.3 0 0'/><axis xyz='0 0 1'/></joint></robot>",
    )
    .unwrap();
    let o = armctl(
        &[
            "bench",
            "dynamics",
            "--urdf",
            "point.urdf",
            "--states",
            "20",
            "--batches",
            "3",
            "--json",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`aba` is left out") && stderr(&o).contains("`j2`"),
        "{}",
        stderr(&o)
    );
    let b: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(b["ns_per_call"]["aba"].is_null() && b["ns_per_call"]["rnea"].as_f64().unwrap() > 0.0);
    assert_eq!(b["massless_joints"], serde_json::json!(["j2"]));
    let o = armctl(&["inspect", "--urdf", "nosuch.urdf"], &dir);
    assert!(!o.status.success() && stderr(&o).contains("nosuch.urdf"));
}

#[test]
fn run_takes_urdf_scenarios() {
    let dir = temp_dir("urdfrun");
    let scenario = format!(
        "{}/../../scenarios/ur5-quintic.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = armctl(&["run", &scenario, "--out", "u", "--no-figures"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.join("u/trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.starts_with("t,q1,q2,q3,q4,q5,q6,qd1,") && header.ends_with(",x,y,z,xd,yd,zd,V"),
        "{header}"
    );
    // certify works on general arms with sampled constants, labelled ESTIMATE.
    let circle = format!(
        "{}/../../scenarios/planar2-urdf-circle.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = armctl(
        &[
            "certify",
            &circle,
            "--simulate",
            "--json",
            "--no-figures",
            "--out",
            "c",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(c["status"], "CERTIFIED (numerical constants)");
    // Interval branch-and-bound bounds the URDF thesis arm's inertia rigorously; v_d and a_d stay sampled.
    assert_eq!(c["constants"]["lambda_m"]["label"], "RIGOROUS");
    assert_eq!(c["constants"]["v_d"]["label"], "ESTIMATE");
    assert_eq!(c["simulation"]["violations_4_4"], 0);
}

/// A run that does not track, or whose torques pass the robot's effort limits, says so (stderr,
/// `metrics.json`'s `health` and the top of `report.html`); the thesis run says nothing.
#[test]
fn run_health_warnings() {
    let dir = temp_dir("health");
    let health = |args: &[&str]| -> (Vec<String>, String) {
        let mut all = vec!["run", "--no-figures", "--out", "h"];
        all.extend_from_slice(args);
        let o = armctl(&all, &dir);
        assert!(o.status.success(), "{}", stderr(&o));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("h/metrics.json")).unwrap())
                .unwrap();
        let h = m["health"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap().to_string())
            .collect();
        (h, stderr(&o))
    };
    let (h, _) = health(&[]);
    assert!(h.is_empty(), "{h:?}");
    let quiet = std::fs::read_to_string(dir.join("h/report.html")).unwrap();
    assert!(!quiet.contains("<h2>Warnings</h2>"));
    // 850 Hz: the start from the straight arm ends 3.5 rad off at every tolerance (at 1 kHz rounding decides).
    let (h, e) = health(&["--control-rate", "850"]);
    assert!(
        h.len() == 1
            && h[0].contains("does not track")
            && h[0].contains("check-model --control-rate 850"),
        "{h:?}"
    );
    assert!(e.contains("warning: the arm does not track"), "{e}");
    // ... and the report says it at the top.
    let report = std::fs::read_to_string(dir.join("h/report.html")).unwrap();
    assert!(
        report.contains("<section class=\"warn\"><h2>Warnings</h2><ul><li>the arm does not track"),
        "no warning in the report"
    );
    let scenario = format!(
        "{}/../../scenarios/planar2-urdf.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let (h, _) = health(&[&scenario]);
    assert!(
        h.iter().any(|w| w.contains("exceeds its effort limit 100")),
        "{h:?}"
    );
}

/// A copied scenario whose robot path is relative says where the path was resolved from; `bench sweep` runs from
/// any folder (its default sweep is built in).
#[test]
fn relative_robot_paths_are_explained_and_bench_sweep_runs_anywhere() {
    let dir = temp_dir("relative");
    let text = std::fs::read_to_string(format!(
        "{}/../../scenarios/ur5-quintic.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    std::fs::write(dir.join("copied.toml"), text).unwrap();
    let o = armctl(&["run", "copied.toml", "--no-figures"], &dir);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("resolved against the scenario file's folder"),
        "{e}"
    );
    let o = armctl(&["bench", "sweep", "--runs", "4", "--json"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("thesis-initial-states"));
}

/// Output folders are locked while a command writes there, a symbolic link is never followed as an output folder,
/// and names used as folder names cannot leave `out/`.
#[test]
fn output_folders_are_locked_and_names_stay_inside_out() {
    let dir = temp_dir("lock");
    std::fs::create_dir_all(dir.join("busy")).unwrap();
    let held = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(dir.join("busy/.armctl.lock"))
        .unwrap();
    held.try_lock().unwrap();
    let o = armctl(&["run", "--no-figures", "-q", "--out", "busy"], &dir);
    assert!(
        !o.status.success() && stderr(&o).contains("in use by another armctl"),
        "{}",
        stderr(&o)
    );
    drop(held);
    let o = armctl(&["run", "--no-figures", "-q", "--out", "busy"], &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(dir.join("busy"), dir.join("link")).unwrap();
        let o = armctl(&["run", "--no-figures", "-q", "--out", "link"], &dir);
        assert!(
            !o.status.success() && stderr(&o).contains("symbolic link"),
            "{}",
            stderr(&o)
        );
    }
    let thesis = armctl(&["scenario"], &dir);
    let text = String::from_utf8_lossy(&thesis.stdout)
        .replace("name = \"thesis\"", "name = \"../../escaped\"");
    std::fs::write(dir.join("evil.toml"), text).unwrap();
    let o = armctl(&["run", "evil.toml", "--no-figures", "-q"], &dir);
    assert!(
        !o.status.success() && stderr(&o).contains("`name`") && stderr(&o).contains("folder name"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("../escaped").exists() && !dir.join("out/../../escaped").exists());
}

/// A closed pipe ends the command quietly (no panic, no exit code 101).
#[cfg(unix)]
#[test]
fn a_closed_pipe_is_not_a_panic() {
    use std::process::{Command, Stdio};
    let dir = temp_dir("pipe");
    let mut child = Command::new(env!("CARGO_BIN_EXE_armctl"))
        .args([
            "dynamics",
            "--urdf",
            &assets("urdf/ur5.urdf"),
            "--states",
            &assets("reference/ur5.json"),
        ])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() != Some(101) && !err.contains("panicked"),
        "{:?} {err}",
        out.status
    );
}

/// Inputs that once hung or aborted the process end quickly, with an error naming what is wrong or a bounded run:
/// never an abort, a panic or a hang (each case is killed after a deadline and that is a failure).
#[test]
fn inputs_that_hung_or_aborted_end_with_a_clear_error() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    const DEADLINE: Duration = Duration::from_secs(60);
    let dir = temp_dir("hangs");
    let thesis = String::from_utf8_lossy(&armctl(&["scenario"], &dir).stdout).into_owned();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "phase",
            thesis.replace("phase = 0.0", "phase = 1e17"),
            vec![],
        ),
        (
            "frequency",
            thesis.replace("frequency_hz = 2.0", "frequency_hz = 1e300"),
            vec![],
        ),
        (
            "control rate",
            thesis.clone(),
            vec!["--control-rate", "1e12"],
        ),
        (
            "table spacing",
            thesis.replace("[simulation]", "[simulation]\nreference_table_dt = 1e-12"),
            vec![],
        ),
        (
            "rk4 step",
            thesis.clone(),
            vec!["--integrator", "rk4", "--dt", "5e-9"],
        ),
    ];
    for (what, text, extra) in cases {
        let file = dir.join(format!("{}.toml", what.replace(' ', "-")));
        std::fs::write(&file, text).unwrap();
        let mut args = vec![
            "run",
            file.to_str().unwrap(),
            "--no-figures",
            "-q",
            "--out",
            "o",
        ];
        args.extend(extra);
        let start = Instant::now();
        let mut child = Command::new(env!("CARGO_BIN_EXE_armctl"))
            .args(&args)
            .current_dir(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if start.elapsed() > DEADLINE {
                let _ = child.kill();
                panic!("{what}: still running after {DEADLINE:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
        assert!(
            status.code() == Some(0) || (status.code() == Some(1) && err.contains("error:")),
            "{what}: {status:?} {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("memory allocation"),
            "{what}: {err}"
        );
    }
}

/// The files of a run folder (names, hidden files left out) with their contents.
fn folder_files(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).unwrap();
            (n, bytes)
        })
        .collect()
}

/// `run` writes through a staging folder: a run killed with SIGKILL at any moment leaves either the previous run's
/// files or the new run's, or (killed during the moves of the finished files) a pending commit that the next command
/// completes; the next command removes a half-written staging folder, and a new run drops the files the previous
/// one wrote but it does not (figures of a run without figures).
#[cfg(unix)]
#[test]
fn a_killed_run_leaves_the_previous_run_or_the_new_one() {
    let dir = temp_dir("staged");
    let exe = env!("CARGO_BIN_EXE_armctl");
    // Reference folders of the two runs: A (thesis gains) and B (other gains).
    let a = armctl(&["run", "-q", "--out", "a"], &dir);
    assert!(a.status.success(), "{}", stderr(&a));
    let b = armctl(&["run", "-q", "--kp", "900,700", "--out", "b"], &dir);
    assert!(b.status.success(), "{}", stderr(&b));
    let (fa, fb) = (folder_files(&dir.join("a")), folder_files(&dir.join("b")));
    for delay_ms in [0u64, 5, 15, 30, 50, 80, 120, 170, 250, 400] {
        let target = dir.join("t");
        let _ = std::fs::remove_dir_all(&target);
        assert!(armctl(&["run", "-q", "--out", "t"], &dir).status.success());
        let mut child = std::process::Command::new(exe)
            .args(["run", "-q", "--kp", "900,700", "--out", "t"])
            .current_dir(&dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        let now = folder_files(&target);
        // report.html and metrics.json carry the run's wall time, which differs between runs of one scenario.
        let strip = |m: &std::collections::BTreeMap<String, Vec<u8>>| {
            let mut m = m.clone();
            m.remove("report.html");
            m.remove("metrics.json");
            m
        };
        let comparable = strip(&now);
        let (is_a, is_b) = (comparable == strip(&fa), comparable == strip(&fb));
        if !(is_a || is_b) {
            // Killed while the finished files were being moved in: the completion mark is there, and recovering
            // (what the next command on the folder does first) completes run B.
            assert!(
                target.join(".armctl-staging/.complete").exists(),
                "killed after {delay_ms} ms: the folder mixes two runs without a pending commit: {:?}",
                now.keys().collect::<Vec<_>>()
            );
            armctl_report::run_folder::recover(&target).unwrap();
            assert!(
                strip(&folder_files(&target)) == strip(&fb),
                "killed after {delay_ms} ms: recovery did not complete the new run"
            );
        }
        assert_eq!(
            folder_files(&target).keys().collect::<Vec<_>>(),
            fa.keys().collect::<Vec<_>>()
        );
        // The next command on the folder finishes or removes what the killed one left.
        assert!(armctl(&["run", "-q", "--no-figures", "--out", "t"], &dir)
            .status
            .success());
        assert!(!target.join(".armctl-staging").exists());
        let after = folder_files(&target);
        assert!(
            !after
                .keys()
                .any(|k| k.ends_with(".png") || k.ends_with(".svg")),
            "a run without figures keeps the previous run's figures: {:?}",
            after.keys().collect::<Vec<_>>()
        );
    }
}

/// A robot, scenario or states file that is a device (`/dev/zero` never ends) or a folder is refused at once, never
/// read without end.
#[cfg(unix)]
#[test]
fn device_and_folder_inputs_are_refused() {
    let dir = temp_dir("devices");
    let panda = std::fs::read_to_string(common::repo("scenarios/panda-sinusoid.toml")).unwrap();
    std::fs::write(
        dir.join("zero.toml"),
        panda.replace("../assets/urdf/panda.urdf", "/dev/zero"),
    )
    .unwrap();
    std::fs::write(dir.join("s.json"), r#"{"samples": []}"#).unwrap();
    for args in [
        vec!["run", "zero.toml", "-q", "--no-figures"],
        vec!["run", "/dev/zero", "-q", "--no-figures"],
        vec!["dynamics", "--urdf", "/dev/zero", "--states", "s.json"],
        vec!["dynamics", "--urdf", ".", "--states", "s.json"],
        vec!["sweep", "/dev/zero", "-q"],
    ] {
        let o = armctl(&args, &dir);
        assert!(
            !o.status.success() && stderr(&o).contains("not a regular file"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}

/// `compare` writes through the same staging as `run`: a second comparison with fewer controllers replaces the
/// folder's content (the dropped controller's folder and the figures go), and no staging folder is left behind.
#[test]
fn compare_replaces_its_folder_whole() {
    let dir = temp_dir("compare-staged");
    let o = armctl(
        &[
            "compare",
            "-q",
            "--out",
            "c",
            "--controllers",
            "pd-gravity-tracking,computed-torque",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("c/computed-torque/trajectory.csv").exists());
    assert!(dir.join("c/compare_path.png").exists());
    let o = armctl(
        &[
            "compare",
            "-q",
            "--no-figures",
            "--out",
            "c",
            "--controllers",
            "pd-gravity-tracking",
        ],
        &dir,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.join("c/computed-torque").exists());
    assert!(!dir.join("c/compare_path.png").exists());
    assert!(dir.join("c/pd-gravity-tracking/trajectory.csv").exists());
    assert!(!dir.join("c/.armctl-staging").exists());
}
