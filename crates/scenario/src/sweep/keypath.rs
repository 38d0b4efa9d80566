//! Key paths into a scenario file (`section.key`, `[i]` for a list entry) and the merge of partial scenarios.

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Seg {
    Key(String),
    Index(usize),
}

/// A parsed key path (`effects.sensors.q_noise_std`, `initial.q[1]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct KeyPath {
    text: String,
    segs: Vec<Seg>,
}

/// The largest list index a key path may name (`initial.q[4096]`): setting an entry extends the list up to it.
pub const MAX_INDEX: usize = 4096;

/// Gain-scale keys, applied after the scenario is parsed.
const SCALE_KEYS: [&str; 3] = ["kp_scale", "kd_scale", "gain_scale"];

impl KeyPath {
    /// Parses `a.b[2].c` (spaces around names and indices are ignored; [`KeyPath::as_str`] gives the canonical
    /// form `a.b[2].c`).
    ///
    /// # Errors
    /// A message when a segment is empty, an index is not a number or exceeds `MAX_INDEX`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut segs = Vec::new();
        for part in text.split('.') {
            let (name, mut rest) = match part.find('[') {
                Some(i) => (part[..i].trim(), part[i..].trim()),
                None => (part.trim(), ""),
            };
            if name.is_empty() {
                return Err(format!("`{text}` has an empty key segment"));
            }
            segs.push(Seg::Key(name.to_string()));
            while !rest.is_empty() {
                let close = rest
                    .find(']')
                    .filter(|_| rest.starts_with('['))
                    .ok_or_else(|| format!("`{text}`: expected `[index]` after `{name}`"))?;
                let idx: usize = rest[1..close]
                    .trim()
                    .parse()
                    .map_err(|_| format!("`{text}`: `{}` is not an index", &rest[1..close]))?;
                if idx > MAX_INDEX {
                    return Err(format!(
                        "`{text}`: index {idx} is beyond the largest list entry a key may name ({MAX_INDEX})"
                    ));
                }
                segs.push(Seg::Index(idx));
                rest = rest[close + 1..].trim_start();
            }
        }
        let mut canonical = String::new();
        for seg in &segs {
            match seg {
                Seg::Key(k) => {
                    if !canonical.is_empty() {
                        canonical.push('.');
                    }
                    canonical.push_str(k);
                }
                Seg::Index(i) => canonical.push_str(&format!("[{i}]")),
            }
        }
        Ok(Self {
            text: canonical,
            segs,
        })
    }

    /// The canonical path (`initial.q[0]`, whatever spacing it was written with).
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Whether setting one of the two paths changes what the other names: equal paths, or one inside the other
    /// (`initial.q` and `initial.q[0]`).
    pub fn overlaps(&self, other: &KeyPath) -> bool {
        let n = self.segs.len().min(other.segs.len());
        self.segs[..n] == other.segs[..n]
    }

    pub(crate) fn scale_key(&self) -> Option<&'static str> {
        match self.segs.as_slice() {
            [Seg::Key(c), Seg::Key(k)] if c == "controller" => {
                SCALE_KEYS.iter().copied().find(|s| *s == k.as_str())
            }
            _ => None,
        }
    }

    /// Sets the value at this path in `root`, creating tables and extending lists (with zeros) as needed.
    ///
    /// # Errors
    /// The path does not start with a key, or a step of it meets a value that is not a table or a list (the
    /// message names the path).
    pub fn set(&self, root: &mut toml::Table, value: toml::Value) -> Result<(), String> {
        let (first, rest) = match self.segs.split_first() {
            Some((Seg::Key(k), rest)) => (k, rest),
            _ => return Err(format!("`{}` must start with a key", self.text)),
        };
        if rest.is_empty() {
            root.insert(first.clone(), value);
            return Ok(());
        }
        let slot = root
            .entry(first.clone())
            .or_insert_with(|| empty_for(&rest[0]));
        set_in(slot, rest, value, &self.text, first)
    }
}

fn empty_for(next: &Seg) -> toml::Value {
    match next {
        Seg::Key(_) => toml::Value::Table(toml::Table::new()),
        Seg::Index(_) => toml::Value::Array(Vec::new()),
    }
}

fn set_in(
    slot: &mut toml::Value,
    segs: &[Seg],
    value: toml::Value,
    text: &str,
    parent: &str,
) -> Result<(), String> {
    let (seg, rest) = segs.split_first().expect("set_in gets a non-empty path");
    let child: &mut toml::Value = match (seg, slot) {
        (Seg::Key(k), toml::Value::Table(t)) => {
            if rest.is_empty() {
                t.insert(k.clone(), value);
                return Ok(());
            }
            t.entry(k.clone()).or_insert_with(|| empty_for(&rest[0]))
        }
        (Seg::Index(i), toml::Value::Array(a)) => {
            while a.len() <= *i {
                a.push(toml::Value::Float(0.0));
            }
            if rest.is_empty() {
                a[*i] = value;
                return Ok(());
            }
            if !(a[*i].is_table() || a[*i].is_array()) {
                a[*i] = empty_for(&rest[0]);
            }
            &mut a[*i]
        }
        (Seg::Key(k), other) => {
            return Err(format!(
                "`{text}`: `{parent}` is a {}, not a table, so it has no key `{k}`",
                other.type_str()
            ))
        }
        (Seg::Index(i), other) => {
            return Err(format!(
                "`{text}`: `{parent}` is a {}, not a list, so it has no entry [{i}]",
                other.type_str()
            ))
        }
    };
    let name = match seg {
        Seg::Key(k) => k.clone(),
        Seg::Index(i) => format!("{parent}[{i}]"),
    };
    set_in(child, rest, value, text, &name)
}

/// Merges `patch` into `base`: tables merge key by key (a key may be a whole path, `"a.b[1]"`), anything else
/// replaces.
pub(crate) fn merge(base: &mut toml::Table, patch: &toml::Table) -> Result<(), String> {
    for (k, v) in patch {
        let is_path = k.contains('.') || k.contains('[');
        match (v, base.get_mut(k)) {
            (toml::Value::Table(p), Some(toml::Value::Table(b))) if !is_path => merge(b, p)?,
            _ => KeyPath::parse(k)?.set(base, v.clone())?,
        }
    }
    Ok(())
}

/// The scenario of the TOML table `base` with each `(key path, value)` of `pairs` set in turn: a path creates the
/// tables and list entries it names; the gain-scale keys `controller.kp_scale`, `kd_scale` and `gain_scale` multiply
/// the parsed gains instead. `source` names `base` in errors. The result's `base_dir` is unset.
///
/// # Errors
/// [`crate::ScenarioError::Invalid`] naming the key path whose value cannot be set; [`crate::ScenarioError::Parse`] naming the
/// edited keys when the edited table is not a valid scenario.
pub fn edit(
    base: &toml::Table,
    pairs: &[(KeyPath, toml::Value)],
    source: &str,
) -> Result<crate::Scenario, crate::ScenarioError> {
    use crate::{Scenario, ScenarioError};
    let mut table = base.clone();
    let mut scales = [1.0f64; 2];
    for (key, value) in pairs {
        if let Some(s) = key.scale_key() {
            let x = value
                .as_float()
                .or_else(|| value.as_integer().map(|i| i as f64))
                .filter(|x| x.is_finite())
                .ok_or_else(|| ScenarioError::Invalid {
                    key: key.as_str().to_string(),
                    reason: format!("`{value}` is not a finite number"),
                })?;
            match s {
                "kp_scale" => scales[0] *= x,
                "kd_scale" => scales[1] *= x,
                _ => {
                    scales[0] *= x;
                    scales[1] *= x;
                }
            }
            continue;
        }
        key.set(&mut table, value.clone())
            .map_err(|reason| ScenarioError::Invalid {
                key: key.as_str().to_string(),
                reason,
            })?;
    }
    let mut sc: Scenario = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| {
            let keys: Vec<&str> = pairs.iter().map(|(k, _)| k.as_str()).collect();
            ScenarioError::Parse(if keys.is_empty() {
                format!("{source}: {}", e.message())
            } else {
                format!("with {}: {}", keys.join(", "), e.message())
            })
        })?;
    crate::schema::check_name(&sc.name)
        .map_err(|e| ScenarioError::Parse(format!("{source}: `name`: {e}")))?;
    sc.controller.kp.scale(scales[0]);
    sc.controller.kd.scale(scales[1]);
    Ok(sc)
}
