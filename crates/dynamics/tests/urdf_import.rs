//! The URDF importer's rules, one test each: fixed-joint axes, joint-name order, mimic joints (coupled and
//! independent), the default tip, inertia warnings and `strict_inertia`, and the refusals with their reasons.

use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::{frame_jacobian, frame_jacobian_at};
use armctl_dynamics::algorithms::kinematics::forward_kinematics;
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::urdf::{self, MimicMode, UrdfOptions};
use armctl_dynamics::model::{Data, Model};
use armctl_dynamics::sampling::SplitMix64;
use nalgebra::Vector3;

/// Round-off bound for sums of a few hundred products of O(1) numbers.
const TOL: f64 = 1e-11;

const G: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

fn link(name: &str, mass: f64, ixx: f64) -> String {
    format!(
        "<link name='{name}'><inertial><origin xyz='0.02 0.01 0.1' rpy='0.3 0.2 0.1'/><mass value='{mass}'/>\
         <inertia ixx='{ixx}' iyy='{ixx}' izz='{}' ixy='0' ixz='0' iyz='0'/></inertial></link>",
        ixx * 0.5
    )
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, axis: &str, extra: &str) -> String {
    format!(
        "<joint name='{name}' type='{kind}'><parent link='{parent}'/><child link='{child}'/>\
         <origin xyz='0 0.05 0.3' rpy='0.1 0 0.2'/><axis xyz='{axis}'/>\
         <limit lower='-2' upper='2' effort='50' velocity='3'/>{extra}</joint>"
    )
}

/// An arm of three joints with a two-finger gripper: `finger_right` mimics `finger_left` (multiplier `mult`,
/// offset `off`), `thumb` mimics `finger_right` (a chain); the tool frame hangs off the wrist by a fixed joint whose
/// axis is zero; the gripper's joints are listed in the file out of name order.
fn gripper_arm(mult: f64, off: f64) -> String {
    [
        "<robot name='gripper_arm'>".to_string(),
        "<link name='world'/>".into(),
        link("base", 2.0, 0.02),
        link("upper", 1.5, 0.03),
        link("fore", 1.0, 0.02),
        link("wrist", 0.5, 0.01),
        "<link name='tool'/>".into(),
        link("left", 0.1, 0.001),
        link("right", 0.12, 0.001),
        link("thumb_link", 0.05, 0.0005),
        joint("anchor", "fixed", "world", "base", "0 0 0", ""),
        joint("shoulder", "revolute", "base", "upper", "0 0 1", ""),
        joint("elbow", "revolute", "upper", "fore", "0 1 0", ""),
        joint("wrist_roll", "continuous", "fore", "wrist", "1 0 0", ""),
        joint("z_tool_mount", "fixed", "wrist", "tool", "0 0 0", ""),
        joint(
            "finger_right",
            "prismatic",
            "wrist",
            "right",
            "0 1 0",
            &format!("<mimic joint='finger_left' multiplier='{mult}' offset='{off}'/>"),
        ),
        joint("finger_left", "prismatic", "wrist", "left", "0 1 0", ""),
        joint(
            "thumb",
            "revolute",
            "wrist",
            "thumb_link",
            "0 0 1",
            "<mimic joint='finger_right' multiplier='2' offset='-0.1'/>",
        ),
        "</robot>".into(),
    ]
    .concat()
}

fn load(text: &str, mimic: MimicMode) -> Model {
    urdf::parse_with(
        text,
        G,
        &UrdfOptions {
            mimic,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn names(m: &Model) -> Vec<&str> {
    m.coordinate_joints().map(|j| j.name.as_str()).collect()
}

fn draw(rng: &mut SplitMix64, n: usize, scale: f64) -> Vec<f64> {
    (0..n).map(|_| rng.symmetric(scale)).collect()
}

fn close(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= TOL * (1.0 + y.abs()),
            "{what}[{i}]: {x} vs {y}"
        );
    }
}

#[test]
fn fixed_joint_axis_is_ignored_and_moving_zero_axis_is_refused() {
    let m = load(&gripper_arm(1.0, 0.0), MimicMode::Independent);
    assert_eq!(m.nbodies(), 6);
    let bad = gripper_arm(1.0, 0.0).replace(
        "<child link='upper'/><origin xyz='0 0.05 0.3' rpy='0.1 0 0.2'/><axis xyz='0 0 1'/>",
        "<child link='upper'/><origin xyz='0 0.05 0.3' rpy='0.1 0 0.2'/><axis xyz='0 0 0'/>",
    );
    let e = urdf::parse(&bad, G).unwrap_err().to_string();
    assert!(e.contains("shoulder") && e.contains("axis"), "{e}");
}

#[test]
fn children_are_visited_in_joint_name_order() {
    let m = load(&gripper_arm(1.0, 0.0), MimicMode::Independent);
    assert_eq!(
        names(&m),
        [
            "shoulder",
            "elbow",
            "wrist_roll",
            "finger_left",
            "finger_right",
            "thumb"
        ]
    );
    let c = load(&gripper_arm(1.0, 0.0), MimicMode::Coupled);
    assert_eq!(
        names(&c),
        ["shoulder", "elbow", "wrist_roll", "finger_left"]
    );
}

#[test]
fn mimic_chain_composes_multipliers_and_offsets() {
    let c = load(&gripper_arm(-1.5, 0.02), MimicMode::Coupled);
    let coords = &c.topology().coordinates;
    let body = |name: &str| c.joints.iter().position(|j| j.name == name).unwrap();
    let right = coords[body("finger_right")];
    assert_eq!(right.index, 3);
    assert!((right.multiplier + 1.5).abs() < TOL && (right.offset - 0.02).abs() < TOL);
    // thumb = 2 right - 0.1 = 2 (-1.5 left + 0.02) - 0.1.
    let thumb = coords[body("thumb")];
    assert_eq!(thumb.index, 3);
    assert!((thumb.multiplier + 3.0).abs() < TOL && (thumb.offset - (0.04 - 0.1)).abs() < TOL);
}

/// The coupled model is the independent one restricted to `q_b = m q + o`: every quantity is its projection
/// through the (affine) mimic map `G`, e.g. `M_c = G^T M G`, `J_c = J G`, and ABA inverts RNEA.
#[test]
fn coupled_dynamics_are_the_projection_of_the_independent_model() {
    let text = gripper_arm(-1.5, 0.02);
    let c = load(&text, MimicMode::Coupled);
    let f = load(&text, MimicMode::Independent);
    let (n, nb) = (c.nv(), f.nv());
    assert_eq!((n, nb), (4, 6));
    // Both models list bodies in the same order, so the coupled model's map applies to the independent one.
    let gmap: Vec<(usize, f64)> = c
        .topology()
        .coordinates
        .iter()
        .map(|k| (k.index, k.multiplier))
        .collect();
    let project_vec = |x: &[f64]| {
        let mut out = vec![0.0; n];
        for (b, &(k, m)) in gmap.iter().enumerate() {
            out[k] += m * x[b];
        }
        out
    };
    let project_mat = |a: &[f64]| {
        let mut out = vec![0.0; n * n];
        for (r, &(kr, mr)) in gmap.iter().enumerate() {
            for (s, &(ks, ms)) in gmap.iter().enumerate() {
                out[kr * n + ks] += mr * ms * a[r * nb + s];
            }
        }
        out
    };
    let (mut dc, mut df) = (Data::new(&c), Data::new(&f));
    let mut rng = SplitMix64::new(7);
    for _ in 0..20 {
        let (q, v, a, tau) = (
            draw(&mut rng, n, 1.5),
            draw(&mut rng, n, 2.0),
            draw(&mut rng, n, 2.0),
            draw(&mut rng, n, 10.0),
        );
        let (mut qb, mut vb, mut ab) = (vec![0.0; nb], vec![0.0; nb], vec![0.0; nb]);
        c.expand_positions(&q, &mut qb);
        c.expand_rates(&v, &mut vb);
        c.expand_rates(&a, &mut ab);
        let m_c = crba(&c, &mut dc, &q).unwrap().to_vec();
        close(&m_c, &project_mat(crba(&f, &mut df, &qb).unwrap()), "M");
        close(
            gravity(&c, &mut dc, &q).unwrap(),
            &project_vec(gravity(&f, &mut df, &qb).unwrap()),
            "G",
        );
        let nle_c = nonlinear_effects(&c, &mut dc, &q, &v).unwrap().to_vec();
        close(
            &nle_c,
            &project_vec(nonlinear_effects(&f, &mut df, &qb, &vb).unwrap()),
            "nle",
        );
        close(
            rnea(&c, &mut dc, &q, &v, &a).unwrap(),
            &project_vec(rnea(&f, &mut df, &qb, &vb, &ab).unwrap()),
            "rnea",
        );
        close(
            mass_matrix_dot(&c, &mut dc, &q, &v).unwrap(),
            &project_mat(mass_matrix_dot(&f, &mut df, &qb, &vb).unwrap()),
            "Mdot",
        );
        // C v = nle - G on the coupled model.
        let cm = coriolis_matrix(&c, &mut dc, &q, &v).unwrap().to_vec();
        let g_c = gravity(&c, &mut dc, &q).unwrap().to_vec();
        let cv: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| cm[i * n + j] * v[j]).sum::<f64>() + g_c[i])
            .collect();
        close(&cv, &nle_c, "C v + G");
        // ABA inverts RNEA.
        let acc = aba(&c, &mut dc, &q, &v, &tau).unwrap().to_vec();
        close(rnea(&c, &mut dc, &q, &v, &acc).unwrap(), &tau, "rnea(aba)");
        // Jacobian of the tool frame: J_c = J G.
        forward_kinematics(&c, &mut dc, &q).unwrap();
        let jc = frame_jacobian(&c, &mut dc, "thumb_link").unwrap().to_vec();
        forward_kinematics(&f, &mut df, &qb).unwrap();
        let jf = frame_jacobian(&f, &mut df, "thumb_link").unwrap().to_vec();
        let mut jp = vec![0.0; 6 * n];
        for r in 0..6 {
            for (b, &(k, m)) in gmap.iter().enumerate() {
                jp[r * n + k] += m * jf[r * nb + b];
            }
        }
        close(&jc, &jp, "J");
    }
}

/// The coupled inertia by finite differences of the kinetic energy along the constraint: `v^T M_c v = sum over
/// bodies`, checked independently of the projection code through the independent model's energy.
#[test]
fn coupled_kinetic_energy_matches_the_independent_model() {
    let text = gripper_arm(0.7, 0.0);
    let c = load(&text, MimicMode::Coupled);
    let f = load(&text, MimicMode::Independent);
    let (mut dc, mut df) = (Data::new(&c), Data::new(&f));
    let mut rng = SplitMix64::new(11);
    for _ in 0..10 {
        let q = draw(&mut rng, c.nv(), 1.0);
        let v = draw(&mut rng, c.nv(), 1.0);
        let (mut qb, mut vb) = (vec![0.0; f.nv()], vec![0.0; f.nv()]);
        c.expand_positions(&q, &mut qb);
        c.expand_rates(&v, &mut vb);
        let quad = |m: &[f64], x: &[f64]| -> f64 {
            let n = x.len();
            (0..n)
                .map(|i| (0..n).map(|j| x[i] * m[i * n + j] * x[j]).sum::<f64>())
                .sum()
        };
        let ec = quad(crba(&c, &mut dc, &q).unwrap(), &v);
        let ef = quad(crba(&f, &mut df, &qb).unwrap(), &vb);
        assert!((ec - ef).abs() < TOL * (1.0 + ef.abs()), "{ec} vs {ef}");
        assert!(ec > 0.0);
    }
}

#[test]
fn default_tip_is_the_tool_frame_of_the_deepest_chain_never_a_base_link() {
    let m = load(&gripper_arm(1.0, 0.0), MimicMode::Coupled);
    // wrist, left, right and thumb_link are all at depth 4 (thumb is the last in joint order); the tool frame is on
    // the wrist body. Make the wrist chain the deepest by loading only the arm.
    let arm = gripper_arm(1.0, 0.0)
        .split("<joint name='finger_right'")
        .next()
        .unwrap()
        .to_string()
        + "</robot>";
    let arm = arm
        .replace(&link("left", 0.1, 0.001), "")
        .replace(&link("right", 0.12, 0.001), "")
        .replace(&link("thumb_link", 0.05, 0.0005), "");
    let a = urdf::parse(&arm, G).unwrap();
    assert_eq!(a.default_tip(), Some("tool"));
    assert_eq!(m.default_tip(), Some("thumb_link"));
    for model in [&a, &m] {
        let tip = model.default_tip().unwrap();
        assert!(
            model.frame(tip).unwrap().body.is_some(),
            "{tip} is welded to the base"
        );
    }
}

#[test]
fn inertia_problems_warn_by_default_and_refuse_when_strict() {
    let text = gripper_arm(1.0, 0.0).replace(
        "<inertia ixx='0.03' iyy='0.03' izz='0.015'",
        "<inertia ixx='0.03' iyy='0.03' izz='0.09'",
    );
    let m = urdf::parse(&text, G).unwrap();
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    assert!(
        m.warnings[0].contains("link `upper`") && m.warnings[0].contains("triangle"),
        "{:?}",
        m.warnings
    );
    let strict = UrdfOptions {
        strict_inertia: true,
        ..Default::default()
    };
    let e = urdf::parse_with(&text, G, &strict).unwrap_err().to_string();
    assert!(e.contains("link `upper`"), "{e}");
    // A tiny negative moment relative to the others is round-off, not a problem.
    let tiny = gripper_arm(1.0, 0.0).replace(
        "<inertia ixx='0.01' iyy='0.01' izz='0.005'",
        "<inertia ixx='0.01' iyy='0.01' izz='-1e-14'",
    );
    assert_ne!(tiny, gripper_arm(1.0, 0.0));
    let m = urdf::parse_with(&tiny, G, &strict).unwrap();
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn a_robot_without_moving_joints_loads_with_empty_dynamics() {
    let text = "<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='fixed'><parent link='a'/><child link='b'/><axis xyz='0 0 0'/></joint></robot>";
    let m = urdf::parse(text, G).unwrap();
    assert_eq!((m.nv(), m.nbodies()), (0, 0));
    let mut d = Data::new(&m);
    assert!(crba(&m, &mut d, &[]).unwrap().is_empty());
    assert!(gravity(&m, &mut d, &[]).unwrap().is_empty());
    assert!(aba(&m, &mut d, &[], &[], &[]).unwrap().is_empty());
}

#[test]
fn refusals_name_what_is_wrong() {
    let two = "<link name='a'/><link name='b'/>";
    let rev = |name: &str, p: &str, c: &str, extra: &str| {
        format!("<joint name='{name}' type='revolute'><parent link='{p}'/><child link='{c}'/><axis xyz='0 0 1'/>{extra}</joint>")
    };
    let robot = |body: String| {
        format!("<robot name='r' xmlns:xacro='http://www.ros.org/wiki/xacro'>{body}</robot>")
    };
    let cases: Vec<(String, &str)> = vec![
        ("<robot name='r'/>".into(), "no <link>"),
        (robot(format!("<xacro:macro name='m'/>{two}")), "xacro"),
        (
            robot(format!(
                "{two}<link name='c'><origin xyz='${{l}} 0 0'/></link>"
            )),
            "xacro",
        ),
        (
            robot(format!("{two}<link name='a'/>{}", rev("j", "a", "b", ""))),
            "named `a`",
        ),
        (
            robot(format!(
                "{two}<link name='c'/>{}{}",
                rev("j", "a", "b", ""),
                rev("j", "b", "c", "")
            )),
            "named `j`",
        ),
        (robot(format!("{two}{}", rev("j", "b", "b", ""))), "`b`"),
        (
            robot(format!(
                "{two}<link name='c'/><link name='d'/>{}{}",
                rev("j", "a", "b", ""),
                rev("k", "d", "c", "")
            )),
            "root",
        ),
        (
            robot(format!(
                "{two}<link name='c'/>{}{}",
                rev("j", "a", "b", "<mimic joint='k'/>"),
                rev("k", "b", "c", "<mimic joint='j'/>")
            )),
            "cycle",
        ),
        (
            robot(format!(
                "{two}{}",
                rev("j", "a", "b", "<mimic joint='nowhere'/>")
            )),
            "--mimic independent",
        ),
    ];
    for (text, needle) in cases {
        let e = urdf::parse(&text, G)
            .err()
            .unwrap_or_else(|| panic!("accepted: {text}"))
            .to_string();
        assert!(e.contains(needle), "`{needle}` not in `{e}` for {text}");
    }
    // Treated as ordinary joints, the mimic tags no longer matter.
    let text = robot(format!(
        "{two}{}",
        rev("j", "a", "b", "<mimic joint='nowhere'/>")
    ))
    .replace("<link name='b'/>", &link("b", 1.0, 0.01));
    assert_eq!(load(&text, MimicMode::Independent).nv(), 1);
}

/// The one-call Jacobian (forward kinematics of the frame's support only) equals full forward kinematics followed
/// by the Jacobian, for every frame of a branching tree, with mimic joints coupled and independent.
#[test]
fn support_only_jacobian_equals_the_full_one_on_every_frame() {
    let mut rng = SplitMix64::new(3);
    for mode in [MimicMode::Coupled, MimicMode::Independent] {
        let m = load(&gripper_arm(-1.5, 0.02), mode);
        let (mut full, mut support) = (Data::new(&m), Data::new(&m));
        for _ in 0..5 {
            let q = draw(&mut rng, m.nv(), 1.5);
            forward_kinematics(&m, &mut full, &q).unwrap();
            for f in &m.frames {
                let want = frame_jacobian(&m, &mut full, &f.name).unwrap().to_vec();
                // A stale workspace from another frame must not leak into the result.
                let got = frame_jacobian_at(&m, &mut support, &q, &f.name).unwrap();
                assert_eq!(got, &want[..], "{} {:?}", f.name, mode);
            }
        }
        let e = frame_jacobian_at(&m, &mut support, &[0.0], "tool")
            .unwrap_err()
            .to_string();
        assert!(e.contains("q"), "{e}");
    }
}
