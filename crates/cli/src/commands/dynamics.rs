//! `armctl dynamics`, `armctl inspect` and `armctl bench dynamics`: the general engine on a URDF file.

use crate::args::{BenchDynamicsArgs, DynamicsArgs, InspectArgs, UrdfArgs};
use crate::table::{num, Table};
use anyhow::{bail, Context, Result};
use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::{frame_jacobian, frame_jacobian_at};
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::urdf::{self, MimicMode, UrdfOptions};
use armctl_dynamics::model::{Data, Joint, JointType, Model};
use armctl_report::files::write_atomic;
use nalgebra::Vector3;
use serde_json::{json, Map, Value};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// The keys a sample of a states file may carry: the inputs and the outputs `armctl dynamics` writes (so that a
/// reference file or an earlier output is a valid input).
const SAMPLE_KEYS: [&str; 15] = [
    "q", "v", "a", "tau", "M", "G", "nle", "C", "Mdot", "rnea", "aba", "ee_pos", "ee_rot", "J_ee",
    "note",
];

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

/// Row-major `r x c` matrix `flat` as a list of rows, rows and columns taken in the order `ri`, `ci`.
fn rows_in(flat: &[f64], c: usize, ri: &[usize], ci: &[usize]) -> Value {
    json!(ri
        .iter()
        .map(|&i| ci.iter().map(|&j| flat[i * c + j]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

fn vec_in(v: &[f64], order: &[usize]) -> Value {
    json!(order.iter().map(|&i| v[i]).collect::<Vec<_>>())
}

/// Reads sample `k`'s list `key` (in the file's joint order) into model order through `perm`
/// (`perm[i]` = the model coordinate of the file's entry `i`).
fn vec_of(sample: &Value, key: &str, perm: &[usize], k: usize) -> Result<Option<Vec<f64>>> {
    let Some(v) = sample.get(key) else {
        return Ok(None);
    };
    let list = v
        .as_array()
        .with_context(|| format!("sample {k}: `{key}` is not a list"))?;
    if list.len() != perm.len() {
        bail!(
            "sample {k}: `{key}` has {} entries, the robot has {} joints",
            list.len(),
            perm.len()
        );
    }
    let mut out = vec![0.0; perm.len()];
    for (i, x) in list.iter().enumerate() {
        let x = x
            .as_f64()
            .filter(|x| x.is_finite())
            .with_context(|| format!("sample {k}: `{key}`[{i}] is not a finite number"))?;
        out[perm[i]] = x;
    }
    Ok(Some(out))
}

fn gravity_of(states: &Value, flag: Option<&str>) -> Result<Vector3<f64>> {
    let v: Vec<f64> = match (states.get("gravity"), flag) {
        (Some(g), _) => g
            .as_array()
            .context("`gravity` in the states file is not a list")?
            .iter()
            .map(|x| {
                x.as_f64().filter(|x| x.is_finite()).context(
                    "`gravity` in the states file has an entry that is not a finite number",
                )
            })
            .collect::<Result<_>>()?,
        (None, Some(text)) => text
            .split(',')
            .map(|s| {
                s.trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .with_context(|| format!("`--gravity`: `{s}` is not a finite number"))
            })
            .collect::<Result<_>>()?,
        (None, None) => vec![0.0, 0.0, -9.81],
    };
    if v.len() != 3 {
        bail!(
            "gravity needs exactly 3 numbers gx, gy, gz (got {})",
            v.len()
        );
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

/// The order of the states file's vectors: `perm[i]` is the model coordinate of the file's entry `i`. Without a
/// `joints` list, the model's order.
fn joint_order(states: &Value, model: &Model, file: &Path) -> Result<Vec<usize>> {
    let model_names: Vec<&str> = model.coordinate_joints().map(|j| j.name.as_str()).collect();
    let Some(list) = states.get("joints") else {
        return Ok((0..model_names.len()).collect());
    };
    let list = list
        .as_array()
        .with_context(|| format!("`{}`: `joints` is not a list", file.display()))?;
    let names: Vec<&str> = list
        .iter()
        .enumerate()
        .map(|(i, j)| {
            j.as_str()
                .or_else(|| j.get("name").and_then(Value::as_str))
                .with_context(|| {
                    format!(
                        "`{}`: `joints`[{i}] is neither a name nor an object with a `name`",
                        file.display()
                    )
                })
        })
        .collect::<Result<_>>()?;
    let both = || {
        format!(
            "the states file's order: [{}]; the robot's order: [{}]",
            names.join(", "),
            model_names.join(", ")
        )
    };
    let mut perm = Vec::with_capacity(names.len());
    let mut seen = vec![false; model_names.len()];
    for name in &names {
        let Some(k) = model_names.iter().position(|m| m == name) else {
            let hint = match model.joints.iter().find(|j| j.name == *name) {
                Some(j) if j.mimic.is_some() => format!(
                    " (it mimics `{}` and has no coordinate of its own; `--mimic independent` makes it one)",
                    model.joints[j.mimic.as_ref().map_or(0, |m| m.source)].name
                ),
                _ => String::new(),
            };
            bail!(
                "`{}`: the states file names joint `{name}`, which is not a moving joint of the robot{hint}; {}",
                file.display(),
                both()
            );
        };
        if std::mem::replace(&mut seen[k], true) {
            bail!(
                "`{}`: the states file names joint `{name}` twice; {}",
                file.display(),
                both()
            );
        }
        perm.push(k);
    }
    if let Some(k) = seen.iter().position(|s| !s) {
        bail!(
            "`{}`: the states file does not name the robot's joint `{}`; {}",
            file.display(),
            model_names[k],
            both()
        );
    }
    Ok(perm)
}

/// Refuses a non-finite output, naming the sample and key.
fn finite(values: &[f64], key: &str, k: usize) -> Result<()> {
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        bail!(
            "sample {k}: `{key}`[{i}] = {} is not finite (is the mass matrix singular at this q?)",
            values[i]
        );
    }
    Ok(())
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
    // A coordinate that moves no mass makes M singular: forward dynamics is undefined, `aba` is left out.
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
    let mut data = Data::new(&model);
    let mut out_samples = Vec::with_capacity(samples.len());
    for (k, s) in samples.iter().enumerate() {
        let obj = s
            .as_object()
            .with_context(|| format!("sample {k} is not an object"))?;
        if let Some(bad) = obj.keys().find(|key| !SAMPLE_KEYS.contains(&key.as_str())) {
            bail!(
                "sample {k}: unknown key `{bad}` (a sample has {})",
                SAMPLE_KEYS.join(", ")
            );
        }
        let q = vec_of(s, "q", &perm, k)?.with_context(|| format!("sample {k} has no `q`"))?;
        let v = vec_of(s, "v", &perm, k)?;
        let a = vec_of(s, "a", &perm, k)?;
        let tau = vec_of(s, "tau", &perm, k)?;
        let mut o = Map::new();
        let mut put = |key: &str, values: &[f64], value: Value| -> Result<()> {
            finite(values, key, k)?;
            o.insert(key.into(), value);
            Ok(())
        };
        put("q", &q, vec_in(&q, &perm))?;
        let m = crba(&model, &mut data, &q)?;
        put("M", m, rows_in(m, n, &perm, &perm))?;
        let gv = gravity(&model, &mut data, &q)?;
        put("G", gv, vec_in(gv, &perm))?;
        if let Some(v) = &v {
            put("v", v, vec_in(v, &perm))?;
            let x = nonlinear_effects(&model, &mut data, &q, v)?;
            put("nle", x, vec_in(x, &perm))?;
            let x = coriolis_matrix(&model, &mut data, &q, v)?;
            put("C", x, rows_in(x, n, &perm, &perm))?;
            let x = mass_matrix_dot(&model, &mut data, &q, v)?;
            put("Mdot", x, rows_in(x, n, &perm, &perm))?;
            if let Some(a) = &a {
                put("a", a, vec_in(a, &perm))?;
                let x = rnea(&model, &mut data, &q, v, a)?;
                put("rnea", x, vec_in(x, &perm))?;
            }
            if let Some(tau) = &tau {
                put("tau", tau, vec_in(tau, &perm))?;
                if singular.is_empty() {
                    let x = aba(&model, &mut data, &q, v, tau)
                        .with_context(|| format!("sample {k}: `aba`"))?;
                    put("aba", x, vec_in(x, &perm))?;
                }
            }
        }
        forward_kinematics(&model, &mut data, &q)?;
        let pose = frame_pose(&model, &data, &tip).context("tip frame")?;
        put("ee_pos", pose.pos.as_slice(), json!(pose.pos.as_slice()))?;
        let rot: Vec<f64> = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| pose.rot[(r, c)])
            .collect();
        put("ee_rot", &rot, rows_in(&rot, 3, &[0, 1, 2], &[0, 1, 2]))?;
        let jac = frame_jacobian(&model, &mut data, &tip)?;
        put("J_ee", jac, rows_in(jac, n, &[0, 1, 2, 3, 4, 5], &perm))?;
        out_samples.push(Value::Object(o));
    }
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
    let model = load_quiet(&args.robot, Vector3::new(0.0, 0.0, -9.81))?;
    let tip = default_tip(&model);
    let coordinate_of = |b: usize| model.topology().free_bodies.iter().position(|&f| f == b);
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
    if args.json {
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
                    "coordinate": coordinate_of(b),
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
        let doc = json!({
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
        });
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
            coordinate_of(i).map_or("-".to_string(), |c| format!("{}", c + 1)),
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
    print!("{}", t.render());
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

/// `armctl bench dynamics`.
pub fn bench(args: BenchDynamicsArgs) -> Result<ExitCode> {
    if args.states == 0 || args.batches == 0 {
        bail!("`--states` and `--batches` must be at least 1");
    }
    const MAX_CALLS: usize = 100_000_000;
    if args.states.saturating_mul(args.batches) > MAX_CALLS {
        bail!("`--states` x `--batches` is above {MAX_CALLS} calls per algorithm");
    }
    let model = load(&args.robot, Vector3::new(0.0, 0.0, -9.81))?;
    let n = model.nv();
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(12345);
    let mut draw = |scale: f64| -> Vec<f64> { (0..n).map(|_| rng.symmetric(scale)).collect() };
    let states: Vec<[Vec<f64>; 4]> = (0..args.states)
        .map(|_| [draw(std::f64::consts::PI), draw(2.0), draw(2.0), draw(10.0)])
        .collect();
    let tip = default_tip(&model);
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
                &json!({"robot": model.name, "nv": n, "nbodies": model.nbodies(), "ns_per_call": results, "cpu": cpu})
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
