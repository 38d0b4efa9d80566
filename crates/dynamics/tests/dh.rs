//! DH import: the thesis arm in both conventions equals the closed form; a prismatic joint; bad tables.

use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, rnea};
use armctl_dynamics::model::{dh, Data};
use armctl_dynamics::planar2::Planar2;
use nalgebra::{Vector2, Vector3};

const TOL: f64 = 1e-12;

fn load(name: &str) -> armctl_dynamics::model::Model {
    let path = format!("{}/../../assets/dh/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    dh::parse(
        &std::fs::read_to_string(path).unwrap(),
        Vector3::new(0.0, -9.8, 0.0),
    )
    .unwrap()
}

#[test]
fn thesis_arm_in_both_conventions_equals_the_closed_form() {
    let arm = Planar2::thesis();
    for name in ["planar2-standard", "planar2-modified"] {
        let model = load(name);
        let mut data = Data::new(&model);
        for k in 0..40 {
            let q = [0.37 * k as f64 - 6.0, 2.1 - 0.19 * k as f64];
            let qv = Vector2::new(q[0], q[1]);
            let m = crba(&model, &mut data, &q).unwrap().to_vec();
            let mc = arm.mass(&qv);
            for r in 0..2 {
                for c in 0..2 {
                    assert!(
                        (m[r * 2 + c] - mc[(r, c)]).abs() < TOL,
                        "{name}: M[{r}][{c}] {} vs {}",
                        m[r * 2 + c],
                        mc[(r, c)]
                    );
                }
            }
            let g = gravity(&model, &mut data, &q).unwrap().to_vec();
            let gc = arm.gravity_vector(&qv);
            assert!(
                (g[0] - gc[0]).abs() < 1e-11 && (g[1] - gc[1]).abs() < 1e-11,
                "{name}: G {g:?} vs {gc}"
            );
        }
    }
    // Standard DH: the last frame is the tip.
    let model = load("planar2-standard");
    let mut data = Data::new(&model);
    let q = [0.4, 1.1];
    forward_kinematics(&model, &mut data, &q).unwrap();
    let tip = frame_pose(&model, &data, "tool").unwrap().pos;
    let want = arm.forward_kinematics(&Vector2::new(q[0], q[1])).1;
    assert!((tip[0] - want[0]).abs() < TOL && (tip[1] - want[1]).abs() < TOL && tip[2].abs() < TOL);
}

#[test]
fn prismatic_joint_carries_its_mass() {
    // A vertical prismatic joint (axis z) under gravity along -z: G = m g for the lifted mass.
    let text = r#"
        convention = "standard"
        [[link]]
        type = "prismatic"
        mass = 2.0
        com = [0.0, 0.0, 0.0]
        inertia = [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]
    "#;
    let model = dh::parse(text, Vector3::new(0.0, 0.0, -9.81)).unwrap();
    let mut data = Data::new(&model);
    let g = gravity(&model, &mut data, &[0.3]).unwrap()[0];
    assert!((g - 2.0 * 9.81).abs() < TOL, "{g}");
    let tau = rnea(&model, &mut data, &[0.3], &[0.0], &[1.5]).unwrap()[0];
    assert!((tau - 2.0 * (9.81 + 1.5)).abs() < TOL, "{tau}");
}

#[test]
fn bad_tables_are_rejected() {
    let g = Vector3::zeros();
    let cases = [
        ("convention = \"standard\"\nlink = []", "no [[link]]"),
        ("convention = \"sideways\"\n", "sideways"),
        (
            "convention = \"standard\"\n[[link]]\ntype = \"screw\"\nmass = 1.0\ncom = [0,0,0]\ninertia = [1,1,1,0,0,0]",
            "unknown type `screw`",
        ),
        (
            "convention = \"standard\"\n[[link]]\ntype = \"revolute\"\nmass = 1.0\ncom = [0,0,0]\ninertia = [1,1,3,0,0,0]",
            "triangle inequality",
        ),
        (
            "convention = \"standard\"\n[[link]]\ntype = \"revolute\"\nmass = 1.0\ncom = [0,0,0]\ninertia = [1,1,1,0,0,0]\nbogus = 1",
            "unknown field `bogus`",
        ),
    ];
    for (text, needle) in cases {
        let e = dh::parse(text, g).unwrap_err().to_string();
        assert!(e.contains(needle), "`{needle}` not in `{e}`");
    }
}
