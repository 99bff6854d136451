//! `mochi param push|get|set|diff|list|revert`: parameter transactions through the station.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use mochi_api::methods::{
    self as m, ParamDiffParams, ParamGetParams, ParamPushParams, ParamRevertParams, ParamSetParams,
};
use mochi_api::{ClientError, Outcome, PushReport};

use crate::cmd_station::{connect, print_json, runtime};
use crate::out::outln;

/// Parameters of the blimps: push a profile, read, set, compare, list, revert.
#[derive(clap::Args, Debug)]
pub struct ParamArgs {
    /// API socket of the station (default: $MOCHI_SOCKET, else
    /// $XDG_RUNTIME_DIR/mochi/station.sock).
    #[arg(long, global = true, env = "MOCHI_SOCKET", value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub cmd: ParamCmd,
}

/// A parameter subcommand.
#[derive(clap::Subcommand, Debug)]
pub enum ParamCmd {
    /// Validate a profile, set it active, verify, commit to flash, confirm (per blimp).
    Push {
        /// Profile file (TOML, see config/params/).
        profile: PathBuf,
        /// Blimps: `all` or a comma list of names, ids or MACs.
        #[arg(long, default_value = "all")]
        blimps: String,
        /// Set and verify only; do not write flash.
        #[arg(long)]
        no_commit: bool,
    },
    /// Read parameters (active and stored banks).
    Get {
        /// Blimps.
        #[arg(long, default_value = "all")]
        blimps: String,
        /// Only these parameters.
        names: Vec<String>,
    },
    /// Set values (`name=value`), verify, and commit unless --no-commit.
    Set {
        /// Blimps.
        #[arg(long, default_value = "all")]
        blimps: String,
        /// Assignments `name=value`.
        #[arg(required = true)]
        values: Vec<String>,
        /// Do not write flash.
        #[arg(long)]
        no_commit: bool,
    },
    /// Compare blimps with a profile (or the defaults).
    Diff {
        /// Blimps.
        #[arg(long, default_value = "all")]
        blimps: String,
        /// Reference profile (default: the table's defaults).
        profile: Option<PathBuf>,
    },
    /// List the parameter table.
    List,
    /// Drop uncommitted changes (`stored`) or go back to factory values (`default`).
    Revert {
        /// Blimps.
        #[arg(long, default_value = "all")]
        blimps: String,
        /// `stored` or `default`.
        #[arg(long, default_value = "stored", value_parser = parse_revert)]
        to: m::RevertTo,
        /// With `--to default`: also commit.
        #[arg(long)]
        commit: bool,
    },
}

fn blimp_list(s: &str) -> Vec<String> {
    s.split(',')
        .map(|x| x.trim().to_string())
        .filter(|x| !x.is_empty())
        .collect()
}

fn parse_assignment(s: &str) -> anyhow::Result<(String, serde_json::Value)> {
    let (k, v) = s
        .split_once('=')
        .with_context(|| format!("{s:?}: expected name=value"))?;
    let v = v.trim();
    let val = match v {
        "true" => serde_json::Value::Bool(true),
        "false" => serde_json::Value::Bool(false),
        _ => serde_json::from_str::<serde_json::Value>(v)
            .with_context(|| format!("{s:?}: value is not a number or boolean"))?,
    };
    Ok((k.trim().to_string(), val))
}

/// `mochi param list`'s table: one row per parameter.
pub(crate) fn param_table(l: &[mochi_api::ParamInfo], width: Option<u16>) -> comfy_table::Table {
    let mut t = crate::table::new(
        &["id", "name", "type", "default", "min", "max", "unit", "doc"],
        &[0, 3, 4, 5],
        width,
    );
    let s = |v: &Option<serde_json::Value>| v.as_ref().map(|x| x.to_string()).unwrap_or_default();
    for p in l {
        t.add_row(vec![
            p.id.to_string(),
            p.name.clone(),
            p.ty.to_string(),
            p.default.to_string(),
            s(&p.min),
            s(&p.max),
            p.unit.clone(),
            p.doc.clone(),
        ]);
    }
    t
}

/// Print a per-blimp result table; true when every blimp succeeded.
pub(crate) fn print_report(rep: &PushReport) -> bool {
    let mut t = crate::table::new(
        &["blimp", "outcome", "stage", "attempts", "ms", "reason"],
        &[3, 4],
        None,
    );
    for r in &rep.results {
        let o = match r.outcome {
            Outcome::Committed => "committed",
            Outcome::Applied => "applied",
            Outcome::NotCommitted => "NOT COMMITTED",
            Outcome::Failed => "FAILED",
        };
        t.add_row(vec![
            r.blimp.clone(),
            o.to_string(),
            r.stage.clone(),
            r.attempts.to_string(),
            r.elapsed_ms.to_string(),
            r.reason.clone().unwrap_or_default(),
        ]);
    }
    crate::table::print(&t);
    let ok = rep.all_ok();
    let good = rep
        .results
        .iter()
        .filter(|r| matches!(r.outcome, Outcome::Committed | Outcome::Applied))
        .count();
    outln!("{good} of {} blimps ok", rep.results.len());
    ok
}

fn parse_revert(s: &str) -> Result<m::RevertTo, String> {
    serde_json::from_value(serde_json::Value::from(s))
        .map_err(|_| format!("{s:?}: stored or default"))
}

fn rpc_exit(e: ClientError) -> anyhow::Error {
    anyhow::Error::new(e)
}

/// `mochi param …`.
pub fn run(args: ParamArgs) -> anyhow::Result<ExitCode> {
    let rt = runtime()?;
    rt.block_on(async move {
        let (c, mut notes) = connect(args.socket.as_deref(), "mochi-param").await?;
        match args.cmd {
            ParamCmd::Push { profile, blimps, no_commit } => {
                let text = std::fs::read_to_string(&profile).with_context(|| format!("cannot read {}", profile.display()))?;
                let p = ParamPushParams {
                    blimps: blimp_list(&blimps),
                    profile: text,
                    path: Some(profile.display().to_string()),
                    commit: !no_commit,
                };
                let bar = if args.json {
                    indicatif::ProgressBar::hidden()
                } else {
                    let b = indicatif::ProgressBar::new(0);
                    if let Ok(st) = indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} blimps {msg}") {
                        b.set_style(st);
                    }
                    b
                };
                let call = c.call::<m::ParamPush>(&p);
                tokio::pin!(call);
                let rep = loop {
                    tokio::select! {
                        r = &mut call => break r,
                        n = notes.recv() => {
                            if let Some(n) = n
                                && n.method == mochi_api::methods::notify::PARAM_PROGRESS
                                && let Ok(pp) = serde_json::from_value::<mochi_api::PushProgress>(n.params)
                            {
                                bar.set_length(pp.total as u64);
                                bar.set_position(pp.done as u64);
                                let values = match (pp.values_done, pp.values_total) {
                                    (Some(d), Some(t)) => format!(" {d}/{t} parameters"),
                                    _ => String::new(),
                                };
                                bar.set_message(format!("{}: {}{values}", pp.blimp, pp.stage));
                            }
                        }
                        _ = tokio::time::sleep(Duration::from_millis(100)) => bar.tick(),
                    }
                };
                bar.finish_and_clear();
                let rep = match rep {
                    Ok(r) => r,
                    Err(ClientError::Rpc(e)) if e.code == mochi_api::codes::BAD_PROFILE => {
                        eprintln!("{}", e.message);
                        return Ok(ExitCode::from(2));
                    }
                    Err(e) => return Err(rpc_exit(e)),
                };
                let ok = if args.json { print_json(&rep)?; rep.all_ok() } else { print_report(&rep) };
                Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
            }
            ParamCmd::Set { blimps, values, no_commit } => {
                let mut map = serde_json::Map::new();
                for v in &values {
                    let (k, val) = parse_assignment(v)?;
                    map.insert(k, val);
                }
                let p = ParamSetParams { blimps: blimp_list(&blimps), values: map, commit: !no_commit };
                let rep = match c.call::<m::ParamSet>(&p).await {
                    Ok(r) => r,
                    Err(ClientError::Rpc(e)) if e.code == mochi_api::codes::BAD_PROFILE => {
                        eprintln!("{}", e.message);
                        return Ok(ExitCode::from(2));
                    }
                    Err(e) => return Err(rpc_exit(e)),
                };
                let ok = if args.json { print_json(&rep)?; rep.all_ok() } else { print_report(&rep) };
                Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
            }
            ParamCmd::Get { blimps, names } => {
                let p = ParamGetParams { blimps: blimp_list(&blimps), names: if names.is_empty() { None } else { Some(names) } };
                let got = c.call::<m::ParamGet>(&p).await?;
                if args.json {
                    print_json(&got)?;
                } else {
                    for b in &got {
                        outln!("== {}{}", b.blimp, b.error.as_ref().map(|e| format!("  (error: {e})")).unwrap_or_default());
                        let mut t = crate::table::new(&["name", "active", "stored", "default"], &[1, 2, 3], None);
                        for e in &b.entries {
                            let s = |v: &Option<serde_json::Value>| v.as_ref().map(|x| x.to_string()).unwrap_or_else(|| "?".into());
                            t.add_row(vec![e.name.clone(), s(&e.active), s(&e.stored), e.default.to_string()]);
                        }
                        crate::table::print(&t);
                    }
                }
                let failed = got.iter().any(|b| b.error.is_some());
                Ok(if failed { ExitCode::FAILURE } else { ExitCode::SUCCESS })
            }
            ParamCmd::Diff { blimps, profile } => {
                let (profile, path) = match &profile {
                    Some(p) => (Some(std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?), Some(p.display().to_string())),
                    None => (None, None),
                };
                let d = c.call::<m::ParamDiff>(&ParamDiffParams { blimps: blimp_list(&blimps), profile, path }).await?;
                if args.json {
                    print_json(&d)?;
                } else if d.is_empty() {
                    outln!("no differences");
                } else {
                    let mut t = crate::table::new(&["blimp", "name", "expected", "active", "stored"], &[2, 3, 4], None);
                    for x in &d {
                        let s = |v: &Option<serde_json::Value>| v.as_ref().map(|x| x.to_string()).unwrap_or_else(|| "?".into());
                        t.add_row(vec![x.blimp.clone(), x.name.clone(), x.expected.to_string(), s(&x.active), s(&x.stored)]);
                    }
                    crate::table::print(&t);
                }
                Ok(if d.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
            }
            ParamCmd::List => {
                let l = c.call::<m::ParamList>(&m::NoParams {}).await?;
                if args.json {
                    print_json(&l)?;
                } else {
                    crate::table::print(&param_table(&l, None));
                }
                Ok(ExitCode::SUCCESS)
            }
            ParamCmd::Revert { blimps, to, commit } => {
                let rep = c.call::<m::ParamRevert>(&ParamRevertParams { blimps: blimp_list(&blimps), to, commit }).await?;
                let ok = if args.json { print_json(&rep)?; rep.all_ok() } else { print_report(&rep) };
                Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
            }
        }
    })
}
