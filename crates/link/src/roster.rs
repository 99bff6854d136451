//! The swarm roster (`config/swarm.toml`): who is who. Names, radio ids and MACs are
//! unique; a driver reaches blimps by the roster's [`Member`]s.
//!
//! [`Roster::parse`] reads a roster file and names the line of every wrong value;
//! [`Roster::save`] edits the user's file in place with `toml_edit`, keeping its comments,
//! order and formatting.

use std::collections::BTreeMap;
use std::path::Path;

use mochi_proto::ids::{Mac, RadioId, SwarmId, is_blimp_id};
use serde::{Deserialize, Serialize};

/// Errors reading or writing a roster file.
#[derive(Debug, thiserror::Error)]
pub enum RosterError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not valid TOML of the expected shape.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// File.
        path: String,
        /// 1-based line of the error.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The roster is inconsistent (duplicate id, MAC or name; bad id, name or channel).
    #[error("{path}:{line}: {message}")]
    Roster {
        /// File.
        path: String,
        /// 1-based line of the offending value.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// The comment a roster file written from scratch starts with.
const NEW_FILE_HEADER: &str =
    "# mochi swarm roster: one [[blimp]] per blimp (name, radio id 1-254, MAC, channel).\n";

/// 1-based line of byte `offset` of `text`.
pub fn line_at(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// One step of a path into a TOML document.
#[derive(Debug, Clone, Copy)]
pub enum Seg<'a> {
    /// A key of a table.
    Key(&'a str),
    /// An element of an array (`[[blimp]]` number `n`, 0-based).
    Index(usize),
}

/// 1-based line of the value at `path` in TOML `text`: of the deepest part of the path
/// present (line 1 when none is).
pub fn line_of(text: &str, path: &[Seg<'_>]) -> usize {
    use toml::de::{DeTable, DeValue};
    let Ok(doc) = DeTable::parse(text) else {
        return 1;
    };
    let mut start = None;
    let mut here: Option<&DeValue<'_>> = None;
    for seg in path {
        let next = match (seg, here) {
            (Seg::Key(k), None) => doc.get_ref().get(*k),
            (Seg::Key(k), Some(DeValue::Table(t))) => t.get(*k),
            (Seg::Index(i), Some(DeValue::Array(a))) => a.get(*i),
            _ => None,
        };
        let Some(v) = next else { break };
        start = Some(v.span().start);
        here = Some(v.get_ref());
    }
    start.map_or(1, |o| line_at(text, o))
}

/// The error of a TOML text that does not deserialize, at its line.
pub fn toml_error(path: &str, text: &str, e: &toml::de::Error) -> (String, usize, String) {
    let line = e.span().map_or(1, |s| line_at(text, s.start));
    (path.into(), line, e.message().to_string())
}

fn read_text(path: &Path) -> Result<(String, String), RosterError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RosterError::Io {
        path: p.clone(),
        source,
    })?;
    Ok((p, text))
}

/// One blimp of the roster.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosterBlimp {
    /// Name shown to the operator.
    pub name: String,
    /// Radio id (1–254).
    pub id: RadioId,
    /// MAC (`aa:bb:cc:dd:ee:ff`).
    pub mac: String,
    /// Wi-Fi channel of the dongle serving it ([`CHANNELS`]).
    #[serde(default = "default_channel")]
    pub channel: u8,
}

fn default_channel() -> u8 {
    1
}

/// The Wi-Fi channels a dongle can serve (its `SetChannel` accepts 1–13).
pub const CHANNELS: std::ops::RangeInclusive<u8> = 1..=13;

/// The longest blimp name, bytes: what a blimp's flash holds (`mochi provision`).
pub const MAX_NAME: usize = mochi_proto::usb::MAX_NAME;

/// The rule for a blimp's name, in the roster file and in `roster.add`: 1 to [`MAX_NAME`]
/// bytes of printable characters without spaces, `,` (it separates selectors) or `/` (it
/// separates topic and path parts); not `all` (which selects every blimp), not a number
/// (a radio id) and not a MAC, so that a selector always means one thing. `Err` says why.
pub fn check_name(name: &str) -> Result<(), String> {
    let bad = |why: &str| Err(format!("name {name:?} {why}"));
    if name.is_empty() {
        return Err("a blimp needs a name".into());
    }
    if name.len() > MAX_NAME {
        return bad(&format!("is longer than {MAX_NAME} bytes"));
    }
    if let Some(c) = name.chars().find(|c| c.is_control() || c.is_whitespace()) {
        return bad(&format!("holds {c:?}: names are printable, without spaces"));
    }
    if let Some(c) = name.chars().find(|c| matches!(c, ',' | '/')) {
        return bad(&format!("holds {c:?}, which separates selectors or topics"));
    }
    if name.eq_ignore_ascii_case("all") {
        return bad("is the selector of every blimp");
    }
    if name.bytes().all(|b| b.is_ascii_digit()) {
        return bad("is a number, which selects a blimp by radio id");
    }
    if name.parse::<Mac>().is_ok() {
        return bad("is a MAC, which selects a blimp by MAC");
    }
    Ok(())
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RosterFile {
    #[serde(default = "default_swarm")]
    swarm: SwarmId,
    #[serde(default, rename = "blimp")]
    blimps: Vec<RosterBlimp>,
}

fn default_swarm() -> SwarmId {
    1
}

/// A checked roster entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Member {
    /// Name.
    pub name: String,
    /// Radio id.
    pub id: RadioId,
    /// MAC.
    pub mac: Mac,
    /// Channel.
    pub channel: u8,
}

/// The swarm roster: who is who. Names, ids and MACs are unique.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Roster {
    /// Swarm id carried in every radio header.
    pub swarm: SwarmId,
    /// Members in file order.
    pub members: Vec<Member>,
}

impl Roster {
    /// An empty roster of swarm `swarm`.
    pub fn empty(swarm: SwarmId) -> Self {
        Self {
            swarm,
            members: Vec::new(),
        }
    }

    /// Read a roster file.
    pub fn load(path: &Path) -> Result<Self, RosterError> {
        let (p, text) = read_text(path)?;
        Self::parse(&p, &text)
    }

    /// Parse roster text (`path` is used in errors, each with the line of the value).
    pub fn parse(path: &str, text: &str) -> Result<Self, RosterError> {
        let f: RosterFile = toml::from_str(text).map_err(|e| {
            let (path, line, message) = toml_error(path, text, &e);
            RosterError::Parse {
                path,
                line,
                message,
            }
        })?;
        let mut r = Roster::empty(f.swarm);
        for (n, b) in f.blimps.into_iter().enumerate() {
            let wrong = |key: &str, message: String| RosterError::Roster {
                path: path.into(),
                line: line_of(text, &[Seg::Key("blimp"), Seg::Index(n), Seg::Key(key)]),
                message,
            };
            let mac: Mac = b
                .mac
                .parse()
                .map_err(|e| wrong("mac", format!("blimp {:?}: MAC {:?}: {e}", b.name, b.mac)))?;
            let m = Member {
                name: b.name,
                id: b.id,
                mac,
                channel: b.channel,
            };
            r.check(&m).map_err(|(key, message)| wrong(key, message))?;
            r.members.push(m);
        }
        Ok(r)
    }

    /// Whether `m` may join: its name ([`check_name`]), id and channel valid, name, id and
    /// MAC unused. `Err` names the offending key (`name`, `id`, `mac`, `channel`).
    fn check(&self, m: &Member) -> Result<(), (&'static str, String)> {
        check_name(&m.name).map_err(|e| ("name", e))?;
        if !is_blimp_id(m.id) {
            return Err((
                "id",
                format!("blimp {:?}: id {} is not in 1..=254", m.name, m.id),
            ));
        }
        if !CHANNELS.contains(&m.channel) {
            return Err((
                "channel",
                format!(
                    "blimp {:?}: channel {} is not in {}..={} (the channels a dongle serves)",
                    m.name,
                    m.channel,
                    CHANNELS.start(),
                    CHANNELS.end()
                ),
            ));
        }
        for o in &self.members {
            if o.name == m.name {
                return Err(("name", format!("name {:?} used twice", m.name)));
            }
            if o.id == m.id {
                return Err((
                    "id",
                    format!("id {} used by {:?} and {:?}", m.id, o.name, m.name),
                ));
            }
            if o.mac == m.mac {
                return Err((
                    "mac",
                    format!("MAC {} used by {:?} and {:?}", m.mac, o.name, m.name),
                ));
            }
        }
        Ok(())
    }

    /// Add a member, checked as the roster file is ([`check_name`], id, channel, unique
    /// name, id and MAC).
    pub fn add(&mut self, m: Member) -> Result<(), String> {
        self.check(&m).map_err(|(_, message)| message)?;
        self.members.push(m);
        Ok(())
    }

    /// The lowest radio id not in use.
    pub fn free_id(&self) -> Option<RadioId> {
        (1..=254u8).find(|id| self.members.iter().all(|m| m.id != *id))
    }

    /// Member by MAC.
    pub fn by_mac(&self, mac: &Mac) -> Option<&Member> {
        self.members.iter().find(|m| m.mac == *mac)
    }

    /// The roster as a roster file of its own (the header comment, `swarm`, one
    /// `[[blimp]]` per member).
    pub fn to_toml(&self) -> String {
        self.edit_toml(NEW_FILE_HEADER)
            .unwrap_or_else(|_| NEW_FILE_HEADER.to_string())
    }

    /// `text` (a roster file) edited to hold this roster: its comments, order and formatting
    /// are kept; `swarm` and the `[[blimp]]` tables of members whose name, id or channel
    /// changed are updated in place, tables of MACs no longer in the roster removed, and
    /// members the file lacks appended in roster order. Strings are written as TOML strings
    /// (escaped as TOML escapes them). `path` names the file in errors.
    pub fn edit_toml_of(&self, path: &str, text: &str) -> Result<String, RosterError> {
        self.edit_toml(text).map_err(|e| RosterError::Parse {
            path: path.into(),
            line: e.span().map_or(1, |s| line_at(text, s.start)),
            message: e.message().to_string(),
        })
    }

    fn edit_toml(&self, text: &str) -> Result<String, toml_edit::TomlError> {
        use toml_edit::{ArrayOfTables, DocumentMut, Item, Table, value};
        let mut doc: DocumentMut = text.parse()?;
        if doc.get("swarm").and_then(Item::as_integer) != Some(i64::from(self.swarm)) {
            doc["swarm"] = value(i64::from(self.swarm));
        }
        if !doc.get("blimp").is_some_and(Item::is_array_of_tables) {
            doc.remove("blimp");
            doc.insert("blimp", Item::ArrayOfTables(ArrayOfTables::new()));
        }
        let Some(tables) = doc.get_mut("blimp").and_then(Item::as_array_of_tables_mut) else {
            return Ok(doc.to_string());
        };
        let mac_of = |t: &Table| {
            t.get("mac")
                .and_then(Item::as_str)
                .and_then(|s| s.parse::<Mac>().ok())
        };
        tables.retain(|t| mac_of(t).is_some_and(|mac| self.by_mac(&mac).is_some()));
        let mut present = Vec::new();
        for t in tables.iter_mut() {
            let Some(m) = mac_of(t).and_then(|mac| self.by_mac(&mac)) else {
                continue;
            };
            present.push(m.mac);
            if t.get("name").and_then(Item::as_str) != Some(m.name.as_str()) {
                t["name"] = value(m.name.as_str());
            }
            if t.get("id").and_then(Item::as_integer) != Some(i64::from(m.id)) {
                t["id"] = value(i64::from(m.id));
            }
            let channel = t.get("channel").and_then(Item::as_integer);
            if channel.unwrap_or(i64::from(default_channel())) != i64::from(m.channel) {
                t["channel"] = value(i64::from(m.channel));
            }
        }
        for m in self.members.iter().filter(|m| !present.contains(&m.mac)) {
            let mut t = Table::new();
            t.decor_mut().set_prefix("\n");
            t["name"] = value(m.name.as_str());
            t["id"] = value(i64::from(m.id));
            t["mac"] = value(m.mac.to_string());
            t["channel"] = value(i64::from(m.channel));
            tables.push(t);
        }
        Ok(doc.to_string())
    }

    /// Write the roster to `path`, editing the file there ([`Roster::edit_toml_of`]: its
    /// comments and layout kept) or writing a roster file of its own when there is none. The
    /// text goes to a temporary file renamed over `path`: the user's file is whole at every
    /// instant, and a file that no longer parses is left as it is (an error).
    pub fn save(&self, path: &Path) -> Result<(), RosterError> {
        let p = path.display().to_string();
        let io = |source| RosterError::Io {
            path: p.clone(),
            source,
        };
        let text = match std::fs::read_to_string(path) {
            Ok(old) => self.edit_toml_of(&p, &old)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => self.to_toml(),
            Err(e) => return Err(io(e)),
        };
        let tmp = path.with_extension("toml.tmp");
        std::fs::write(&tmp, text)
            .and_then(|_| std::fs::rename(&tmp, path))
            .map_err(io)
    }

    /// Channels in use, with their members' count.
    pub fn channels(&self) -> BTreeMap<u8, usize> {
        let mut m = BTreeMap::new();
        for b in &self.members {
            *m.entry(b.channel).or_insert(0) += 1;
        }
        m
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const ROSTER: &str = r#"
swarm = 7
[[blimp]]
name = "alpha"
id = 1
mac = "02:00:00:00:00:01"
channel = 6

[[blimp]]
name = "beta"
id = 2
mac = "02:00:00:00:00:02"
"#;

    #[test]
    fn roster_parses_and_round_trips() {
        let r = Roster::parse("swarm.toml", ROSTER).unwrap();
        assert_eq!(r.swarm, 7);
        assert_eq!(r.members.len(), 2);
        assert_eq!(r.members[0].channel, 6);
        assert_eq!(r.members[1].channel, 1);
        assert_eq!(r.free_id(), Some(3));
        let again = Roster::parse("x", &r.to_toml()).unwrap();
        assert_eq!(again, r);
    }

    #[test]
    fn roster_refuses_duplicates_and_reports_the_line_of_a_typo() {
        let dup = ROSTER.replace("id = 2", "id = 1");
        let e = Roster::parse("swarm.toml", &dup).unwrap_err().to_string();
        assert!(e.contains("id 1 used by"), "{e}");
        let typo = ROSTER.replace("channel = 6", "chanel = 6");
        match Roster::parse("swarm.toml", &typo).unwrap_err() {
            RosterError::Parse { line, .. } => assert_eq!(line, 7),
            e => panic!("{e}"),
        }
        let bad = ROSTER.replace("02:00:00:00:00:02", "02:00:00:00:02");
        assert!(
            Roster::parse("s", &bad)
                .unwrap_err()
                .to_string()
                .contains("beta")
        );
    }

    /// The line and message of a roster error.
    fn roster_error(text: &str) -> (usize, String) {
        match Roster::parse("swarm.toml", text) {
            Err(RosterError::Roster { line, message, .. }) => (line, message),
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn names_that_selectors_cannot_tell_apart_are_refused() {
        for bad in [
            "",
            "all",
            "ALL",
            "3",
            "254",
            "a,b",
            "a b",
            "a/b",
            "tab\there",
            "bell\u{7}",
            "new\nline",
            "02:00:00:00:00:09",
            "sixteen-bytes-xx",
        ] {
            assert!(check_name(bad).is_err(), "{bad:?} accepted");
        }
        for good in [
            "mochi-01", "b1", "3a", "alpha_2", "ballon", "größe", "all-1",
        ] {
            assert_eq!(check_name(good), Ok(()), "{good:?}");
        }
        // The same rule when a member is added (what `roster.add` does).
        let mut r = Roster::parse("swarm.toml", ROSTER).unwrap();
        let m = |name: &str| Member {
            name: name.into(),
            id: 9,
            mac: "02:00:00:00:00:09".parse().unwrap(),
            channel: 1,
        };
        assert!(r.add(m("all")).unwrap_err().contains("every blimp"));
        assert!(r.add(m("a,b")).is_err());
        r.add(m("gamma")).unwrap();
    }

    #[test]
    fn roster_errors_name_the_line_of_the_value() {
        // ROSTER: alpha's id on line 5, its channel on line 7; beta's id on 11, MAC on 12.
        let (line, msg) = roster_error(&ROSTER.replace("name = \"beta\"", "name = \"all\""));
        assert_eq!(line, 10, "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("name = \"beta\"", "name = \"7\""));
        assert_eq!(line, 10, "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("name = \"beta\"", "name = \"a,b\""));
        assert_eq!(line, 10, "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("id = 2", "id = 1"));
        assert_eq!(line, 11, "{msg}");
        assert!(msg.contains("id 1 used by"), "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("id = 2", "id = 0"));
        assert_eq!(line, 11, "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("id = 1", "id = 255"));
        assert_eq!(line, 5, "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("02:00:00:00:00:02", "02:00:00:00:02"));
        assert_eq!(line, 12, "{msg}");
        assert!(msg.contains("beta"), "{msg}");
        let (line, msg) = roster_error(&ROSTER.replace("02:00:00:00:00:02", "02:00:00:00:00:01"));
        assert_eq!(line, 12, "{msg}");
        for ch in ["0", "14", "99"] {
            let (line, msg) =
                roster_error(&ROSTER.replace("channel = 6", &format!("channel = {ch}")));
            assert_eq!(line, 7, "{msg}");
            assert!(msg.contains("1..=13"), "{msg}");
        }
        // Positive control: the ends of the channel range.
        for ch in ["1", "13"] {
            let r = Roster::parse(
                "s",
                &ROSTER.replace("channel = 6", &format!("channel = {ch}")),
            );
            assert!(r.is_ok(), "{ch}: {r:?}");
        }
        let text = ROSTER.replace("name = \"beta\"", "name = \"all\"");
        let shown = Roster::parse("swarm.toml", &text).unwrap_err().to_string();
        assert!(shown.starts_with("swarm.toml:10: "), "{shown}");
    }

    fn shipped() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/swarm.toml"
        ))
        .unwrap()
    }

    fn member(name: &str, id: RadioId) -> Member {
        Member {
            name: name.into(),
            id,
            mac: Mac([0x02, 0x4d, 0x42, 0, 0, id]),
            channel: 6,
        }
    }

    #[test]
    fn adding_a_blimp_to_the_shipped_roster_appends_one_table_and_keeps_the_rest() {
        let old = shipped();
        let mut r = Roster::parse("swarm.toml", &old).unwrap();
        r.add(member("gamma", 9)).unwrap();
        let new = r.edit_toml_of("swarm.toml", &old).unwrap();
        // Every line of the file, comments included, stays as it was, in its place.
        let added = new.strip_prefix(old.as_str()).unwrap_or_else(|| {
            panic!("the file's text is not kept:\n{new}");
        });
        let added = added.trim_start_matches('\n');
        assert_eq!(
            added,
            "\n[[blimp]]\nname = \"gamma\"\nid = 9\nmac = \"02:4d:42:00:00:09\"\nchannel = 6\n"
                .trim_start_matches('\n'),
            "{new}"
        );
        assert!(
            new.contains("\n\n[[blimp]]\nname = \"gamma\""),
            "a blank line before it"
        );
        assert_eq!(Roster::parse("swarm.toml", &new).unwrap(), r);
        // Nothing changed: the file comes back byte for byte.
        let same = Roster::parse("swarm.toml", &old).unwrap();
        assert_eq!(same.edit_toml_of("swarm.toml", &old).unwrap(), old);
    }

    #[test]
    fn edits_keep_comments_order_and_layout_of_a_hand_written_file() {
        let text = "# lab roster\nswarm = 3 # the lab's\n\n[[blimp]]\nmac = \"02:00:00:00:00:01\"   # taped on\nname = \"alpha\"\nid = 1\n\n# the spare\n[[blimp]]\nname = \"beta\"\nid = 2\nmac = \"02:00:00:00:00:02\"\n";
        let mut r = Roster::parse("lab.toml", text).unwrap();
        r.members[1].channel = 11;
        r.members.remove(0);
        r.add(member("gamma", 9)).unwrap();
        let new = r.edit_toml_of("lab.toml", text).unwrap();
        assert!(
            new.starts_with("# lab roster\nswarm = 3 # the lab's\n"),
            "{new}"
        );
        assert!(
            !new.contains("alpha"),
            "a member gone from the roster leaves the file: {new}"
        );
        assert!(new.contains("# the spare\n[[blimp]]\nname = \"beta\"\nid = 2\nmac = \"02:00:00:00:00:02\"\nchannel = 11\n"), "{new}");
        assert!(
            new.find("beta") < new.find("gamma"),
            "order kept, additions last: {new}"
        );
        assert_eq!(Roster::parse("lab.toml", &new).unwrap(), r);
    }

    #[test]
    fn names_are_written_as_toml_strings_and_the_next_start_reads_them() {
        // Characters the name rule allows but Rust's `{:?}` writes as `\u{..}`, which TOML
        // refuses ("too few unicode value digits"): a soft hyphen, a combining accent.
        let mut r = Roster::parse("swarm.toml", &shipped()).unwrap();
        for (name, id) in [("soft\u{ad}hy", 20), ("cafe\u{301}", 21), ("q\"t\\", 22)] {
            assert_eq!(check_name(name), Ok(()), "{name:?}");
            r.add(member(name, id)).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("swarm.toml");
        std::fs::write(&path, shipped()).unwrap();
        r.save(&path).unwrap();
        assert_eq!(Roster::load(&path).unwrap(), r);
        let fresh = dir.path().join("fresh.toml");
        r.save(&fresh).unwrap();
        assert_eq!(Roster::load(&fresh).unwrap(), r);
        // Control characters (refused in names) are escaped as TOML escapes them.
        let mut doc = toml_edit::DocumentMut::new();
        doc["s"] = toml_edit::value("bell\u{7}\ttab\u{1b}");
        #[derive(Deserialize)]
        struct S {
            s: String,
        }
        let back: S = toml::from_str(&doc.to_string()).unwrap();
        assert_eq!(back.s, "bell\u{7}\ttab\u{1b}");
    }

    #[test]
    fn a_roster_file_that_no_longer_parses_is_left_as_it_is() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("swarm.toml");
        let broken = "swarm = 1\n[[blimp]\nname = \"alpha\"\n";
        std::fs::write(&path, broken).unwrap();
        let r = Roster::parse("swarm.toml", ROSTER).unwrap();
        match r.save(&path).unwrap_err() {
            RosterError::Parse { line, .. } => assert_eq!(line, 2),
            e => panic!("{e}"),
        }
        assert_eq!(std::fs::read_to_string(&path).unwrap(), broken);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporary file left behind");
    }
}
