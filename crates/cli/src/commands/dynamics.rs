//! `armctl dynamics`, `armctl inspect` and `armctl bench dynamics`: the general engine on a URDF file.

use crate::args::{BenchDynamicsArgs, DynamicsArgs, InspectArgs};
use crate::table::{num, Table};
use anyhow::{bail, Context, Result};
use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::{urdf, Data, JointType, Model};
use armctl_report::files::write_atomic;
use nalgebra::Vector3;
use serde_json::{json, Map, Value};
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

fn load(path: &Path, g: Vector3<f64>) -> Result<Model> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read `{}`", path.display()))?;
    urdf::parse(&text, g).with_context(|| format!("`{}`", path.display()))
}

fn rows(flat: &[f64], r: usize, c: usize) -> Value {
    json!((0..r)
        .map(|i| flat[i * c..(i + 1) * c].to_vec())
        .collect::<Vec<_>>())
}

fn vec_of(sample: &Value, key: &str, n: usize, k: usize) -> Result<Option<Vec<f64>>> {
    let Some(v) = sample.get(key) else {
        return Ok(None);
    };
    let list: Vec<f64> = v
        .as_array()
        .with_context(|| format!("sample {k}: `{key}` is not a list"))?
        .iter()
        .map(|x| {
            x.as_f64()
                .with_context(|| format!("sample {k}: `{key}` has a non-number"))
        })
        .collect::<Result<_>>()?;
    if list.len() != n {
        bail!(
            "sample {k}: `{key}` has {} entries, the robot has {n} joints",
            list.len()
        );
    }
    Ok(Some(list))
}

/// `armctl dynamics`.
pub fn dynamics(args: DynamicsArgs) -> Result<ExitCode> {
    let states: Value = serde_json::from_str(
        &std::fs::read_to_string(&args.states)
            .with_context(|| format!("cannot read `{}`", args.states.display()))?,
    )
    .with_context(|| format!("`{}` is not JSON", args.states.display()))?;
    let g = match (states.get("gravity"), &args.gravity) {
        (Some(g), _) => {
            let v: Vec<f64> = g
                .as_array()
                .context("`gravity` in the states file is not a list")?
                .iter()
                .filter_map(Value::as_f64)
                .collect();
            if v.len() != 3 {
                bail!("`gravity` in the states file needs 3 numbers");
            }
            Vector3::new(v[0], v[1], v[2])
        }
        (None, Some(text)) => {
            let v: Vec<f64> = text
                .split(',')
                .map(|s| {
                    s.trim()
                        .parse::<f64>()
                        .with_context(|| format!("`--gravity`: `{s}`"))
                })
                .collect::<Result<_>>()?;
            if v.len() != 3 {
                bail!("`--gravity` needs gx,gy,gz");
            }
            Vector3::new(v[0], v[1], v[2])
        }
        (None, None) => Vector3::new(0.0, 0.0, -9.81),
    };
    let model = load(&args.urdf, g)?;
    let n = model.nv();
    let tip = args
        .tip
        .clone()
        .or_else(|| {
            states
                .get("ee_frame")
                .and_then(Value::as_str)
                .map(str::to_string)
        })
        .or_else(|| model.frames.last().map(|f| f.name.clone()))
        .unwrap_or_default();
    if model.frame(&tip).is_none() {
        bail!("no frame `{tip}` in `{}`", args.urdf.display());
    }
    let samples = states
        .get("samples")
        .and_then(Value::as_array)
        .with_context(|| format!("`{}` has no `samples` list", args.states.display()))?;
    let mut data = Data::new(&model);
    let mut out_samples = Vec::with_capacity(samples.len());
    for (k, s) in samples.iter().enumerate() {
        let q = vec_of(s, "q", n, k)?.with_context(|| format!("sample {k} has no `q`"))?;
        let v = vec_of(s, "v", n, k)?;
        let a = vec_of(s, "a", n, k)?;
        let tau = vec_of(s, "tau", n, k)?;
        let mut o = Map::new();
        o.insert("q".into(), json!(q));
        o.insert("M".into(), rows(crba(&model, &mut data, &q)?, n, n));
        o.insert("G".into(), json!(gravity(&model, &mut data, &q)?));
        if let Some(v) = &v {
            o.insert("v".into(), json!(v));
            o.insert(
                "nle".into(),
                json!(nonlinear_effects(&model, &mut data, &q, v)?),
            );
            o.insert(
                "C".into(),
                rows(coriolis_matrix(&model, &mut data, &q, v)?, n, n),
            );
            o.insert(
                "Mdot".into(),
                rows(mass_matrix_dot(&model, &mut data, &q, v)?, n, n),
            );
            if let Some(a) = &a {
                o.insert("a".into(), json!(a));
                o.insert("rnea".into(), json!(rnea(&model, &mut data, &q, v, a)?));
            }
            if let Some(tau) = &tau {
                o.insert("tau".into(), json!(tau));
                o.insert("aba".into(), json!(aba(&model, &mut data, &q, v, tau)?));
            }
        }
        forward_kinematics(&model, &mut data, &q)?;
        let pose = frame_pose(&model, &data, &tip).context("tip frame")?;
        o.insert("ee_pos".into(), json!(pose.pos.as_slice()));
        let rot: Vec<f64> = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| pose.rot[(r, c)])
            .collect();
        o.insert("ee_rot".into(), rows(&rot, 3, 3));
        o.insert(
            "J_ee".into(),
            rows(frame_jacobian(&model, &mut data, &tip)?, 6, n),
        );
        out_samples.push(Value::Object(o));
    }
    let joints: Vec<Value> = model
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            json!({
                "name": j.name,
                "type": match (j.kind, j.continuous) {
                    (JointType::Revolute, false) => "revolute",
                    (JointType::Revolute, true) => "continuous",
                    (JointType::Prismatic, _) => "prismatic",
                },
                "axis": j.axis.as_slice(),
                "idx_q": i,
                "idx_v": i,
                "lower": j.limits.map(|l| l.0),
                "upper": j.limits.map(|l| l.1),
            })
        })
        .collect();
    let doc = json!({
        "schema": "ref-dynamics/1",
        "robot": model.name,
        "urdf": args.urdf.display().to_string(),
        "generator": {"script": format!("armctl {}", env!("CARGO_PKG_VERSION"))},
        "gravity": g.as_slice(),
        "nq": n,
        "nv": n,
        "joints": joints,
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
    let model = load(&args.urdf, Vector3::new(0.0, 0.0, -9.81))?;
    println!(
        "robot {} ({}): {} moving joints, moving mass {} kg\n",
        model.name,
        args.urdf.display(),
        model.nv(),
        num(model.mass())
    );
    let mut t = Table::new(&[
        "#",
        "joint",
        "type",
        "axis",
        "parent",
        "limits (rad or m)",
        "effort",
        "velocity",
        "damping",
        "friction",
        "body mass (kg)",
    ]);
    let mut warnings = Vec::new();
    for (i, j) in model.joints.iter().enumerate() {
        let ty = match (j.kind, j.continuous) {
            (JointType::Revolute, false) => "revolute",
            (JointType::Revolute, true) => "continuous",
            (JointType::Prismatic, _) => "prismatic",
        };
        let opt = |x: Option<f64>| x.map_or("-".to_string(), num);
        t.row(vec![
            format!("{}", i + 1),
            j.name.clone(),
            ty.into(),
            format!(
                "({}, {}, {})",
                num(j.axis[0]),
                num(j.axis[1]),
                num(j.axis[2])
            ),
            j.parent
                .map_or("base".to_string(), |p| model.joints[p].name.clone()),
            j.limits.map_or("-".to_string(), |(a, b)| {
                format!("[{}, {}]", num(a), num(b))
            }),
            opt(j.effort),
            opt(j.velocity),
            num(j.damping),
            num(j.friction),
            num(model.inertias[i].m),
        ]);
        if j.limits.is_none() && !j.continuous {
            warnings.push(format!("joint `{}` has no position limits", j.name));
        }
        let inertia = &model.inertias[i];
        if inertia.i.trace() <= 0.0 {
            warnings.push(format!(
                "body of joint `{}` has zero rotational inertia",
                j.name
            ));
        }
        let is_leaf = !model.joints.iter().any(|c| c.parent == Some(i));
        if is_leaf && inertia.m == 0.0 {
            warnings.push(format!("leaf body of joint `{}` is massless", j.name));
        }
    }
    print!("{}", t.render());
    println!("\ntree (fixed links merged into their moving parent):");
    fn depth(model: &Model, i: usize) -> usize {
        model.joints[i].parent.map_or(0, |p| 1 + depth(model, p))
    }
    for (i, j) in model.joints.iter().enumerate() {
        let links: Vec<&str> = model
            .frames
            .iter()
            .filter(|f| f.body == Some(i))
            .map(|f| f.name.as_str())
            .collect();
        println!(
            "{}{} -> [{}]",
            "  ".repeat(depth(&model, i) + 1),
            j.name,
            links.join(", ")
        );
    }
    if warnings.is_empty() {
        println!("\nno warnings");
    } else {
        println!("\nwarnings:");
        for w in warnings {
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
    let model = load(&args.urdf, Vector3::new(0.0, 0.0, -9.81))?;
    let n = model.nv();
    let mut rng = armctl_dynamics::sampling::SplitMix64::new(12345);
    let mut draw = |scale: f64| -> Vec<f64> { (0..n).map(|_| rng.symmetric(scale)).collect() };
    let states: Vec<[Vec<f64>; 4]> = (0..args.states)
        .map(|_| [draw(std::f64::consts::PI), draw(2.0), draw(2.0), draw(10.0)])
        .collect();
    let tip = model
        .frames
        .last()
        .map(|f| f.name.clone())
        .unwrap_or_default();
    let mut data = Data::new(&model);
    let mut sink = 0.0;
    let mut results = Map::new();
    type Algo<'a> = Box<dyn FnMut(&mut Data, &[Vec<f64>; 4]) -> f64 + 'a>;
    let algos: Vec<(&str, Algo)> = vec![
        (
            "rnea",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                rnea(&model, d, &s[0], &s[1], &s[2]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "crba",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                crba(&model, d, &s[0]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "aba",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                aba(&model, d, &s[0], &s[1], &s[3]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "gravity",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                gravity(&model, d, &s[0]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "nle",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                nonlinear_effects(&model, d, &s[0], &s[1]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "coriolis",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                coriolis_matrix(&model, d, &s[0], &s[1]).map_or(0.0, |t| t[0])
            }),
        ),
        (
            "jacobian",
            Box::new(|d: &mut Data, s: &[Vec<f64>; 4]| {
                let _ = forward_kinematics(&model, d, &s[0]);
                frame_jacobian(&model, d, &tip).map_or(0.0, |t| t[0])
            }),
        ),
    ];
    for (name, mut f) in algos {
        let mut per_batch = Vec::with_capacity(args.batches);
        for _ in 0..args.batches {
            let start = Instant::now();
            for s in &states {
                sink += f(&mut data, s);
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
                &json!({"robot": model.name, "nv": n, "ns_per_call": results, "cpu": cpu})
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
