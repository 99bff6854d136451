//! Exporting recordings as CSV: one file per blimp and channel.
//!
//! [`export_csv`] writes `<blimp>_<kind>.csv` for every per-blimp JSON topic
//! (`/blimp/<blimp>/<kind>`, e.g. `mochi-01_telemetry.csv`) and `mochi_<name>.csv` for the
//! station's JSON topics `/mochi/link`, `/mochi/commands` and `/mochi/events` (the swarm
//! snapshots and the raw frames are not tabular and are left out). Each file has a header row;
//! the first column is `t_s`, the log time in seconds since the start of the recording (µs
//! resolution); then one column per JSON field, nested objects and arrays flattened with dots
//! (`pos.x`, `motors.0`). Columns appear in the order they are first met (fields of an object
//! in name order), so the same recording always gives the same columns. A field missing from
//! a message leaves its cell empty; strings are quoted when they need it.
//!
//! The file is read twice (once for the columns, once for the rows): memory stays flat
//! whatever the length of the recording. Damaged chunks are skipped (the rest is exported)
//! and listed in [`ExportReport::damaged`], as [`Recording::damage`] has them.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::Value;
use thiserror::Error;

use crate::read::{Damage, ReadError, Recording};
use crate::topics;

/// Why an export failed.
#[derive(Debug, Error)]
pub enum ExportError {
    /// The recording could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A CSV file could not be written.
    #[error("{path}: {cause}")]
    Write {
        /// The file.
        path: String,
        /// Cause.
        cause: std::io::Error,
    },
}

/// One CSV file written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportedFile {
    /// Its path.
    pub path: PathBuf,
    /// The topic it comes from.
    pub topic: String,
    /// Data rows (without the header).
    pub rows: u64,
    /// Its columns, `t_s` first.
    pub columns: Vec<String>,
}

/// What an export did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ExportReport {
    /// Files written, in name order.
    pub files: Vec<ExportedFile>,
    /// Messages that were not valid JSON (skipped).
    pub skipped: u64,
    /// For a recording that was never finished: where its readable part ends.
    pub torn: Option<String>,
    /// Damaged parts of the recording, skipped (their messages are missing).
    pub damaged: Vec<Damage>,
}

/// A message, `None` for one lost in a damaged chunk (noted by the recording), or the error
/// that stops the export.
fn readable(
    m: Result<crate::read::Message, ReadError>,
) -> Result<Option<crate::read::Message>, ReadError> {
    match m {
        Ok(m) => Ok(Some(m)),
        Err(ReadError::Damaged { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Progress of an export, for a progress bar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// 1: finding the columns, 2: writing the rows.
    pub pass: u8,
    /// Log time reached, ns since the start of the recording.
    pub done_ns: u64,
    /// Length of the recording, ns.
    pub total_ns: u64,
}

/// Reports the progress of one pass about every 1 % of the recording.
struct Ticker {
    pass: u8,
    next_ns: u64,
    step_ns: u64,
    total_ns: u64,
}

impl Ticker {
    fn new(pass: u8, total_ns: u64) -> Self {
        Self {
            pass,
            next_ns: 0,
            step_ns: (total_ns / 100).max(1),
            total_ns,
        }
    }

    /// The pass reached `done_ns`: report it when a step has passed since the last report.
    fn at(&mut self, done_ns: u64, progress: &mut dyn FnMut(Progress)) {
        if done_ns >= self.next_ns {
            progress(Progress {
                pass: self.pass,
                done_ns,
                total_ns: self.total_ns,
            });
            self.next_ns = done_ns + self.step_ns;
        }
    }
}

/// The CSV file name (without the folder) of a topic, `None` when it is not exported.
pub fn csv_name(topic: &str) -> Option<String> {
    if let Some((blimp, kind)) = topics::parse_blimp_topic(topic) {
        // The camera image is the camera grid again, as pixels: not tabular.
        if kind == topics::BLIMP_CAMERA_IMAGE {
            return None;
        }
        return Some(format!("{blimp}_{kind}.csv"));
    }
    match topic {
        topics::LINK | topics::COMMANDS | topics::EVENTS => {
            let name = topic.trim_start_matches("/mochi/");
            Some(format!("mochi_{name}.csv"))
        }
        _ => None,
    }
}

/// The columns of `mochi_commands.csv`, in order: the command audit as recorded, `params`
/// and `result` as compact JSON (a recording made before the audit held the params as text:
/// that text).
pub const COMMAND_COLUMNS: [&str; 9] = [
    "id",
    "phase",
    "client",
    "client_name",
    "method",
    "params",
    "ok",
    "result",
    "error",
];

/// The `(column, cell)` pairs of one message of `topic`: the command audit's fixed columns,
/// else `v` flattened.
fn cells_of(topic: &str, v: &Value, out: &mut Vec<(String, String)>) {
    if topic != topics::COMMANDS {
        let from = out.len();
        flatten("", v, out);
        if topics::parse_blimp_topic(topic).is_some_and(|(_, k)| k == topics::BLIMP_TELEMETRY) {
            for cell in &mut out[from..] {
                telemetry_cell(cell);
            }
        }
        return;
    }
    for k in COMMAND_COLUMNS {
        let cell = match v.get(k) {
            None | Some(Value::Null) => String::new(),
            Some(Value::String(s)) => csv_cell(s),
            Some(x) => csv_cell(&x.to_string()),
        };
        out.push((k.to_string(), cell));
    }
}

/// Telemetry in the units the console and the CLI show: heights named for their reference
/// (metres above the blimp's launch point, where its barometer was zeroed), angles in
/// degrees (the blimp sends radians).
pub fn telemetry_cell(cell: &mut (String, String)) {
    let (name, value) = cell;
    let renamed = match name.as_str() {
        "height" => Some("h_above_launch_m".to_string()),
        "height_sp" => Some("h_sp_above_launch_m".to_string()),
        _ => None,
    };
    if let Some(r) = renamed {
        *name = r;
        return;
    }
    let angle = match name.as_str() {
        "roll" | "pitch" | "yaw" | "yaw_sp" => Some(format!("{name}_deg")),
        "yaw_rate" => Some("yaw_rate_deg_s".to_string()),
        n => n.strip_prefix("servos.").map(|i| format!("servo_deg.{i}")),
    };
    if let Some(a) = angle {
        *name = a;
        if let Ok(rad) = value.parse::<f64>() {
            // Four decimals of a degree: finer than any sensor the blimp carries.
            *value = format!("{}", (rad.to_degrees() * 1e4).round() / 1e4);
        }
    }
}

/// Flattens `v` into `(column, cell)` pairs under `prefix`.
pub fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                flatten(&key(k), x, out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&key(&i.to_string()), x, out);
            }
        }
        Value::Null => out.push((prefix.to_string(), String::new())),
        Value::Bool(b) => out.push((prefix.to_string(), b.to_string())),
        Value::Number(n) => out.push((prefix.to_string(), n.to_string())),
        Value::String(s) => out.push((prefix.to_string(), csv_cell(s))),
    }
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break.
pub fn csv_cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

struct Table {
    topic: String,
    path: PathBuf,
    columns: Vec<String>,
    index: HashMap<String, usize>,
    rows: u64,
    out: Option<BufWriter<File>>,
}

/// Writes the CSV files of `recording` into `dir` (created if missing); `progress` is called
/// now and then (about every 1 % of the recording).
pub fn export_csv(
    recording: &Path,
    dir: &Path,
    progress: &mut dyn FnMut(Progress),
) -> Result<ExportReport, ExportError> {
    let mut rec = Recording::open(recording)?;
    let werr = |path: &Path, cause| ExportError::Write {
        path: path.display().to_string(),
        cause,
    };
    std::fs::create_dir_all(dir).map_err(|e| werr(dir, e))?;
    let start = rec.start_ns();
    let total = rec.duration_ns();
    let mut tables: BTreeMap<u16, Table> = BTreeMap::new();
    let mut skipped = 0u64;
    let mut cells = Vec::new();
    // Pass 1: the columns of every table.
    {
        let mut ticker = Ticker::new(1, total);
        let mut it = rec.messages_from(0);
        while let Some(m) = it.next() {
            let Some(m) = readable(m)? else {
                continue;
            };
            let done = m.log_time.saturating_sub(start);
            ticker.at(done, progress);
            if let std::collections::btree_map::Entry::Vacant(slot) = tables.entry(m.channel) {
                let Some(c) = it.recording().channel(m.channel) else {
                    continue;
                };
                if c.message_encoding != topics::ENCODING_JSON {
                    continue;
                }
                let Some(name) = csv_name(&c.topic) else {
                    continue;
                };
                slot.insert(Table {
                    topic: c.topic.clone(),
                    path: dir.join(name),
                    columns: vec!["t_s".into()],
                    index: HashMap::new(),
                    rows: 0,
                    out: None,
                });
            }
            let Some(t) = tables.get_mut(&m.channel) else {
                continue;
            };
            let Ok(v) = serde_json::from_slice::<Value>(&m.data) else {
                skipped += 1;
                continue;
            };
            cells.clear();
            cells_of(&t.topic, &v, &mut cells);
            for (k, _) in cells.drain(..) {
                if let std::collections::hash_map::Entry::Vacant(e) = t.index.entry(k) {
                    t.columns.push(e.key().clone());
                    e.insert(t.columns.len() - 1);
                }
            }
        }
    }
    for t in tables.values_mut() {
        let f = File::create(&t.path).map_err(|e| werr(&t.path, e))?;
        let mut w = BufWriter::new(f);
        let header: Vec<String> = t.columns.iter().map(|c| csv_cell(c)).collect();
        writeln!(w, "{}", header.join(",")).map_err(|e| werr(&t.path, e))?;
        t.out = Some(w);
    }
    // Pass 2: the rows.
    {
        let mut ticker = Ticker::new(2, total);
        let mut row: Vec<String> = Vec::new();
        let wanted: Vec<u16> = tables.keys().copied().collect();
        for m in rec.messages_from(0).only(wanted) {
            let Some(m) = readable(m)? else {
                continue;
            };
            let done = m.log_time.saturating_sub(start);
            ticker.at(done, progress);
            let Some(t) = tables.get_mut(&m.channel) else {
                continue;
            };
            let Ok(v) = serde_json::from_slice::<Value>(&m.data) else {
                continue;
            };
            cells.clear();
            cells_of(&t.topic, &v, &mut cells);
            row.clear();
            row.resize(t.columns.len(), String::new());
            row[0] = format!("{:.6}", done as f64 / 1e9);
            for (k, cell) in cells.drain(..) {
                if let Some(&i) = t.index.get(&k) {
                    row[i] = cell;
                }
            }
            if let Some(w) = t.out.as_mut() {
                writeln!(w, "{}", row.join(",")).map_err(|e| werr(&t.path, e))?;
            }
            t.rows += 1;
        }
    }
    let mut files = Vec::new();
    for t in tables.into_values() {
        if let Some(mut w) = t.out {
            w.flush().map_err(|e| werr(&t.path, e))?;
        }
        files.push(ExportedFile {
            path: t.path,
            topic: t.topic,
            rows: t.rows,
            columns: t.columns,
        });
    }
    files.sort_by(|a, b| a.path.cmp(&b.path));
    progress(Progress {
        pass: 2,
        done_ns: total,
        total_ns: total,
    });
    Ok(ExportReport {
        files,
        skipped,
        torn: rec.torn().map(str::to_string),
        damaged: rec.damage().to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn write(path: &Path) {
        let f = File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new().create(f).unwrap();
        let none = BTreeMap::new();
        let s = w
            .add_schema("mochi.Telemetry", "jsonschema", b"{}")
            .unwrap();
        let tel = w
            .add_channel(s, "/blimp/mochi-01/telemetry", "json", &none)
            .unwrap();
        let tel2 = w
            .add_channel(s, "/blimp/mochi-02/telemetry", "json", &none)
            .unwrap();
        let hb = w
            .add_channel(s, "/blimp/mochi-01/heartbeat", "json", &none)
            .unwrap();
        let frames = w
            .add_channel(0, "/mochi/frames", "mochi.frame.v1", &none)
            .unwrap();
        let ev = w.add_channel(0, "/mochi/events", "json", &none).unwrap();
        let t0 = 1_000_000_000_000u64;
        let mut put = |ch: u16, k: u64, data: String| {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: k as u32,
                    log_time: t0 + k * 100_000_000,
                    publish_time: 0,
                },
                data.as_bytes(),
            )
            .unwrap();
        };
        for k in 0..20u64 {
            put(
                tel,
                k,
                format!(
                    r#"{{"height":{}.5,"pos":{{"x":1,"y":2}},"motors":[0.1,0.2],"yaw":-1.5707963}}"#,
                    k
                ),
            );
            if k % 2 == 0 {
                put(tel2, k, r#"{"height":1}"#.into());
            }
            if k % 5 == 0 {
                // A field that appears late: a new column, empty in the earlier rows.
                let extra = if k >= 10 { r#","note":"a, \"b\"""# } else { "" };
                put(hb, k, format!(r#"{{"mode":"auto"{extra}}}"#));
            }
            put(frames, k, "\u{1}raw".into());
        }
        put(ev, 3, r#"{"level":2,"message":"hello"}"#.into());
        w.finish().unwrap();
    }

    #[test]
    fn the_command_audit_exports_its_own_columns_for_old_and_new_recordings() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("c.mcap");
        {
            let f = File::create(&p).unwrap();
            let mut w = mcap::WriteOptions::new().create(f).unwrap();
            let ch = w
                .add_channel(0, topics::COMMANDS, "json", &BTreeMap::new())
                .unwrap();
            let msgs = [
                // As recorded before the audit was taken at the API edge: Rust text.
                r#"{"id":1,"client":2,"client_name":"c","phase":"request","method":"Stop","params":"Stop { blimp: \"all\" }"}"#,
                // At the API edge: the method and the params JSON the client sent.
                r#"{"id":2,"client":2,"client_name":"c","phase":"request","method":"blimp.stop","params":{"blimp":"all"}}"#,
                r#"{"id":2,"client":2,"client_name":"c","phase":"result","method":"blimp.stop","ok":true,"result":[{"blimp":"b1"}],"error":null}"#,
            ];
            for (k, m) in msgs.iter().enumerate() {
                let header = mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: k as u32,
                    log_time: 1_000_000_000 + k as u64,
                    publish_time: 0,
                };
                w.write_to_known_channel(&header, m.as_bytes()).unwrap();
            }
            w.finish().unwrap();
        }
        let out = d.path().join("csv");
        export_csv(&p, &out, &mut |_| {}).unwrap();
        let csv = std::fs::read_to_string(out.join("mochi_commands.csv")).unwrap();
        let lines: Vec<_> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "t_s,id,phase,client,client_name,method,params,ok,result,error"
        );
        assert!(
            lines[1].contains(r#",Stop,"Stop { blimp: ""all"" }","#),
            "{}",
            lines[1]
        );
        assert!(
            lines[2].contains(r#",blimp.stop,"{""blimp"":""all""}","#),
            "{}",
            lines[2]
        );
        assert!(
            lines[3].contains(r#",true,"[{""blimp"":""b1""}]","#),
            "{}",
            lines[3]
        );
    }

    #[test]
    fn one_csv_per_blimp_and_channel_with_flattened_columns() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("r.mcap");
        write(&p);
        let out = d.path().join("csv");
        let mut calls = 0;
        let r = export_csv(&p, &out, &mut |_| calls += 1).unwrap();
        assert!(calls >= 2);
        let names: Vec<_> = r
            .files
            .iter()
            .map(|f| f.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            names,
            [
                "mochi-01_heartbeat.csv",
                "mochi-01_telemetry.csv",
                "mochi-02_telemetry.csv",
                "mochi_events.csv"
            ]
        );
        let rows: Vec<_> = r.files.iter().map(|f| f.rows).collect();
        assert_eq!(rows, [4, 20, 10, 1]);
        let tel = std::fs::read_to_string(out.join("mochi-01_telemetry.csv")).unwrap();
        let lines: Vec<_> = tel.lines().collect();
        assert_eq!(lines.len(), 21);
        // Heights named for their reference, yaw in degrees (recorded in radians).
        assert_eq!(
            lines[0],
            "t_s,h_above_launch_m,motors.0,motors.1,pos.x,pos.y,yaw_deg"
        );
        assert_eq!(lines[1], "0.000000,0.5,0.1,0.2,1,2,-90");
        assert_eq!(lines[20], "1.900000,19.5,0.1,0.2,1,2,-90");
        let hb = std::fs::read_to_string(out.join("mochi-01_heartbeat.csv")).unwrap();
        let lines: Vec<_> = hb.lines().collect();
        assert_eq!(lines[0], "t_s,mode,note");
        assert_eq!(lines[1], "0.000000,auto,");
        assert_eq!(lines[3], r#"1.000000,auto,"a, ""b""""#);
        // The same file exports to the same bytes.
        let again = export_csv(&p, &d.path().join("csv2"), &mut |_| {}).unwrap();
        assert_eq!(again.files.len(), 4);
        let tel2 = std::fs::read_to_string(d.path().join("csv2/mochi-01_telemetry.csv")).unwrap();
        assert_eq!(tel, tel2);
    }

    #[test]
    fn names_of_exported_topics() {
        assert_eq!(
            csv_name("/blimp/mochi-01/telemetry").as_deref(),
            Some("mochi-01_telemetry.csv")
        );
        assert_eq!(
            csv_name("/mochi/commands").as_deref(),
            Some("mochi_commands.csv")
        );
        assert_eq!(csv_name("/mochi/snapshot"), None);
        assert_eq!(csv_name("/mochi/frames"), None);
        assert_eq!(csv_name("/blimp/mochi-01/camera_image"), None);
        assert_eq!(csv_name(topics::SCENE), None);
    }

    #[test]
    fn a_missing_recording_is_an_error_naming_it() {
        let d = tempfile::tempdir().unwrap();
        let e = export_csv(&d.path().join("nope.mcap"), d.path(), &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("nope.mcap"), "{e}");
    }
}
