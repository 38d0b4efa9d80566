//! Resolves a scenario argument and the command-line overrides into a [`Scenario`], in one place.

use crate::args::Overrides;
use anyhow::{bail, Context, Result};
use armctl_scenario::{GainSpec, Scenario};

/// Loads the scenario named by `arg` (a file, or a built-in name; `None` = the thesis scenario).
pub fn load(arg: Option<&str>) -> Result<Scenario> {
    Ok(Scenario::load(arg.unwrap_or("thesis"))?)
}

fn parse_list(flag: &str, text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>().with_context(|| {
                format!("`{flag}`: `{s}` is not a number (expected a comma-separated list)")
            })
        })
        .collect()
}

fn parse_gain(flag: &str, text: &str) -> Result<GainSpec> {
    if text.contains(';') {
        Ok(GainSpec::Full(
            text.split(';')
                .map(|row| parse_list(flag, row))
                .collect::<Result<_>>()?,
        ))
    } else {
        Ok(GainSpec::Diagonal(parse_list(flag, text)?))
    }
}

/// The scenario keys set by flags in this process, with the flag that set each: errors found later (when the scenario
/// is built) name the key, and [`name_flags`] turns that into the flag the user typed.
static FLAG_KEYS: std::sync::Mutex<Vec<(&str, &str)>> = std::sync::Mutex::new(Vec::new());

fn set_by(flag: &'static str, key: &'static str) {
    if let Ok(mut keys) = FLAG_KEYS.lock() {
        if !keys.contains(&(flag, key)) {
            keys.push((flag, key));
        }
    }
}

/// `text` (an error message) with every scenario key that a flag of this process set, written `` `key` ``, replaced
/// by `` `--flag` (scenario key `key`) ``.
pub fn name_flags(text: &str) -> String {
    let mut text = text.to_string();
    if let Ok(keys) = FLAG_KEYS.lock() {
        for (flag, key) in keys.iter() {
            let quoted = format!("`{key}`");
            if text.contains(&quoted) && !text.contains(&format!("`{flag}`")) {
                text = text.replace(&quoted, &format!("`{flag}` (scenario key `{key}`)"));
            }
        }
    }
    text
}

/// Applies the overrides to `sc` (destructured, so that no flag can be silently ignored).
pub fn apply(sc: &mut Scenario, o: &Overrides) -> Result<()> {
    let Overrides {
        controller,
        kp,
        kd,
        q0,
        v0,
        t_end,
        integrator,
        rtol,
        atol,
        dt,
        record_dt,
        control_rate,
        exact_reference,
        stick_velocity,
        budget_scale,
        mimic,
        strict_inertia,
    } = o;
    if let Some(m) = mimic {
        sc.robot.mimic = Some(m.clone());
        set_by("--mimic", "robot.mimic");
    }
    if *strict_inertia {
        sc.robot.strict_inertia = Some(true);
        set_by("--strict-inertia", "robot.strict_inertia");
    }
    if let Some(c) = controller {
        sc.controller.law = c
            .parse()
            .map_err(|e: String| anyhow::anyhow!("`--controller`: {e}"))?;
        set_by("--controller", "controller.type");
    }
    if let Some(k) = kp {
        sc.controller.kp = parse_gain("--kp", k)?;
        set_by("--kp", "controller.kp");
    }
    if let Some(k) = kd {
        sc.controller.kd = parse_gain("--kd", k)?;
        set_by("--kd", "controller.kd");
    }
    if let Some(q) = q0 {
        sc.initial.q = Some(parse_list("--q0", q)?);
        set_by("--q0", "initial.q");
        sc.initial.on_reference = false;
    }
    if let Some(v) = v0 {
        sc.initial.v = Some(parse_list("--v0", v)?);
        set_by("--v0", "initial.v");
        sc.initial.on_reference = false;
    }
    let s = &mut sc.simulation;
    if let Some(x) = t_end {
        s.t_end = *x;
        set_by("--t-end", "simulation.t_end");
    }
    if let Some(x) = integrator {
        s.integrator = x.clone();
        set_by("--integrator", "simulation.integrator");
    }
    if let Some(x) = rtol {
        s.rtol = *x;
        set_by("--rtol", "simulation.rtol");
    }
    if let Some(x) = atol {
        s.atol = *x;
        set_by("--atol", "simulation.atol");
    }
    if let Some(x) = dt {
        s.dt = *x;
        set_by("--dt", "simulation.dt");
    }
    if let Some(x) = record_dt {
        s.record_dt = *x;
        set_by("--record-dt", "simulation.record_dt");
    }
    if let Some(x) = control_rate {
        s.control_rate_hz = Some(*x);
        set_by("--control-rate", "simulation.control_rate_hz");
    }
    if *exact_reference {
        s.reference_table = false;
    }
    if let Some(x) = stick_velocity {
        s.stick_velocity = *x;
        set_by("--stick-velocity", "simulation.stick_velocity");
    }
    if let Some(x) = budget_scale {
        s.budget_scale = *x;
        set_by("--budget-scale", "simulation.budget_scale");
    }
    // A flag for the other integrator would do nothing: refuse it.
    match s.integrator.as_str() {
        name @ ("auto" | "dopri5" | "bdf" | "radau") if dt.is_some() => bail!(
            "`--dt` sets the step of `--integrator rk4`; this run uses {name} (adaptive: set --rtol/--atol, or pass \
             --integrator rk4)"
        ),
        "rk4" if rtol.is_some() || atol.is_some() => bail!(
            "`--{}` sets the tolerance of `--integrator auto`, `dopri5`, `bdf` or `radau`; this run uses rk4 (fixed step: set --dt, or pass \
             --integrator dopri5)",
            if rtol.is_some() { "rtol" } else { "atol" }
        ),
        _ => {}
    }
    Ok(())
}

/// Loads, applies the overrides, and returns the scenario.
pub fn resolve(arg: Option<&str>, o: &Overrides) -> Result<Scenario> {
    let mut sc = load(arg)?;
    apply(&mut sc, o)?;
    Ok(sc)
}

/// Refuses the overrides named in `flags` (without their `--`) when they are set, saying `why` they do nothing for
/// this command.
pub fn refuse(o: &Overrides, flags: &[&str], why: &str) -> Result<()> {
    let set = |flag: &str| match flag {
        "controller" => o.controller.is_some(),
        "kp" => o.kp.is_some(),
        "kd" => o.kd.is_some(),
        "q0" => o.q0.is_some(),
        "v0" => o.v0.is_some(),
        "t-end" => o.t_end.is_some(),
        "integrator" => o.integrator.is_some(),
        "rtol" => o.rtol.is_some(),
        "atol" => o.atol.is_some(),
        "dt" => o.dt.is_some(),
        "record-dt" => o.record_dt.is_some(),
        "control-rate" => o.control_rate.is_some(),
        "exact-reference" => o.exact_reference,
        "stick-velocity" => o.stick_velocity.is_some(),
        "budget-scale" => o.budget_scale.is_some(),
        other => unreachable!("no override `--{other}`"),
    };
    if let Some(flag) = flags.iter().find(|f| set(f)) {
        bail!("`--{flag}` does nothing here: {why}");
    }
    Ok(())
}
