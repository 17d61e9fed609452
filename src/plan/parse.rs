//! Reading a sweep file's text: TOML, `--set` overrides, and the line an error names.

use serde::Deserialize;

use super::resolve::resolve;
use super::{PlanError, Sweep, SweepFile};
use crate::layout::Layout;

/// Parses a sweep file. `file` names it in errors; `layout` resolves a layout name or path to
/// the parsed layout (the binary reads files); `overrides` are `key=value` assignments.
pub fn parse_sweep(
    file: &str,
    text: &str,
    overrides: &[String],
    layout: &dyn Fn(&str) -> Result<Layout, String>,
) -> Result<Sweep, PlanError> {
    // Deserialise the file as written first, so that errors carry its line numbers.
    let toml_err = |e: toml::de::Error| PlanError::Toml {
        file: file.into(),
        message: e.to_string().trim_end().into(),
    };
    let mut sweep: SweepFile = toml::from_str(text).map_err(toml_err)?;
    if !overrides.is_empty() {
        let mut table: toml::Table = toml::from_str(text).map_err(toml_err)?;
        for assignment in overrides {
            apply_override(&mut table, assignment).map_err(|message| PlanError::Override {
                file: file.into(),
                assignment: assignment.clone(),
                message,
            })?;
        }
        sweep = SweepFile::deserialize(table.clone()).map_err(|e| {
            // The error is about the whole table; the override to blame is the first one
            // after which the file no longer reads (the file alone read above).
            let mut partial: toml::Table = toml::from_str(text).expect("read above");
            let culprit = overrides
                .iter()
                .find(|assignment| {
                    apply_override(&mut partial, assignment).expect("applied above");
                    SweepFile::deserialize(partial.clone()).is_err()
                })
                .map_or_else(|| overrides.join(" "), Clone::clone);
            PlanError::Override {
                file: file.into(),
                assignment: culprit,
                message: e.to_string().trim_end().into(),
            }
        })?;
    }
    resolve(file, &sweep, layout).map_err(|e| match e {
        PlanError::Value {
            file, key, message, ..
        } => {
            let overridden = overrides
                .iter()
                .any(|o| o.split_once('=').is_some_and(|(k, _)| k.trim() == key));
            let line = if overridden {
                None
            } else {
                line_of(text, &key)
            };
            PlanError::Value {
                file,
                key,
                line,
                from_set: overridden,
                message,
            }
        }
        other => other,
    })
}

/// The line (1-based) where a key is written: `seeds`, `protocol.blocks`, `noise[1]`,
/// `hyper_set[1].alpha`, `hyper_grid`.
fn line_of(text: &str, key: &str) -> Option<usize> {
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let is_key = |l: &str, k: &str| {
        l.strip_prefix(k)
            .is_some_and(|rest| rest.trim_start().starts_with('='))
    };
    // `group[i]` (the i-th `[[group]]`), or `group[i].name` (its key `name`).
    if let Some((group, rest)) = key.split_once('[') {
        let (index, name) = rest.split_once(']')?;
        let header = format!("[[{group}]]");
        let index: usize = index.parse().ok()?;
        let start = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == header)
            .nth(index)
            .map(|(i, _)| i)?;
        let Some(name) = name.strip_prefix('.') else {
            return Some(start + 1);
        };
        return lines[start + 1..]
            .iter()
            .take_while(|l| !l.starts_with('['))
            .position(|l| is_key(l, name))
            .map(|i| start + 2 + i);
    }
    // A table named as a whole: its header.
    if let Some(i) = lines.iter().position(|l| *l == format!("[{key}]")) {
        return Some(i + 1);
    }
    let (table, name) = key
        .split_once('.')
        .map_or((None, key), |(t, n)| (Some(t), n));
    let mut current: Option<&str> = None;
    for (i, l) in lines.iter().enumerate() {
        if l.starts_with('[') {
            current = Some(l.trim_matches(|c| c == '[' || c == ']'));
        } else if current == table && is_key(l, name) {
            return Some(i + 1);
        }
    }
    None
}

/// `a.b=value`: the value is read as TOML (`50`, `0.1`, `[1, 2]`, `"x"`), else as a string.
pub(super) fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (key, raw) = assignment.split_once('=').ok_or("expected key=value")?;
    if key.trim().split('.').any(str::is_empty) {
        return Err(if key.trim().is_empty() {
            "expected key=value, the key is empty".to_string()
        } else {
            format!("the key {key:?} has an empty part")
        });
    }
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("just parsed"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut node = table;
    for part in &parts[..parts.len() - 1] {
        node = node
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("`{part}` is not a table"))?;
    }
    node.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// The DQN hyper-parameters of `key=value` assignments (the keys of a sweep file's `[dqn]`
/// table, e.g. `learning_starts=500`), over the SPEC 7 defaults; for `indoor train --dqn`.
/// The error names the assignment and what is wrong with it.
pub fn dqn_params(assignments: &[String]) -> Result<crate::agents::DqnParams, String> {
    let mut table = toml::Table::new();
    for assignment in assignments {
        apply_override(&mut table, assignment).map_err(|e| format!("{assignment:?}: {e}"))?;
        crate::agents::DqnParams::deserialize(table.clone())
            .map_err(|e| format!("{assignment:?}: {}", e.to_string().trim_end()))?;
    }
    let params = crate::agents::DqnParams::deserialize(table).expect("checked one by one");
    match params.check() {
        Err(e) => Err(format!("{} must be {}", e.name, e.expected)),
        Ok(()) => Ok(params),
    }
}
