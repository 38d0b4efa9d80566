//! `armctl dynamics`, `armctl inspect` and `armctl bench dynamics`: the general engine on a URDF file.

use crate::args::{BenchDynamicsArgs, DynamicsArgs, InspectArgs, UrdfArgs};
use crate::table::{num, Table};
use anyhow::{bail, Context, Result};
use armctl_cli::states::{evaluate_samples, gravity_of, joint_order};
use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::coriolis_matrix;
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian_at;
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::urdf::{self, MimicMode, UrdfOptions};
use armctl_dynamics::model::{Data, Joint, JointType, Model};
use armctl_report::files::write_atomic;
use nalgebra::Vector3;
use serde_json::{json, Map, Value};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Reads a URDF file with the options of `robot` and prints its import warnings to stderr, once.
pub(crate) fn load(robot: &UrdfArgs, g: Vector3<f64>) -> Result<Model> {
    let model = load_quiet(robot, g)?;
    for w in &model.warnings {
        eprintln!("warning: `{}`: {w}", robot.urdf.display());
    }
    Ok(model)
}

fn load_quiet(robot: &UrdfArgs, g: Vector3<f64>) -> Result<Model> {
    let mimic = MimicMode::parse(&robot.mimic).context("`--mimic`")?;
    let path: &Path = &robot.urdf;
    let text = armctl_dynamics::read_text(path)
        .with_context(|| format!("cannot read `{}`", path.display()))?;
    let opts = UrdfOptions {
        strict_inertia: robot.strict_inertia,
        mimic,
    };
    urdf::parse_with(&text, g, &opts).with_context(|| format!("`{}`", path.display()))
}

fn type_name(j: &Joint) -> &'static str {
    match (j.kind, j.continuous) {
        (JointType::Revolute, false) => "revolute",
        (JointType::Revolute, true) => "continuous",
        (JointType::Prismatic, _) => "prismatic",
    }
}

/// The joints of the model as JSON, in the order `order` of coordinates, with the mimic joints that follow each.
fn joints_json(model: &Model, order: &[usize]) -> Vec<Value> {
    let free = &model.topology().free_bodies;
    order
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let b = free[c];
            let j = &model.joints[b];
            let followers: Vec<Value> = model
                .joints
                .iter()
                .filter_map(|m| {
                    let mm = m.mimic.as_ref()?;
                    (mm.source == b).then(|| {
                        json!({"name": m.name, "multiplier": mm.multiplier, "offset": mm.offset})
                    })
                })
                .collect();
            json!({
                "name": j.name,
                "type": type_name(j),
                "axis": j.axis.as_slice(),
                "parent_joint": j.parent.map(|p| model.joints[p].name.clone()),
                "idx_q": i,
                "idx_v": i,
                "lower": j.limits.map(|l| l.0),
                "upper": j.limits.map(|l| l.1),
                "mimicked_by": followers,
            })
        })
        .collect()
}

/// The default tip, or the root frame of a robot without moving joints.
fn default_tip(model: &Model) -> String {
    model
        .default_tip()
        .map(str::to_string)
        .or_else(|| model.frames.first().map(|f| f.name.clone()))
        .unwrap_or_default()
}

/// `armctl dynamics`.
pub fn dynamics(args: DynamicsArgs) -> Result<ExitCode> {
    let states: Value = serde_json::from_str(
        &armctl_dynamics::read_text(&args.states)
            .with_context(|| format!("cannot read `{}`", args.states.display()))?,
    )
    .with_context(|| format!("`{}` is not JSON", args.states.display()))?;
    let g = gravity_of(&states, args.gravity.as_deref())
        .with_context(|| format!("`{}`", args.states.display()))?;
    let model = load(&args.robot, g)?;
    let n = model.nv();
    let perm = joint_order(&states, &model, &args.states)?;
    let tip = match args.tip.clone().or_else(|| {
        states
            .get("ee_frame")
            .and_then(Value::as_str)
            .map(str::to_string)
    }) {
        Some(t) => t,
        None => default_tip(&model),
    };
    model
        .frame_or_err(&tip)
        .with_context(|| format!("`{}`", args.robot.urdf.display()))?;
    let samples = states
        .get("samples")
        .and_then(Value::as_array)
        .with_context(|| format!("`{}` has no `samples` list", args.states.display()))?;
    let singular = singular_joints(&model);
    let out_samples = evaluate_samples(samples, &model, &perm, &tip, singular.is_empty())?;
    let mimic_joints: Vec<Value> = model
        .joints
        .iter()
        .filter_map(|j| {
            let m = j.mimic.as_ref()?;
            Some(
                json!({"name": j.name, "mimics": model.joints[m.source].name,
                "multiplier": m.multiplier, "offset": m.offset}),
            )
        })
        .collect();
    let doc = json!({
        "schema": "ref-dynamics/1",
        "robot": model.name,
        "urdf": args.robot.urdf.display().to_string(),
        "generator": {"script": format!("armctl {}", env!("CARGO_PKG_VERSION"))},
        "gravity": g.as_slice(),
        "nq": n,
        "nv": n,
        "mimic_mode": args.robot.mimic,
        "mimic_joints": mimic_joints,
        "massless_joints": singular,
        "joints": joints_json(&model, &perm),
        "ee_frame": tip,
        "samples": out_samples,
    });
    let text = serde_json::to_string_pretty(&doc)? + "\n";
    match &args.out {
        Some(p) => write_atomic(p, text.as_bytes())?,
        None => print!("{text}"),
    }
    Ok(ExitCode::SUCCESS)
}

/// `armctl inspect`.
pub fn inspect(args: InspectArgs) -> Result<ExitCode> {
    let model = load_quiet(&args.robot, armctl_dynamics::GRAVITY_Z_UP)?;
    let tip = default_tip(&model);
    let notes = inspect_notes(&model);
    if args.json {
        let doc = inspect_json(&model, &args, &tip, &notes);
        println!("{}", serde_json::to_string_pretty(&doc)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "robot {} ({}): {} coordinates, {} moving joints (mimic joints: {}), moving mass {} kg, default tip `{tip}`\n",
        model.name,
        args.robot.urdf.display(),
        model.nv(),
        model.nbodies(),
        args.robot.mimic,
        num(model.mass())
    );
    print!("{}", joints_table(&model).render());
    println!(
        "\njoint order (the order of q, v, tau): {}",
        model
            .coordinate_joints()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("\ntree (fixed links merged into their moving parent; children in joint-name order):");
    let mut depth = vec![0usize; model.nbodies()];
    for (i, j) in model.joints.iter().enumerate() {
        depth[i] = j.parent.map_or(1, |p| depth[p] + 1);
        let links: Vec<&str> = model
            .frames
            .iter()
            .filter(|f| f.body == Some(i))
            .map(|f| f.name.as_str())
            .collect();
        println!(
            "{}{} -> [{}]",
            "  ".repeat(depth[i]),
            j.name,
            links.join(", ")
        );
    }
    if notes.is_empty() {
        println!("\nno warnings");
    } else {
        println!("\nwarnings:");
        for w in notes {
            println!("  - {w}");
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The model's warnings, then joints without position limits, massless leaf bodies and an arm with no moving
/// joint.
fn inspect_notes(model: &Model) -> Vec<String> {
    let mut notes = model.warnings.clone();
    for (i, j) in model.joints.iter().enumerate() {
        if j.limits.is_none() && !j.continuous && j.mimic.is_none() {
            notes.push(format!("joint `{}` has no position limits", j.name));
        }
        let is_leaf = !model.joints.iter().any(|c| c.parent == Some(i));
        if is_leaf && model.inertias[i].m == 0.0 {
            notes.push(format!("leaf body of joint `{}` is massless", j.name));
        }
    }
    if model.nv() == 0 {
        notes.push("the robot has no moving joint: every vector and matrix is empty".into());
    }
    notes
}

/// The coordinate index of body `b` (`None` for a mimic joint, which has none).
fn coordinate_of(model: &Model, b: usize) -> Option<usize> {
    model.topology().free_bodies.iter().position(|&f| f == b)
}

/// `inspect --json`: the robot, its joint order, default tip, mass, every joint and the warnings.
fn inspect_json(model: &Model, args: &InspectArgs, tip: &str, notes: &[String]) -> Value {
    let joints: Vec<Value> = model
        .joints
        .iter()
        .enumerate()
        .map(|(b, j)| {
            json!({
                "name": j.name,
                "type": type_name(j),
                "axis": j.axis.as_slice(),
                "parent_joint": j.parent.map(|p| model.joints[p].name.clone()),
                "coordinate": coordinate_of(model, b),
                "mimics": j.mimic.as_ref().map(|m| json!({
                    "joint": model.joints[m.source].name,
                    "multiplier": m.multiplier,
                    "offset": m.offset,
                })),
                "lower": j.limits.map(|l| l.0),
                "upper": j.limits.map(|l| l.1),
                "effort": j.effort,
                "velocity": j.velocity,
                "damping": j.damping,
                "friction": j.friction,
                "body_mass": model.inertias[b].m,
                "links": model.frames.iter().filter(|f| f.body == Some(b)).map(|f| f.name.clone()).collect::<Vec<_>>(),
            })
        })
        .collect();
    let order: Vec<&str> = model.coordinate_joints().map(|j| j.name.as_str()).collect();
    json!({
        "robot": model.name,
        "urdf": args.robot.urdf.display().to_string(),
        "mimic_mode": args.robot.mimic,
        "nv": model.nv(),
        "nbodies": model.nbodies(),
        "joint_order": order,
        "default_tip": tip,
        "moving_mass": model.mass(),
        "joints": joints,
        "warnings": notes,
    })
}

/// The table of `inspect`: one row per joint (coordinate, type, axis, parent, mimic, limits, effort, velocity,
/// damping, friction, body mass).
fn joints_table(model: &Model) -> Table {
    let mimic_text = |j: &Joint| {
        j.mimic.as_ref().map(|m| {
            format!(
                "{} * {} + {}",
                num(m.multiplier),
                model.joints[m.source].name,
                num(m.offset)
            )
        })
    };
    let mut t = Table::new(&[
        "coord",
        "joint",
        "type",
        "axis",
        "parent",
        "mimics",
        "limits (rad or m)",
        "effort",
        "velocity",
        "damping",
        "friction",
        "body mass (kg)",
    ]);
    for (i, j) in model.joints.iter().enumerate() {
        let opt = |x: Option<f64>| x.map_or("-".to_string(), num);
        t.row(vec![
            coordinate_of(model, i).map_or("-".to_string(), |c| format!("{}", c + 1)),
            j.name.clone(),
            type_name(j).into(),
            format!(
                "({}, {}, {})",
                num(j.axis[0]),
                num(j.axis[1]),
                num(j.axis[2])
            ),
            j.parent
                .map_or("base".to_string(), |p| model.joints[p].name.clone()),
            mimic_text(j).unwrap_or_else(|| "-".into()),
            j.limits.map_or("-".to_string(), |(a, b)| {
                format!("[{}, {}]", num(a), num(b))
            }),
            opt(j.effort),
            opt(j.velocity),
            num(j.damping),
            num(j.friction),
            num(model.inertias[i].m),
        ]);
    }
    t
}

/// The joints that move no mass or inertia ([`Model::massless_coordinates`]): with any, M is singular, forward
/// dynamics is undefined and `aba` is left out, which a note on stderr says.
fn singular_joints(model: &Model) -> Vec<String> {
    let singular: Vec<String> = model
        .massless_coordinates()
        .iter()
        .filter_map(|&k| model.coordinate_joints().nth(k).map(|j| j.name.clone()))
        .collect();
    if !singular.is_empty() {
        eprintln!(
            "note: `aba` is left out: M(q) is singular (joint{} {} move{} no mass or inertia)",
            if singular.len() > 1 { "s" } else { "" },
            singular
                .iter()
                .map(|j| format!("`{j}`"))
                .collect::<Vec<_>>()
                .join(", "),
            if singular.len() > 1 { "" } else { "s" }
        );
    }
    singular
}

/// `armctl bench dynamics`.
pub fn bench(args: BenchDynamicsArgs) -> Result<ExitCode> {
    if args.states == 0 || args.batches == 0 {
        bail!("`--states` and `--batches` must be at least 1");
    }
    const MAX_CALLS: usize = 100_000_000;
    if args.states.saturating_mul(args.batches) > MAX_CALLS {
        bail!("`--states` x `--batches` is above {MAX_CALLS} calls per algorithm");
    }
    let model = load(&args.robot, armctl_dynamics::GRAVITY_Z_UP)?;
    let n = model.nv();
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(12345);
    let mut draw = |scale: f64| -> Vec<f64> { (0..n).map(|_| rng.symmetric(scale)).collect() };
    let states: Vec<[Vec<f64>; 4]> = (0..args.states)
        .map(|_| [draw(std::f64::consts::PI), draw(2.0), draw(2.0), draw(10.0)])
        .collect();
    let tip = default_tip(&model);
    let singular = singular_joints(&model);
    let mut data = Data::new(&model);
    let mut sink = 0.0;
    let mut results = Map::new();
    type Algo<'a> = Box<
        dyn FnMut(&mut Data, &[Vec<f64>; 4]) -> Result<f64, armctl_dynamics::DynamicsError> + 'a,
    >;
    let first = |x: &[f64]| x.first().copied().unwrap_or(0.0);
    let algos: Vec<(&str, Algo)> = vec![
        (
            "rnea",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                rnea(&model, d, &s[0], &s[1], &s[2]).map(first)
            }),
        ),
        (
            "crba",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| crba(&model, d, &s[0]).map(first)),
        ),
        (
            "aba",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                aba(&model, d, &s[0], &s[1], &s[3]).map(first)
            }),
        ),
        (
            "gravity",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| gravity(&model, d, &s[0]).map(first)),
        ),
        (
            "nle",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                nonlinear_effects(&model, d, &s[0], &s[1]).map(first)
            }),
        ),
        (
            "coriolis",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                coriolis_matrix(&model, d, &s[0], &s[1]).map(first)
            }),
        ),
        (
            "jacobian",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                frame_jacobian_at(&model, d, &s[0], &tip).map(first)
            }),
        ),
    ];
    for (name, mut f) in algos {
        if name == "aba" && !singular.is_empty() {
            continue;
        }
        // One checked call on every state first: a failing algorithm is an error, never a timing.
        for (k, s) in states.iter().enumerate() {
            let x = f(&mut data, s).with_context(|| format!("`{name}` on seeded state {k}"))?;
            if !x.is_finite() {
                bail!("`{name}` on seeded state {k} gave a non-finite result");
            }
        }
        let mut per_batch = Vec::with_capacity(args.batches);
        for _ in 0..args.batches {
            let start = Instant::now();
            for s in &states {
                sink += f(&mut data, s).unwrap_or(0.0);
            }
            per_batch.push(start.elapsed().as_secs_f64() * 1e9 / args.states as f64);
        }
        per_batch.sort_by(f64::total_cmp);
        results.insert(name.to_string(), json!(per_batch[per_batch.len() / 2]));
    }
    std::hint::black_box(sink);
    let cpu = super::bench::cpu_name();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"robot": model.name, "nv": n, "nbodies": model.nbodies(), "ns_per_call": results, "cpu": cpu, "massless_joints": singular})
            )?
        );
    } else {
        println!("{} (nv = {n}) on {cpu}: median ns per call over {} batches of {} seeded random states\n", model.name, args.batches, args.states);
        let mut t = Table::new(&["algorithm", "ns/call"]);
        for (k, v) in &results {
            t.row(vec![k.clone(), format!("{:.0}", v.as_f64().unwrap_or(0.0))]);
        }
        print!("{}", t.render());
    }
    Ok(ExitCode::SUCCESS)
}
