//! Reading a preset: TOML text, `--set` overrides, and serde's errors turned into named fields.

use super::{FieldError, Preset, PresetError};
use std::path::Path;

/// Parse TOML text into a table, reporting syntax errors with line and column.
fn parse_table(text: &str, origin: &str) -> Result<toml::Table, PresetError> {
    text.parse::<toml::Table>()
        .map_err(|e| PresetError::Syntax {
            path: origin.to_string(),
            message: describe_toml_error(text, &e),
        })
}

fn describe_toml_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_string();
    match e.span() {
        Some(span) => {
            let (line, col) = line_col(text, span.start);
            format!("TOML error at line {line}, column {col}: {msg}")
        }
        None => format!("TOML error: {msg}"),
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |s| s.chars().count()) + 1;
    (line, col)
}

/// Set a dotted key in a TOML table, creating sections as needed.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), FieldError> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(FieldError {
            field: "--set".into(),
            message: format!("'{key}' is not a dotted field name (section.field)"),
        });
    }
    let mut cur = table;
    for (depth, part) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => {
                return Err(FieldError {
                    field: parts[..=depth].join("."),
                    message: "is a value, not a section".into(),
                })
            }
        };
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// Parse the value side of `--set key=value`: TOML syntax, with a bare word taken as a string.
fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match doc.parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

impl Preset {
    /// Load a preset file, apply `--set key=value` overrides, validate.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Preset, PresetError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| PresetError::Io {
            path: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin, overrides)
    }

    /// Parse preset text (`origin` names it in errors), apply overrides, validate.
    pub fn from_toml_str(
        text: &str,
        origin: &str,
        overrides: &[String],
    ) -> Result<Preset, PresetError> {
        let mut table = parse_table(text, origin)?;
        let mut errors = Vec::new();
        for item in overrides {
            match item.split_once('=') {
                Some((k, v)) => {
                    if let Err(e) = set_dotted(&mut table, k.trim(), parse_value(v.trim())) {
                        errors.push(e);
                    }
                }
                None => errors.push(FieldError {
                    field: "--set".into(),
                    message: format!("'{item}' must look like key=value"),
                }),
            }
        }
        if !errors.is_empty() {
            return Err(PresetError::Invalid {
                path: origin.to_string(),
                errors,
            });
        }
        // Deserialize from text so errors carry a span, which names the offending key.
        let canonical = toml::to_string(&table).map_err(|e| PresetError::Syntax {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        let preset: Preset = toml::from_str(&canonical)
            .map_err(|e| deserialize_error(&table, &canonical, origin, e))?;
        preset.validated(origin)
    }

    /// Apply one override to an already loaded preset (TUI editor), validating the result.
    pub fn with_override(&self, key: &str, value: &str) -> Result<Preset, PresetError> {
        let text = toml::to_string(self).map_err(|e| PresetError::Syntax {
            path: "preset".into(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, "--set", &[format!("{key}={value}")])
    }
}

/// Turn a serde error into a field error with the dotted path where we can find it.
fn deserialize_error(
    table: &toml::Table,
    text: &str,
    origin: &str,
    e: toml::de::Error,
) -> PresetError {
    let message = e.message().trim().to_string();
    // toml reports unknown fields as "unknown field `x`, expected ..."; find its section.
    let field = if let Some(rest) = message.strip_prefix("unknown field `") {
        // The name may itself hold a backquote: it ends where the list of fields begins.
        let name = rest
            .split_once("`, expected")
            .map(|(n, _)| n)
            .or_else(|| rest.strip_suffix('`'))
            .unwrap_or(rest);
        find_key_path(table, name).unwrap_or_else(|| name.to_string())
    } else if let Some(rest) = message.strip_prefix("missing field `") {
        // Every section's fields have defaults: only a top-level field can be missing.
        rest.split('`').next().unwrap_or("preset").to_string()
    } else {
        e.span()
            .and_then(|sp| key_at(text, sp.start))
            .unwrap_or_else(|| "preset".to_string())
    };
    PresetError::Invalid {
        path: origin.to_string(),
        errors: vec![FieldError {
            field,
            message: format!("is not accepted: {message}"),
        }],
    }
}

/// The dotted key whose value sits at `offset` in canonical TOML text (`[a.b]` headers,
/// `key = value` lines).
fn key_at(text: &str, offset: usize) -> Option<String> {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |k| k + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    // A header names the table itself: a value given as a table (`--set x={ a = 1 }`) is
    // written as `[section.x]`.
    if let Some(h) = line.trim().strip_prefix('[') {
        let name = h.trim_start_matches('[').split(']').next()?.trim();
        return (!name.is_empty()).then(|| name.replace('"', ""));
    }
    let key = line.split('=').next()?.trim().trim_matches('"');
    if key.is_empty() {
        return None;
    }
    let section = before[..line_start]
        .lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix('[').and_then(|l| l.strip_suffix(']')))
        .map(|s| s.trim_matches('[').trim_matches(']').to_string());
    Some(match section {
        Some(s) => format!("{s}.{key}"),
        None => key.to_string(),
    })
}

fn find_key_path(table: &toml::Table, key: &str) -> Option<String> {
    if table.contains_key(key) {
        return Some(key.to_string());
    }
    for (k, v) in table {
        if let toml::Value::Table(t) = v {
            if let Some(p) = find_key_path(t, key) {
                return Some(format!("{k}.{p}"));
            }
        }
    }
    None
}
