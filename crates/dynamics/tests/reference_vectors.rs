//! URDF import, RNEA, CRBA, ABA, Cholesky forward dynamics and forward kinematics against Pinocchio 4.1's reference vectors
//! (assets/reference: Pinocchio 4.1 reference vectors with their schema and licences), and the URDF thesis arm against the closed form.

use armctl_dynamics::algorithms::aba::{aba, forward_dynamics_cholesky};
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::{urdf, Data};
use armctl_dynamics::planar2::Planar2;
use nalgebra::{Vector2, Vector3};
use serde_json::Value;

/// Agreement required with Pinocchio (relative to the quantity's scale).
const REL_TOL: f64 = 1e-9;
/// URDF planar2 against the closed form.
const TOL: f64 = 1e-12;

fn assets(rel: &str) -> String {
    format!("{}/../../assets/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn matrix(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().flat_map(vector).collect()
}

fn close(what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= REL_TOL * scale, "{what}[{k}]: {g} vs {w}");
    }
}

fn check_robot(name: &str) {
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(assets(&format!("reference/{name}.json"))).unwrap(),
    )
    .unwrap();
    let g = vector(&reference["gravity"]);
    let text = std::fs::read_to_string(assets(&format!("urdf/{name}.urdf"))).unwrap();
    let model = urdf::parse(&text, Vector3::new(g[0], g[1], g[2])).unwrap();
    assert_eq!(model.nv(), reference["nv"].as_u64().unwrap() as usize);
    for (k, j) in reference["joints"].as_array().unwrap().iter().enumerate() {
        assert_eq!(
            model.joints[k].name,
            j["name"].as_str().unwrap(),
            "joint order"
        );
    }
    let mut data = Data::new(&model);
    let ee = reference["ee_frame"].as_str().unwrap();
    for (k, s) in reference["samples"].as_array().unwrap().iter().enumerate() {
        let (q, v, a) = (vector(&s["q"]), vector(&s["v"]), vector(&s["a"]));
        close(
            &format!("{name} #{k} rnea"),
            rnea(&model, &mut data, &q, &v, &a).unwrap(),
            &vector(&s["rnea"]),
        );
        close(
            &format!("{name} #{k} nle"),
            nonlinear_effects(&model, &mut data, &q, &v).unwrap(),
            &vector(&s["nle"]),
        );
        close(
            &format!("{name} #{k} G"),
            gravity(&model, &mut data, &q).unwrap(),
            &vector(&s["G"]),
        );
        close(
            &format!("{name} #{k} M"),
            crba(&model, &mut data, &q).unwrap(),
            &matrix(&s["M"]),
        );
        let tau = vector(&s["tau"]);
        close(
            &format!("{name} #{k} aba"),
            aba(&model, &mut data, &q, &v, &tau).unwrap(),
            &vector(&s["aba"]),
        );
        close(
            &format!("{name} #{k} cholesky"),
            forward_dynamics_cholesky(&model, &mut data, &q, &v, &tau).unwrap(),
            &vector(&s["aba"]),
        );
        // Round trip: rnea(aba(tau)) = tau.
        let acc = aba(&model, &mut data, &q, &v, &tau).unwrap().to_vec();
        close(
            &format!("{name} #{k} rnea(aba)"),
            rnea(&model, &mut data, &q, &v, &acc).unwrap(),
            &tau,
        );
        close(
            &format!("{name} #{k} C"),
            coriolis_matrix(&model, &mut data, &q, &v).unwrap(),
            &matrix(&s["C"]),
        );
        close(
            &format!("{name} #{k} Mdot"),
            mass_matrix_dot(&model, &mut data, &q, &v).unwrap(),
            &matrix(&s["Mdot"]),
        );
        forward_kinematics(&model, &mut data, &q).unwrap();
        close(
            &format!("{name} #{k} J_ee"),
            frame_jacobian(&model, &mut data, ee).unwrap(),
            &matrix(&s["J_ee"]),
        );
        let pose = frame_pose(&model, &data, ee).unwrap();
        close(
            &format!("{name} #{k} ee_pos"),
            pose.pos.as_slice(),
            &vector(&s["ee_pos"]),
        );
        let rot: Vec<f64> = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| pose.rot[(r, c)])
            .collect();
        close(&format!("{name} #{k} ee_rot"), &rot, &matrix(&s["ee_rot"]));
    }
}

#[test]
fn planar2_matches_pinocchio() {
    check_robot("planar2");
}

#[test]
fn ur5_matches_pinocchio() {
    check_robot("ur5");
}

#[test]
fn double_pendulum_matches_pinocchio() {
    check_robot("double_pendulum");
}

#[test]
fn urdf_thesis_arm_equals_the_closed_form() {
    let text = std::fs::read_to_string(assets("urdf/planar2.urdf")).unwrap();
    let model = urdf::parse(&text, Vector3::new(0.0, 0.0, -9.8)).unwrap();
    let mut data = Data::new(&model);
    let arm = Planar2::thesis();
    for k in 0..50 {
        let q = [0.3 * k as f64 - 7.0, 1.7 - 0.21 * k as f64];
        let v = [0.1 * k as f64 - 2.0, 3.0 - 0.13 * k as f64];
        let m = crba(&model, &mut data, &q).unwrap().to_vec();
        let mc = arm.mass(&Vector2::new(q[0], q[1]));
        for r in 0..2 {
            for c in 0..2 {
                assert!((m[r * 2 + c] - mc[(r, c)]).abs() < TOL, "M[{r}{c}]");
            }
        }
        let nle = nonlinear_effects(&model, &mut data, &q, &v)
            .unwrap()
            .to_vec();
        let qv = Vector2::new(q[0], q[1]);
        let vv = Vector2::new(v[0], v[1]);
        let want = arm.coriolis(&qv, &vv) * vv + arm.gravity_vector(&qv);
        assert!(
            (nle[0] - want[0]).abs() < 1e-11 && (nle[1] - want[1]).abs() < 1e-11,
            "nle {nle:?} vs {want}"
        );
    }
}

/// CRBA (elementary-step transforms, column forces by component) against RNEA (full 3 x 3 transforms) with unit
/// accelerations and no gravity, on the Panda, the UR5 and the branching tree (joints on different branches, a
/// prismatic joint, a skew axis, general and single-axis origin rotations).
#[test]
fn crba_equals_rnea_with_unit_accelerations() {
    let mut models = vec![urdf::parse(TREE_URDF, Vector3::zeros()).unwrap()];
    for name in ["panda", "ur5"] {
        let text = std::fs::read_to_string(assets(&format!("urdf/{name}.urdf"))).unwrap();
        models.push(urdf::parse(&text, Vector3::zeros()).unwrap());
    }
    for model in &models {
        let n = model.nv();
        let mut data = Data::new(model);
        let zero = vec![0.0; n];
        for k in 0..5 {
            let q: Vec<f64> = (0..n)
                .map(|i| 0.3 * i as f64 - 0.9 + 0.7 * k as f64)
                .collect();
            let m = crba(model, &mut data, &q).unwrap().to_vec();
            for c in 0..n {
                let mut e = vec![0.0; n];
                e[c] = 1.0;
                let col = rnea(model, &mut data, &q, &zero, &e).unwrap();
                for r in 0..n {
                    assert!(
                        (col[r] - m[r * n + c]).abs() < 1e-12,
                        "{} M[{r}][{c}] at {q:?}",
                        model.name
                    );
                }
            }
        }
    }
}

#[test]
fn bad_urdf_input_is_rejected_with_a_reason() {
    let cases = [
        ("<robot name='x'><link name='a'/>", "malformed XML"),
        ("<sdf/>", "not a URDF"),
        ("<robot name='x'><link name='a'/><link name='b'/></robot>", "2 root links"),
        (
            "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='screw'><parent link='a'/><child link='b'/></joint></robot>",
            "unknown joint type `screw`",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='floating'><parent link='a'/><child link='b'/></joint></robot>",
            "not supported",
        ),
        (
            "<robot name='x'><link name='a'/><link name='b'><inertial><mass value='-1'/></inertial></link><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>",
            "negative mass",
        ),
    ];
    let body = |inertia: &str| {
        format!(
            "<robot name='x'><link name='a'/><link name='b'><inertial><mass value='1'/><inertia {inertia}/></inertial></link><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>"
        )
    };
    let not_psd = body("ixx='1' iyy='1' izz='1' ixy='2' ixz='0' iyz='0'");
    let triangle = body("ixx='1' iyy='1' izz='3' ixy='0' ixz='0' iyz='0'");
    for (text, needle) in cases {
        let e = urdf::parse(text, Vector3::zeros()).unwrap_err().to_string();
        assert!(e.contains(needle), "`{needle}` not in `{e}`");
    }
    // Blank lines before the XML declaration (read by urdfdom) are read; errors keep their line numbers.
    let lead = "\n\n<?xml version='1.0'?>\n<robot name='x'><link name='a'/><link name='b'><inertial><mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/></inertial></link><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>";
    assert_eq!(urdf::parse(lead, Vector3::zeros()).unwrap().nv(), 1);
    let e = urdf::parse(
        "\n\n<?xml version='1.0'?>\n<robot name='x'>\n<link name=a/></robot>",
        Vector3::zeros(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("malformed XML") && e.contains("at 5:"), "{e}");
    // A joint that moves no mass: loaded with a warning (inverse dynamics is defined), ABA and simulation refused.
    let massless = "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/><child link='b'/></joint></robot>";
    let m = urdf::parse(massless, Vector3::zeros()).unwrap();
    assert_eq!(m.massless_coordinates(), vec![0]);
    assert!(
        m.warnings.len() == 1 && m.warnings[0].contains("joint `j` moves no mass"),
        "{:?}",
        m.warnings
    );
    let mut d = armctl_dynamics::model::Data::new(&m);
    let e = armctl_dynamics::algorithms::aba::aba(&m, &mut d, &[0.0], &[0.0], &[1.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("joint `j`") && e.contains("singular"), "{e}");
    let e = armctl_dynamics::urdf_arm::UrdfArm::<1>::new(m, None, 0.0)
        .expect_err("a massless joint cannot be simulated")
        .to_string();
    assert!(e.contains("joint `j` moves no mass"), "{e}");
    // A link whose mass lies on its joint's axis with no moment about it (a point mass at the origin) moves no
    // inertia either: only the joint whose axis it is, and not when the mass is off the axis or the axis turns it.
    let point = |xyz: &str, axis: &str| {
        format!(
            "<robot name='x'><link name='a'/><link name='b'><inertial><mass value='1'/><inertia ixx='0.1' iyy='0.1' izz='0.1' ixy='0' ixz='0' iyz='0'/></inertial></link>\
             <link name='c'><inertial><origin xyz='{xyz}'/><mass value='0.08'/><inertia ixx='0.01' iyy='0.01' izz='0' ixy='0' ixz='0' iyz='0'/></inertial></link>\
             <joint name='j1' type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/></joint>\
             <joint name='j2' type='revolute'><parent link='b'/><child link='c'/><origin xyz='0.3 0 0'/><axis xyz='{axis}'/></joint></robot>"
        )
    };
    for (xyz, axis, singular) in [
        ("0 0 0", "0 0 1", vec![1]),
        ("0 0 0.2", "0 0 1", vec![1]),
        ("0.05 0 0", "0 0 1", vec![]),
        ("0 0 0", "1 0 0", vec![]),
    ] {
        let m = urdf::parse(&point(xyz, axis), Vector3::zeros()).unwrap();
        assert_eq!(m.massless_coordinates(), singular, "{xyz} about {axis}");
        assert_eq!(m.warnings.len(), singular.len(), "{:?}", m.warnings);
    }
    // lower > upper (Bullet's "no limit"): no limits, with a warning naming the joint.
    let inverted = "<robot name='x'><link name='a'/><link name='b'><inertial><mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/></inertial></link><joint name='slide' type='prismatic'><parent link='a'/><child link='b'/><limit lower='1' upper='-1' effort='10' velocity='1'/></joint></robot>";
    let m = urdf::parse(inverted, Vector3::zeros()).unwrap();
    assert_eq!(m.joints[0].limits, None);
    assert!(
        m.warnings.len() == 1
            && m.warnings[0].contains("`slide`")
            && m.warnings[0].contains("no position limits"),
        "{:?}",
        m.warnings
    );
    // Inconsistent inertias: a warning naming the link by default, an error with strict checking.
    let strict = urdf::UrdfOptions {
        strict_inertia: true,
        ..Default::default()
    };
    for (text, needle) in [
        (not_psd.as_str(), "not positive semi-definite"),
        (triangle.as_str(), "triangle inequality"),
    ] {
        let m = urdf::parse(text, Vector3::zeros()).unwrap();
        assert!(
            m.warnings.len() == 1
                && m.warnings[0].contains(needle)
                && m.warnings[0].contains("link `b`"),
            "{:?}",
            m.warnings
        );
        let e = urdf::parse_with(text, Vector3::zeros(), &strict)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("strict"),
            "`{needle}` not in `{e}`"
        );
    }
    let text = std::fs::read_to_string(assets("urdf/ur5.urdf")).unwrap();
    let model = urdf::parse(&text, Vector3::zeros()).unwrap();
    let mut data = Data::new(&model);
    let e = rnea(&model, &mut data, &[0.0; 5], &[0.0; 6], &[0.0; 6]).unwrap_err();
    assert!(e.to_string().contains("`q` has 5 entries"), "{e}");
}

/// Finite but absurd magnitudes (a fuzzer found `xyz="0 0 -1e200"`, which overflowed RNEA to inf) are refused with
/// the element and the bound named; a model at the bounds evaluates to finite numbers.
#[test]
fn magnitudes_beyond_the_model_bounds_are_refused() {
    use armctl_dynamics::model::{dh, MAX_INERTIA, MAX_LENGTH, MAX_MASS, MAX_MIMIC};
    let arm = |joint_xyz: f64, com: f64, mass: f64, ixx: f64| {
        format!(
            "<robot name='x'><link name='a'/><link name='b'><inertial><origin xyz='0 0 {com:e}'/><mass value='{mass:e}'/>\
             <inertia ixx='{ixx:e}' iyy='{ixx:e}' izz='{ixx:e}' ixy='0' ixz='0' iyz='0'/></inertial></link>\
             <joint name='j' type='revolute'><origin xyz='{joint_xyz:e} 0 0'/><parent link='a'/><child link='b'/>\
             <axis xyz='0 1 0'/></joint></robot>"
        )
    };
    let g = Vector3::new(0.0, 0.0, -9.81);
    let ok = urdf::parse(&arm(MAX_LENGTH, -MAX_LENGTH, MAX_MASS, MAX_INERTIA), g).unwrap();
    let mut data = Data::new(&ok);
    let tau = rnea(&ok, &mut data, &[0.3], &[2.0], &[1.0]).unwrap()[0];
    assert!(tau.is_finite(), "{tau}");
    for (text, needle) in [
        (
            arm(1e200, 0.0, 1.0, 1.0),
            "joint `j` origin xyz: 1e200 m is beyond the largest accepted length",
        ),
        (
            arm(0.0, -1e5, 1.0, 1.0),
            "link `b` inertial origin xyz: -1e5 m",
        ),
        (
            arm(0.0, 0.0, 2e9, 1.0),
            "link `b` inertial: mass 2e9 kg is beyond",
        ),
        (
            arm(0.0, 0.0, 1.0, 1e300),
            "inertia component 1e300 kg m^2 is beyond",
        ),
    ] {
        let e = urdf::parse(&text, g).unwrap_err().to_string();
        assert!(e.contains(needle), "`{needle}` not in `{e}`");
    }
    // Mimic chains: each gear ratio 1e4 is fine alone, composed to 1e8 it is refused (in coupled mode only).
    let chain = |mult: f64| {
        let mut t = String::from("<robot name='m'><link name='l0'/>");
        for k in 1..=3 {
            t += &format!(
                "<link name='l{k}'><inertial><mass value='1'/><inertia ixx='1' iyy='1' izz='1' ixy='0' ixz='0' iyz='0'/>\
                 </inertial></link><joint name='j{k}' type='revolute'><parent link='l{}'/><child link='l{k}'/>{}</joint>",
                k - 1,
                if k > 1 { format!("<mimic joint='j{}' multiplier='{mult:e}'/>", k - 1) } else { String::new() }
            );
        }
        t + "</robot>"
    };
    const { assert!(MAX_MIMIC < 1e8) };
    let e = urdf::parse(&chain(1e4), g).unwrap_err().to_string();
    assert!(
        e.contains("joint `j3`") && e.contains("1e8 q_source"),
        "{e}"
    );
    assert_eq!(urdf::parse(&chain(1e3), g).unwrap().nv(), 1);
    let independent = urdf::UrdfOptions {
        mimic: urdf::MimicMode::Independent,
        ..Default::default()
    };
    assert_eq!(
        urdf::parse_with(&chain(1e4), g, &independent).unwrap().nv(),
        3
    );
    // DH tables: the same bounds, naming the link and key.
    let table = |a: f64, mass: f64, ixx: f64| {
        format!(
            "convention = \"standard\"\n[[link]]\ntype = \"revolute\"\na = {a:e}\nalpha = 0.0\nd = 0.0\ntheta = 0.0\n\
             mass = {mass:e}\ncom = [0.0, 0.0, 0.0]\ninertia = [{ixx:e}, {ixx:e}, {ixx:e}, 0.0, 0.0, 0.0]\n"
        )
    };
    assert_eq!(dh::parse(&table(1.0, 1.0, 1.0), g).unwrap().nv(), 1);
    for (text, needle) in [
        (table(2e4, 1.0, 1.0), "link 1: `a` = 2e4 m is beyond"),
        (table(1.0, 1e10, 1.0), "link 1: mass 1e10 kg is beyond"),
        (
            table(1.0, 1.0, 1e13),
            "link 1: inertia component 1e13 kg m^2 is beyond",
        ),
    ] {
        let e = dh::parse(&text, g).unwrap_err().to_string();
        assert!(e.contains(needle), "`{needle}` not in `{e}`");
    }
}

#[test]
fn jacobian_matches_finite_differences_of_forward_kinematics() {
    const H: f64 = 1e-6;
    let text = std::fs::read_to_string(assets("urdf/panda.urdf")).unwrap();
    let model = urdf::parse(&text, Vector3::zeros()).unwrap();
    let n = model.nv();
    let mut data = Data::new(&model);
    let q: Vec<f64> = (0..n).map(|i| 0.4 - 0.17 * i as f64).collect();
    forward_kinematics(&model, &mut data, &q).unwrap();
    let j = frame_jacobian(&model, &mut data, "panda_hand_tcp")
        .unwrap()
        .to_vec();
    for c in 0..n {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[c] += H;
        qm[c] -= H;
        forward_kinematics(&model, &mut data, &qp).unwrap();
        let pp = frame_pose(&model, &data, "panda_hand_tcp").unwrap();
        forward_kinematics(&model, &mut data, &qm).unwrap();
        let pm = frame_pose(&model, &data, "panda_hand_tcp").unwrap();
        let lin = (pp.pos - pm.pos) / (2.0 * H);
        // Angular velocity from the rotation difference: (Rp Rm^T - I) / (2h) is skew with the axis * angle.
        let d = (pp.rot * pm.rot.transpose() - nalgebra::Matrix3::identity()) / (2.0 * H);
        let ang = Vector3::new(d[(2, 1)], d[(0, 2)], d[(1, 0)]);
        for r in 0..3 {
            assert!((lin[r] - j[r * n + c]).abs() < 1e-7, "linear J[{r}][{c}]");
            assert!(
                (ang[r] - j[(r + 3) * n + c]).abs() < 1e-6,
                "angular J[{r}][{c}]"
            );
        }
    }
}

#[test]
fn perturbed_urdf_thesis_arm_equals_the_perturbed_closed_form() {
    use armctl_dynamics::perturb::{perturb_model, Perturbation};
    let text = std::fs::read_to_string(assets("urdf/planar2.urdf")).unwrap();
    let model = urdf::parse(&text, Vector3::new(0.0, 0.0, -9.8)).unwrap();
    let tip = model.frames.last().unwrap().name.clone();
    let p = Perturbation {
        mass_rel: vec![0.2, -0.15],
        mass_abs: vec![0.0, 0.3],
        com_rel: vec![-0.1, 0.05],
        inertia_rel: vec![0.3, 0.0],
        length_rel: vec![0.1, -0.05],
        payload_kg: 0.7,
    };
    let pm = perturb_model(&model, &p, &tip).unwrap();
    let arm = Planar2::new(Planar2::thesis().params().perturbed(&p).unwrap()).unwrap();
    let mut data = Data::new(&pm);
    for k in 0..20 {
        let q = [0.37 * k as f64 - 3.0, 1.1 - 0.23 * k as f64];
        let m = crba(&pm, &mut data, &q).unwrap().to_vec();
        let mc = arm.mass(&Vector2::new(q[0], q[1]));
        for r in 0..2 {
            for c in 0..2 {
                assert!(
                    (m[r * 2 + c] - mc[(r, c)]).abs() < TOL,
                    "M[{r}{c}]: {m:?} vs {mc}"
                );
            }
        }
        let g = nonlinear_effects(&pm, &mut data, &q, &[0.0, 0.0])
            .unwrap()
            .to_vec();
        let gc = arm.gravity_vector(&Vector2::new(q[0], q[1]));
        assert!(
            (g[0] - gc[0]).abs() < 1e-11 && (g[1] - gc[1]).abs() < 1e-11,
            "{g:?} vs {gc}"
        );
    }
    // No error: the same model.
    assert_eq!(
        perturb_model(&model, &Perturbation::default(), &tip).unwrap(),
        model
    );
    // Wrong lengths and masses that would vanish are errors naming the key.
    let bad = Perturbation {
        mass_rel: vec![0.1],
        ..Perturbation::default()
    };
    assert!(perturb_model(&model, &bad, &tip)
        .unwrap_err()
        .to_string()
        .contains("model_error.mass"));
    let gone = Perturbation {
        mass_rel: vec![-1.0, 0.0],
        ..Perturbation::default()
    };
    assert!(perturb_model(&model, &gone, &tip)
        .unwrap_err()
        .to_string()
        .contains("positive"));
}

/// A branching tree with a prismatic joint, a skew axis and rotated origins: every path of the joint transforms and
/// of the world-frame algorithms (joints on different branches, composite sums over subtrees).
const TREE_URDF: &str = r#"<robot name="tree">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.1 0.02 0.3" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.05" ixy="0.001" ixz="0.002" iyy="0.04" iyz="0.003" izz="0.03"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.2 0 0.05"/><mass value="1.2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.025"/></inertial></link>
  <link name="c"><inertial><origin xyz="0 0.15 0"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0.0005" ixz="0" iyy="0.012" iyz="0" izz="0.011"/></inertial></link>
  <link name="d"><inertial><origin xyz="0.05 0.05 0.1"/><mass value="0.5"/>
    <inertia ixx="0.004" ixy="0" ixz="0.0002" iyy="0.005" iyz="0" izz="0.006"/></inertial></link>
  <link name="e"><inertial><origin xyz="0 0 0.1"/><mass value="0.3"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j_a" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.2" rpy="0 0 0.4"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j_b" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0.4" rpy="1.5707963 0 0"/>
    <axis xyz="0 -1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j_c" type="continuous"><parent link="a"/><child link="c"/><origin xyz="-0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/>
    <axis xyz="0.6 0 0.8"/></joint>
  <joint name="j_d" type="prismatic"><parent link="c"/><child link="d"/><origin xyz="0 0.3 0"/>
    <axis xyz="0 1 0"/><limit lower="-0.5" upper="0.5" effort="10" velocity="1"/></joint>
  <joint name="j_e" type="revolute"><parent link="b"/><child link="e"/><origin xyz="0.25 0 0" rpy="0 0.7 0"/>
    <axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
</robot>"#;

/// The Coriolis matrix and gravity of the world-frame algorithms against their defining identities, on the Panda,
/// the UR5 and a branching tree: `C v = nle - G`, `Mdot = C + C^T` (central differences of CRBA along `v`),
/// `C(q, x) y = C(q, y) x` (Christoffel symmetry, which with the first identity makes `C` unique), the
/// dedicated gravity pass equal to `rnea(q, 0, 0)`, and ABA equal to the Cholesky solve and inverted by RNEA.
#[test]
fn coriolis_and_gravity_satisfy_their_identities() {
    // Central differences of CRBA with step H: truncation O(H^2) plus rounding O(eps / H).
    const H: f64 = 1e-6;
    const FD_TOL: f64 = 1e-7;
    let tree = urdf::parse(TREE_URDF, Vector3::new(0.0, 0.0, -9.81)).unwrap();
    assert_eq!(tree.nv(), 5);
    let mut models = vec![tree];
    for name in ["panda", "ur5"] {
        let text = std::fs::read_to_string(assets(&format!("urdf/{name}.urdf"))).unwrap();
        models.push(urdf::parse(&text, Vector3::new(0.3, -0.2, -9.81)).unwrap());
    }
    for model in &models {
        let n = model.nv();
        let mut data = Data::new(model);
        for [q, v, x] in armctl_dynamics::sampling::benchmark_states(n, 20, 11) {
            let zero = vec![0.0; n];
            let what = &model.name;
            let g = gravity(model, &mut data, &q).unwrap().to_vec();
            close(
                &format!("{what} G"),
                &g,
                rnea(model, &mut data, &q, &zero, &zero).unwrap(),
            );
            let nle = nonlinear_effects(model, &mut data, &q, &v)
                .unwrap()
                .to_vec();
            let c = coriolis_matrix(model, &mut data, &q, &v).unwrap().to_vec();
            let cv: Vec<f64> = (0..n)
                .map(|r| (0..n).map(|k| c[r * n + k] * v[k]).sum())
                .collect();
            let h: Vec<f64> = nle.iter().zip(&g).map(|(a, b)| a - b).collect();
            close(&format!("{what} C v"), &cv, &h);
            // C(q, v) x against C(q, x) v.
            let cx = coriolis_matrix(model, &mut data, &q, &x).unwrap().to_vec();
            let c_v_x: Vec<f64> = (0..n)
                .map(|r| (0..n).map(|k| c[r * n + k] * x[k]).sum())
                .collect();
            let c_x_v: Vec<f64> = (0..n)
                .map(|r| (0..n).map(|k| cx[r * n + k] * v[k]).sum())
                .collect();
            close(&format!("{what} symmetry"), &c_v_x, &c_x_v);
            // ABA (recursive, per joint kind) against the Cholesky solve of CRBA and RNEA, and RNEA(ABA) = tau.
            let acc = aba(model, &mut data, &q, &v, &x).unwrap().to_vec();
            let chol = forward_dynamics_cholesky(model, &mut data, &q, &v, &x)
                .unwrap()
                .to_vec();
            close(&format!("{what} aba"), &acc, &chol);
            close(
                &format!("{what} rnea(aba)"),
                rnea(model, &mut data, &q, &v, &acc).unwrap(),
                &x,
            );
            let plus: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a + H * b).collect();
            let minus: Vec<f64> = q.iter().zip(&v).map(|(a, b)| a - H * b).collect();
            let mp = crba(model, &mut data, &plus).unwrap().to_vec();
            let mm = crba(model, &mut data, &minus).unwrap().to_vec();
            let mdot = mass_matrix_dot(model, &mut data, &q, &v).unwrap().to_vec();
            let scale = mdot.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for k in 0..n * n {
                let fd = (mp[k] - mm[k]) / (2.0 * H);
                assert!(
                    (fd - mdot[k]).abs() <= FD_TOL * scale,
                    "{what} Mdot[{k}]: {} vs finite differences {fd}",
                    mdot[k]
                );
            }
        }
    }
}
