//! The states files of `armctl dynamics` (JSON: `joints`, `gravity`, `ee_frame`, `samples` of `q`, `v`, `a`, `tau`):
//! reading them strictly (every key known, every number finite, joints mapped by name) and evaluating every sample.
//! A library module so that the fuzz target `states_json` reaches the same code as the command.

use anyhow::{bail, Context, Result};
use armctl_dynamics::algorithms::aba::aba;
use armctl_dynamics::algorithms::coriolis::{coriolis_matrix, mass_matrix_dot};
use armctl_dynamics::algorithms::crba::crba;
use armctl_dynamics::algorithms::jacobian::frame_jacobian;
use armctl_dynamics::algorithms::kinematics::{forward_kinematics, frame_pose};
use armctl_dynamics::algorithms::rnea::{gravity, nonlinear_effects, rnea};
use armctl_dynamics::model::{Data, Model};
use nalgebra::Vector3;
use serde_json::{json, Map, Value};
use std::path::Path;

/// The keys a sample of a states file may carry: the inputs and the outputs `armctl dynamics` writes (so that a
/// reference file or an earlier output is a valid input).
pub const SAMPLE_KEYS: [&str; 15] = [
    "q", "v", "a", "tau", "M", "G", "nle", "C", "Mdot", "rnea", "aba", "ee_pos", "ee_rot", "J_ee",
    "note",
];

/// Row-major `r x c` matrix `flat` as a list of rows, rows and columns taken in the order `ri`, `ci`.
pub fn rows_in(flat: &[f64], c: usize, ri: &[usize], ci: &[usize]) -> Value {
    json!(ri
        .iter()
        .map(|&i| ci.iter().map(|&j| flat[i * c + j]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

/// The vector `v` as a list, entries taken in the order `order`.
pub fn vec_in(v: &[f64], order: &[usize]) -> Value {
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

/// Gravity: the states file's `gravity` list, else the `--gravity gx,gy,gz` flag, else `[0, 0, -9.81]`.
///
/// # Errors
/// An entry that is not a finite number, or not exactly 3 entries.
pub fn gravity_of(states: &Value, flag: Option<&str>) -> Result<Vector3<f64>> {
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
        (None, None) => armctl_dynamics::GRAVITY_Z_UP.as_slice().to_vec(),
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
pub fn joint_order(states: &Value, model: &Model, file: &Path) -> Result<Vec<usize>> {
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

/// Evaluates every sample of `samples` on `model` (vectors in the file's joint order `perm`, see [`joint_order`]):
/// `M`, `G`, and with `v` also `nle`, `C`, `Mdot`, with `a` `rnea`, with `tau` `aba` (when `with_aba`), and the pose
/// and Jacobian of the frame `tip`. Outputs are in the file's order.
///
/// # Errors
/// A sample that is not an object, has an unknown key, a vector of the wrong length or a non-finite entry, or whose
/// outputs are not finite, named by its index and key.
pub fn evaluate_samples(
    samples: &[Value],
    model: &Model,
    perm: &[usize],
    tip: &str,
    with_aba: bool,
) -> Result<Vec<Value>> {
    let n = model.nv();
    let mut data = Data::new(model);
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
        let q = vec_of(s, "q", perm, k)?.with_context(|| format!("sample {k} has no `q`"))?;
        let v = vec_of(s, "v", perm, k)?;
        let a = vec_of(s, "a", perm, k)?;
        let tau = vec_of(s, "tau", perm, k)?;
        let mut o = Map::new();
        let mut put = |key: &str, values: &[f64], value: Value| -> Result<()> {
            finite(values, key, k)?;
            o.insert(key.into(), value);
            Ok(())
        };
        put("q", &q, vec_in(&q, perm))?;
        let m = crba(model, &mut data, &q)?;
        put("M", m, rows_in(m, n, perm, perm))?;
        let gv = gravity(model, &mut data, &q)?;
        put("G", gv, vec_in(gv, perm))?;
        if let Some(v) = &v {
            put("v", v, vec_in(v, perm))?;
            let x = nonlinear_effects(model, &mut data, &q, v)?;
            put("nle", x, vec_in(x, perm))?;
            let x = coriolis_matrix(model, &mut data, &q, v)?;
            put("C", x, rows_in(x, n, perm, perm))?;
            let x = mass_matrix_dot(model, &mut data, &q, v)?;
            put("Mdot", x, rows_in(x, n, perm, perm))?;
            if let Some(a) = &a {
                put("a", a, vec_in(a, perm))?;
                let x = rnea(model, &mut data, &q, v, a)?;
                put("rnea", x, vec_in(x, perm))?;
            }
            if let Some(tau) = &tau {
                put("tau", tau, vec_in(tau, perm))?;
                if with_aba {
                    let x = aba(model, &mut data, &q, v, tau)
                        .with_context(|| format!("sample {k}: `aba`"))?;
                    put("aba", x, vec_in(x, perm))?;
                }
            }
        }
        forward_kinematics(model, &mut data, &q)?;
        let pose = frame_pose(model, &data, tip).context("tip frame")?;
        put("ee_pos", pose.pos.as_slice(), json!(pose.pos.as_slice()))?;
        let rot: Vec<f64> = (0..3)
            .flat_map(|r| (0..3).map(move |c| (r, c)))
            .map(|(r, c)| pose.rot[(r, c)])
            .collect();
        put("ee_rot", &rot, rows_in(&rot, 3, &[0, 1, 2], &[0, 1, 2]))?;
        let jac = frame_jacobian(model, &mut data, tip)?;
        put("J_ee", jac, rows_in(jac, n, &[0, 1, 2, 3, 4, 5], perm))?;
        out_samples.push(Value::Object(o));
    }
    Ok(out_samples)
}
