//! Profiles, generated files and diffs (feature `std`): what the station, the CLI and the
//! docs use.
//!
//! A profile is a TOML file of `name = value` lines at top level, each naming a parameter
//! of [`TABLE`], plus an optional `[meta]` table of free-form information (e.g. `name`,
//! `description`). Parameters a profile does not name keep their defaults when the profile
//! is turned into a value set ([`Profile::to_params`]) or keep their current value when it
//! is applied on top of one ([`Profile::apply`]).
//!
//! A parameter line below the `[meta]` header belongs to `[meta]` in TOML, where it would
//! set nothing: it is refused ([`ProfileErrorKind::InMeta`]).
//!
//! Every error carries the file and 1-based line, the offending name or value, and for
//! unknown names a "did you mean" suggestion. All errors of a file are reported at once.

use std::collections::BTreeMap;
use std::fmt::{self, Write as _};
use std::path::Path;

use toml::Spanned;

use crate::{COUNT, Kind, ParamDef, Params, SCHEMA_HASH, TABLE, Value, def_by_name, kind_name};

/// Environment variable that makes the drift tests rewrite the generated files.
pub const BLESS_ENV: &str = "MOCHI_BLESS";

/// Path of the generated parameter docs, relative to the repository root.
pub const DOCS_PATH: &str = "docs/parameters.md";

/// The hand-written part of the parameter docs, `crates/params/src/pushing.md` (how a
/// profile is pushed, and the measured figures): [`render_markdown`] appends it.
const PUSHING_MD: &str = include_str!("pushing.md");

/// Path of the generated default profile, relative to the repository root.
pub const DEFAULT_PROFILE_PATH: &str = "config/params/default.toml";

/// Names the original MochiSwarm used that mochi renamed for reasons other than case.
const RENAMED: &[(&str, &str)] = &[
    ("range_for_forward", "range_fwd"),
    ("brange_for_forward", "brange_fwd"),
    ("calibrate", "esc_calibrate"),
];

/// What went wrong in a profile.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProfileErrorKind {
    /// The file could not be read.
    #[error("cannot read file: {0}")]
    Io(String),
    /// The file is not valid TOML.
    #[error("TOML syntax error: {0}")]
    Syntax(String),
    /// No parameter has this name.
    #[error("unknown parameter `{name}`{}", suggestion_text(.suggestion))]
    UnknownName {
        /// The name as written.
        name: String,
        /// The closest parameter name, if one is close.
        suggestion: Option<&'static str>,
    },
    /// A parameter line below the `[meta]` header: TOML puts it inside `[meta]`, where it
    /// would set nothing.
    #[error(
        "`{0}` is a parameter, but this line is inside `[meta]`: parameters go above the \
         `[meta]` header"
    )]
    InMeta(String),
    /// A table other than `[meta]`.
    #[error("unknown table `[{0}]` (only `[meta]` is allowed; parameters go at top level)")]
    UnknownTable(String),
    /// The value has another type than the parameter.
    #[error("`{name}` is {expected}, but the value `{value}` is {found}")]
    WrongType {
        /// Parameter name.
        name: String,
        /// The parameter's type.
        expected: &'static str,
        /// The TOML type of the value given.
        found: &'static str,
        /// The value as written.
        value: String,
    },
    /// The value is outside the parameter's range.
    #[error("`{name}` = {value} is out of range [{min}, {max}]")]
    OutOfRange {
        /// Parameter name.
        name: String,
        /// The value as written.
        value: String,
        /// Smallest allowed value.
        min: String,
        /// Largest allowed value.
        max: String,
    },
}

fn suggestion_text(s: &Option<&'static str>) -> String {
    match s {
        Some(s) => format!(" (did you mean `{s}`?)"),
        None => String::new(),
    }
}

/// One error in a profile, with its place.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {kind}")]
pub struct ProfileError {
    /// File name as given to the parser.
    pub file: String,
    /// 1-based line (0 when the error concerns the whole file, e.g. it cannot be read).
    pub line: usize,
    /// What is wrong.
    pub kind: ProfileErrorKind,
}

/// All errors found in one profile, in line order.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileErrors(pub Vec<ProfileError>);

impl fmt::Display for ProfileErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ProfileErrors {}

/// One parameter setting of a profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    /// The parameter.
    pub def: &'static ParamDef,
    /// Its value (type and range checked).
    pub value: Value,
    /// 1-based line in the file.
    pub line: usize,
}

/// A parsed and validated profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Free-form `[meta]` table (empty if absent).
    pub meta: toml::Table,
    /// The settings, in id order.
    pub settings: Vec<Setting>,
}

impl Profile {
    /// The profile's `meta.name`, if it has one.
    pub fn name(&self) -> Option<&str> {
        self.meta.get("name").and_then(|v| v.as_str())
    }

    /// The defaults with this profile's settings applied.
    pub fn to_params(&self) -> Params {
        let mut p = Params::defaults();
        self.apply(&mut p);
        p
    }

    /// Applies this profile's settings on top of `p`.
    pub fn apply(&self, p: &mut Params) {
        for s in &self.settings {
            // Settings are validated at parse time against the same table, so this holds.
            let _ = p.set(s.def.id, s.value);
        }
    }
}

/// 1-based line of byte `offset` in `text` (for `file:line` errors of TOML files).
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

fn toml_type(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a float",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date-time",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

fn expected_type(k: Kind) -> &'static str {
    match k {
        Kind::Bool => "a boolean",
        Kind::I32 => "an integer (i32)",
        Kind::F32 => "a number (f32)",
    }
}

/// Edit distance (Levenshtein) between two short strings.
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The parameter name closest to `name`: an original MochiSwarm key (any case), a renamed
/// key, or a name within a small edit distance.
pub fn suggest(name: &str) -> Option<&'static str> {
    let lower = name.to_ascii_lowercase();
    if let Some(d) = TABLE
        .iter()
        .find(|d| !d.legacy.is_empty() && d.legacy.eq_ignore_ascii_case(name))
    {
        return Some(d.name);
    }
    if let Some((_, to)) = RENAMED.iter().find(|(from, _)| *from == lower) {
        return Some(to);
    }
    if let Some(d) = def_by_name(&lower) {
        return Some(d.name);
    }
    let limit = (name.chars().count() / 3).clamp(1, 3);
    TABLE
        .iter()
        .map(|d| (distance(&lower, d.name), d.name))
        .filter(|(dist, _)| *dist <= limit)
        .min_by_key(|(dist, _)| *dist)
        .map(|(_, n)| n)
}

/// Converts a TOML value to a parameter value, checking type and range.
fn convert(d: &'static ParamDef, v: &toml::Value, raw: &str) -> Result<Value, ProfileErrorKind> {
    let wrong = || ProfileErrorKind::WrongType {
        name: d.name.to_string(),
        expected: expected_type(d.kind),
        found: toml_type(v),
        value: raw.to_string(),
    };
    let out_of_range = || ProfileErrorKind::OutOfRange {
        name: d.name.to_string(),
        value: raw.to_string(),
        min: format_value(d.min),
        max: format_value(d.max),
    };
    let value = match (d.kind, v) {
        (Kind::Bool, toml::Value::Boolean(b)) => Value::Bool(*b),
        (Kind::I32, toml::Value::Integer(i)) => {
            Value::I32(i32::try_from(*i).map_err(|_| out_of_range())?)
        }
        (Kind::F32, toml::Value::Integer(i)) => {
            let f = *i as f32;
            if f as i64 != *i {
                return Err(out_of_range());
            }
            Value::F32(f)
        }
        (Kind::F32, toml::Value::Float(x)) => {
            // Parse the literal itself as f32 (no double rounding through f64).
            let direct = raw.replace('_', "").parse::<f32>().ok();
            Value::F32(direct.unwrap_or(*x as f32))
        }
        _ => return Err(wrong()),
    };
    d.check(value).map_err(|_| out_of_range())
}

/// The keys of `[meta]` that name a parameter (by its name or its original MochiSwarm
/// key), with their lines.
fn params_in_meta(text: &str) -> Vec<(usize, String)> {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else {
        return Vec::new();
    };
    let Some(DeValue::Table(meta)) = doc.get_ref().get("meta").map(|v| v.get_ref()) else {
        return Vec::new();
    };
    meta.keys()
        .filter(|k| {
            let k: &str = k.get_ref();
            def_by_name(k).is_some()
                || TABLE
                    .iter()
                    .any(|d| !d.legacy.is_empty() && d.legacy.eq_ignore_ascii_case(k))
        })
        .map(|k| (line_of(text, k.span().start), k.get_ref().to_string()))
        .collect()
}

/// Parses and validates a profile. `file` is only used in error messages.
pub fn parse_profile(file: &str, text: &str) -> Result<Profile, ProfileErrors> {
    let err = |line: usize, kind: ProfileErrorKind| ProfileError {
        file: file.to_string(),
        line,
        kind,
    };
    let doc: BTreeMap<Spanned<String>, Spanned<toml::Value>> = match toml::from_str(text) {
        Ok(d) => d,
        Err(e) => {
            let line = e.span().map_or(1, |s| line_of(text, s.start));
            let msg = e.message().trim().to_string();
            return Err(ProfileErrors(vec![err(
                line,
                ProfileErrorKind::Syntax(msg),
            )]));
        }
    };
    let mut errors = Vec::new();
    let mut settings = Vec::new();
    let mut meta = toml::Table::new();
    for (key, value) in &doc {
        let line = line_of(text, key.span().start);
        let name = key.get_ref().as_str();
        if let toml::Value::Table(t) = value.get_ref() {
            if name == "meta" {
                meta = t.clone();
                errors.extend(
                    params_in_meta(text)
                        .into_iter()
                        .map(|(line, name)| err(line, ProfileErrorKind::InMeta(name))),
                );
            } else if def_by_name(name).is_some() {
                errors.push(err(
                    line,
                    ProfileErrorKind::WrongType {
                        name: name.to_string(),
                        expected: expected_type(def_by_name(name).map_or(Kind::F32, |d| d.kind)),
                        found: "a table",
                        value: format!("[{name}]"),
                    },
                ));
            } else {
                errors.push(err(line, ProfileErrorKind::UnknownTable(name.to_string())));
            }
            continue;
        }
        let raw = text
            .get(value.span())
            .unwrap_or_default()
            .trim()
            .to_string();
        let Some(d) = def_by_name(name) else {
            errors.push(err(
                line,
                ProfileErrorKind::UnknownName {
                    name: name.to_string(),
                    suggestion: suggest(name),
                },
            ));
            continue;
        };
        match convert(d, value.get_ref(), &raw) {
            Ok(v) => settings.push(Setting {
                def: d,
                value: v,
                line,
            }),
            Err(k) => errors.push(err(line_of(text, value.span().start), k)),
        }
    }
    if errors.is_empty() {
        settings.sort_by_key(|s| s.def.id);
        Ok(Profile { meta, settings })
    } else {
        errors.sort_by_key(|e| e.line);
        Err(ProfileErrors(errors))
    }
}

/// Reads, parses and validates the profile at `path`.
pub fn load_profile(path: &Path) -> Result<Profile, ProfileErrors> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => parse_profile(&file, &text),
        Err(e) => Err(ProfileErrors(vec![ProfileError {
            file,
            line: 0,
            kind: ProfileErrorKind::Io(e.to_string()),
        }])),
    }
}

/// A value as a TOML literal: `true`, `500`, `0.9`, `-46.58244`, `1.0`.
pub fn format_value(v: Value) -> String {
    match v {
        Value::Bool(b) => b.to_string(),
        Value::I32(i) => i.to_string(),
        // `{:?}` is the shortest text that parses back to the same f32, always with a `.`
        // or an exponent, so TOML reads it as a float.
        Value::F32(f) => format!("{f:?}"),
    }
}

fn toml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Renders a value set as a profile: every parameter (or only those that differ from the
/// defaults when `only_changed`), grouped by block, each with its doc, type and range as a
/// comment. `meta` pairs become the `[meta]` table (strings).
pub fn render_profile(p: &Params, only_changed: bool, meta: &[(&str, &str)]) -> String {
    let defaults = Params::defaults();
    let mut out = String::new();
    let mut group = "";
    for (i, (d, v)) in p.iter().enumerate() {
        if only_changed && defaults.bits_at(i) == p.bits_at(i) {
            continue;
        }
        if d.group() != group {
            if !group.is_empty() {
                out.push('\n');
            }
            group = d.group();
            let _ = writeln!(out, "# ---- {} ({}xx) ----", group, d.id / 100);
        }
        let unit = if d.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", d.unit)
        };
        let _ = writeln!(out, "# {}", d.doc);
        if d.kind == Kind::Bool {
            let _ = writeln!(out, "# id {}, bool", d.id);
        } else {
            let _ = writeln!(
                out,
                "# id {}, {}, range [{}, {}]{}",
                d.id,
                kind_name(d.kind),
                format_value(d.min),
                format_value(d.max),
                unit
            );
        }
        let _ = writeln!(out, "{} = {}", d.name, format_value(v));
    }
    if !meta.is_empty() {
        out.push_str("\n[meta]\n");
        for (k, v) in meta {
            let _ = writeln!(out, "{k} = {}", toml_string(v));
        }
    }
    out
}

/// The generated default profile (`config/params/default.toml`).
pub fn render_default_profile() -> String {
    let mut out = String::new();
    out.push_str("# mochi default parameter profile: every parameter at its default.\n");
    out.push_str("# GENERATED from crates/params/src/table.rs; do not edit. Regenerate with\n");
    out.push_str("#   MOCHI_BLESS=1 cargo test -p mochi-params --test generated\n");
    out.push_str("# Copy it (or only the lines you change) to write your own profile.\n");
    let _ = writeln!(
        out,
        "# Schema hash 0x{SCHEMA_HASH:08x}, {COUNT} parameters.\n"
    );
    out.push_str(&render_profile(
        &Params::defaults(),
        false,
        &[
            ("name", "default"),
            ("description", "every parameter at its default"),
        ],
    ));
    out
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The generated parameter reference (`docs/parameters.md`).
pub fn render_markdown() -> String {
    let mut out = String::new();
    out.push_str("# Parameters\n\n");
    out.push_str(
        "<!-- GENERATED from crates/params/src/table.rs and crates/params/src/pushing.md; do\n     \
         not edit. Regenerate with MOCHI_BLESS=1 cargo test -p mochi-params --test generated -->\n\n",
    );
    let _ = writeln!(
        out,
        "Every parameter of a mochi blimp, from the one table in `crates/params/src/table.rs`.\n\
         {COUNT} parameters; schema hash `0x{SCHEMA_HASH:08x}`.\n"
    );
    out.push_str(
        "- **id**: the wire id, stable forever. Blocks: 1xx controller, 2xx mixer and \
         actuators, 3xx estimation, 4xx goal set, 5xx balloon set, 6xx random walk and charge, \
         7xx safety, 8xx link and rates, 9xx detection.\n\
         - **name**: at most 15 characters (checked at compile time). Profiles \
         (`config/params/*.toml`) use it: `name = value` at top level, optional `[meta]`.\n\
         - **legacy**: the original MochiSwarm flash key, for the legacy link; empty if the \
         original had none. The original's `range_for_forward` and `brange_for_forward` were \
         longer than the 15-character NVS limit and never stored; mochi calls them \
         `range_fwd` and `brange_fwd`.\n\
         - **flags**: `safe` = settable only while disarmed, landed or e-stopped; \
         `reboot` = read at boot only.\n\
         - Defaults are the original ground station's \"common\" values where it pushed one \
         (the values the swarm flew), otherwise the original firmware's; each description \
         says which.\n\
         - Hashes (heartbeat): 32-bit FNV-1a. Schema hash over, per parameter in id order, \
         `id u16 LE, name length u8, name, type u8 (0 bool, 1 i32, 2 f32), default, min, max \
         (4 bytes LE each), flags u8`; values hash over `id u16 LE, type u8, value (4 bytes \
         LE)`. Booleans are 0/1, floats IEEE-754 bits, -0.0 stored as 0.0.\n\n",
    );
    let mut group = "";
    for d in TABLE.iter() {
        if d.group() != group {
            group = d.group();
            let _ = writeln!(out, "\n## {} ({}xx)\n", group, d.id / 100);
            out.push_str(
                "| id | name | type | default | min | max | unit | flags | legacy | description |\n",
            );
            out.push_str("|---:|---|---|---:|---:|---:|---|---|---|---|\n");
        }
        let mut flags = Vec::new();
        if d.flags & crate::param_flags::READ_ONLY != 0 {
            flags.push("read-only");
        }
        if d.flags & crate::param_flags::SAFE_ONLY != 0 {
            flags.push("safe");
        }
        if d.flags & crate::param_flags::REBOOT != 0 {
            flags.push("reboot");
        }
        let legacy = if d.legacy.is_empty() {
            String::new()
        } else {
            format!("`{}`", d.legacy)
        };
        let _ = writeln!(
            out,
            "| {} | `{}` | {} | {} | {} | {} | {} | {} | {} | {} |",
            d.id,
            d.name,
            kind_name(d.kind),
            format_value(d.default),
            format_value(d.min),
            format_value(d.max),
            md_escape(d.unit),
            flags.join(", "),
            legacy,
            md_escape(d.doc)
        );
    }
    out.push('\n');
    out.push_str(PUSHING_MD);
    out
}

/// The differences between two value sets as text lines `name: left -> right`.
pub fn diff_lines(left: &Params, right: &Params) -> Vec<String> {
    left.diff(right)
        .map(|d| {
            format!(
                "{}: {} -> {}",
                d.def.name,
                format_value(d.left),
                format_value(d.right)
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_parameter_below_the_meta_header_is_refused_with_its_line() {
        // `lease_ms` after `[meta]` is inside it in TOML: it used to be dropped silently,
        // even out of range.
        let text = "kpz = 1.5\n\n[meta]\nname = \"x\"\nlease_ms = 99999\nServoBeta = 3\n";
        let e = parse_profile("p.toml", text).unwrap_err();
        let got: Vec<_> = e.0.iter().map(|e| (e.line, e.kind.clone())).collect();
        assert_eq!(
            got,
            [
                (5, ProfileErrorKind::InMeta("lease_ms".into())),
                (6, ProfileErrorKind::InMeta("ServoBeta".into())),
            ]
        );
        assert!(
            e.to_string()
                .starts_with("p.toml:5: `lease_ms` is a parameter"),
            "{e}"
        );
        // Positive control: the same line above the header is a setting; free-form meta
        // keys stay free.
        let ok = "kpz = 1.5\nlease_ms = 800\n\n[meta]\nname = \"x\"\nauthor = \"me\"\n";
        let p = parse_profile("p.toml", ok).unwrap();
        assert_eq!(p.settings.len(), 2);
        assert_eq!(p.meta.get("author").and_then(|v| v.as_str()), Some("me"));
    }
}
