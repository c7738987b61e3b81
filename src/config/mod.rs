//! Case files: the TOML schema (SI units, unknown keys rejected), `--set` overrides,
//! validation with errors that name the key, and the physical → lattice unit conversion.

pub mod arrays;
pub mod bounds;
pub mod memory;
pub mod physics;
pub mod schema;
pub mod units;
mod validate;

pub use schema::*;
pub use units::{population_bytes, Derived};

use std::path::Path;

/// A configuration error: always names the key (dotted path) or the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read case file {path}: {reason}")]
    Read {
        /// Path of the case file.
        path: String,
        /// OS error.
        reason: String,
    },
    /// TOML syntax error.
    #[error("case file {path}: TOML syntax error: {reason}")]
    Syntax {
        /// Path (or `<embedded>`).
        path: String,
        /// Parser message (one line).
        reason: String,
    },
    /// Wrong key, type or missing key, located by its dotted path.
    #[error("case key `{key}`: {reason}")]
    Schema {
        /// Dotted key path.
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A value out of range or inconsistent with another.
    #[error("case key `{key}` = {value}: {reason}")]
    Invalid {
        /// Dotted key path.
        key: String,
        /// The offending value.
        value: String,
        /// Why it is impossible.
        reason: String,
    },
    /// A malformed `--set` argument.
    #[error("--set {arg}: {reason}")]
    Override {
        /// The argument as given.
        arg: String,
        /// What is wrong.
        reason: String,
    },
}

/// `s` on one line, at most [`MAX_REASON`] characters (a 50 MB file of junk is not echoed
/// whole into the message).
fn one_line(s: &str) -> String {
    let line = s.split_whitespace().collect::<Vec<_>>().join(" ");
    match line.char_indices().nth(MAX_REASON) {
        Some((cut, _)) => format!("{}… (cut)", &line[..cut]),
        None => line,
    }
}

/// The longest reason an error message quotes, in characters.
const MAX_REASON: usize = 300;

/// The unit variants of the tagged tables (`{ type = "wall" }`, `[initial] type = "rest"`)
/// take no other key; serde's internally tagged enums ignore extra keys of unit variants,
/// so `left = { type = "wall", velocity = [0, 1e-3] }` would silently be a resting wall.
fn check_unit_variants(table: &toml::Table) -> Result<(), ConfigError> {
    let mut tagged: Vec<(String, &toml::Table)> = Vec::new();
    if let Some(toml::Value::Table(b)) = table.get("boundary") {
        for side in ["left", "right", "bottom", "top"] {
            if let Some(toml::Value::Table(t)) = b.get(side) {
                tagged.push((format!("boundary.{side}"), t));
            }
        }
    }
    if let Some(toml::Value::Table(t)) = table.get("initial") {
        tagged.push(("initial".into(), t));
    }
    for (key, t) in tagged {
        let Some(toml::Value::String(ty)) = t.get("type") else {
            continue;
        };
        if !matches!(ty.as_str(), "wall" | "periodic" | "rest") {
            continue;
        }
        if let Some(extra) = t.keys().find(|k| *k != "type") {
            return Err(ConfigError::Schema {
                key: format!("{key}.{extra}"),
                reason: format!(
                    "unknown key: type = \"{ty}\" takes no other key{}",
                    if ty == "wall" {
                        " (a moving wall is type = \"moving_wall\" with its velocity)"
                    } else {
                        ""
                    }
                ),
            });
        }
    }
    Ok(())
}

/// Parse TOML text (from `origin`, for messages), apply `--set key.path=value` overrides,
/// deserialize into a [`Case`], expand its `[[particle_array]]` entries into `particles`
/// (see [`arrays`]) and validate it.
pub fn load_str(text: &str, origin: &str, overrides: &[String]) -> Result<Case, ConfigError> {
    let mut table: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Syntax {
        path: origin.to_string(),
        reason: one_line(&e.to_string()),
    })?;
    for o in overrides {
        apply_override(&mut table, o)?;
    }
    let text = toml::to_string(&table).unwrap_or_default();
    check_unit_variants(&table)?;
    let value = toml::Value::Table(table);
    let mut case: Case = serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
        ConfigError::Schema {
            key: if key == "." {
                "(top level)".into()
            } else {
                key
            },
            reason: one_line(&e.into_inner().to_string()),
        }
    })?;
    case.text = text;
    if !case.particle_array.is_empty() {
        // The arrays read the domain size: check it first, then the expanded case again.
        case.validate()?;
        case.expand_particle_arrays()?;
    }
    case.validate()?;
    Ok(case)
}

/// Read and load a case file.
pub fn load_file(path: &Path, overrides: &[String]) -> Result<Case, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        path: path.display().to_string(),
        reason: e.to_string(),
    })?;
    load_str(&text, &path.display().to_string(), overrides)
}

/// Apply one `key.path=value` override. The value is parsed as a TOML value (number,
/// boolean, array, inline table, quoted string); anything that does not parse is taken
/// as a bare string, so `--set output.dir=runs/a` works without quotes. An entry of an
/// array of tables is addressed by its 0-based index, `particle_array.0.spacing` or
/// `particle_array[0].spacing` (the form error messages use); it must exist.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<(), ConfigError> {
    let err = |reason: &str| ConfigError::Override {
        arg: arg.to_string(),
        reason: reason.to_string(),
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected key.path=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.trim().is_empty()) {
        return Err(err("empty key"));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    // `a[0].b` is `a.0.b`.
    let mut parts: Vec<String> = Vec::new();
    for p in key.split('.').map(str::trim) {
        match p.split_once('[') {
            Some((name, rest)) if rest.ends_with(']') => {
                if name.trim().is_empty() {
                    return Err(err("empty key"));
                }
                parts.push(name.trim().to_string());
                for idx in rest[..rest.len() - 1].split("][") {
                    parts.push(idx.trim().to_string());
                }
            }
            _ => parts.push(p.to_string()),
        }
    }
    if parts.iter().any(String::is_empty) {
        return Err(err("empty key"));
    }
    let mut cur = toml::Value::Table(std::mem::take(table));
    let r = set_path(&mut cur, &parts, value).map_err(|m| err(&m));
    if let toml::Value::Table(t) = cur {
        *table = t;
    }
    r
}

/// Set `parts` (table keys and array indices) below `cur` to `value`, creating missing
/// tables; an error names the first part that cannot be followed.
fn set_path(cur: &mut toml::Value, parts: &[String], value: toml::Value) -> Result<(), String> {
    let mut cur = cur;
    let mut value = Some(value);
    for (i, p) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        let here = || parts[..i].join(".");
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(p.clone(), value.take().expect("set once"));
                    return Ok(());
                }
                t.entry(p.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let n = a.len();
                let k: usize = p.parse().map_err(|_| {
                    format!(
                        "`{}` is an array: address an entry by its index, e.g. `{}.0`",
                        here(),
                        here()
                    )
                })?;
                let slot = a.get_mut(k).ok_or_else(|| {
                    format!(
                        "`{}` has {n} {}, there is no entry {k} (0-based)",
                        here(),
                        if n == 1 { "entry" } else { "entries" }
                    )
                })?;
                if last {
                    *slot = value.take().expect("set once");
                    return Ok(());
                }
                slot
            }
            _ => return Err(format!("`{}` is not a table", here())),
        };
    }
    Ok(())
}
