//! `mochi roster list|add`: the station's roster; `add` adopts a heard unknown blimp.

use std::path::PathBuf;
use std::process::ExitCode;

use mochi_api::methods as m;

use crate::cmd_station::{connect, print_json, runtime};
use crate::out::outln;

/// The swarm roster (who is who).
#[derive(clap::Args, Debug)]
pub struct RosterArgs {
    /// API socket of the station (default: $MOCHI_SOCKET, else
    /// $XDG_RUNTIME_DIR/mochi/station.sock).
    #[arg(long, global = true, env = "MOCHI_SOCKET", value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Print JSON.
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub cmd: RosterCmd,
}

/// A roster subcommand.
#[derive(clap::Subcommand, Debug)]
pub enum RosterCmd {
    /// List the roster, and blimps heard that are not in it.
    List,
    /// Adopt a heard blimp: give it a free radio id and a name; the station saves the roster.
    Add {
        /// Its MAC (as `mochi roster list` shows it).
        mac: String,
        /// Name (default blimp-<id>): up to 15 bytes, printable, no spaces, `,` or `/`; not
        /// `all`, a number or a MAC.
        #[arg(long, value_parser = parse_name)]
        name: Option<String>,
    },
}

/// `--name`: the roster's rule for names (the station applies it too).
fn parse_name(s: &str) -> Result<String, String> {
    mochi_station::config::check_name(s).map(|()| s.to_string())
}

/// `mochi roster …`.
pub fn run(args: RosterArgs) -> anyhow::Result<ExitCode> {
    runtime()?.block_on(async move {
        let (c, _n) = connect(args.socket.as_deref(), "mochi-roster").await?;
        match args.cmd {
            RosterCmd::List => {
                let r = c.call::<m::RosterList>(&m::NoParams {}).await?;
                let snap = c.call::<m::Snapshot>(&m::NoParams {}).await?;
                let unknown: Vec<_> = snap.blimps.iter().filter(|b| !b.known).collect();
                if args.json {
                    print_json(&serde_json::json!({ "roster": r, "unknown": unknown.iter().map(|b| &b.mac).collect::<Vec<_>>() }))?;
                } else {
                    let mut t = crate::table::new(&["name", "id", "mac", "channel", ""], &[1, 3], None);
                    for m in &r {
                        t.add_row(vec![m.name.clone(), m.id.to_string(), m.mac.clone(), m.channel.to_string(), String::new()]);
                    }
                    for b in unknown {
                        t.add_row(vec!["?".to_string(), "?".into(), b.mac.clone(), "?".into(), format!("(unknown: `mochi roster add {}`)", b.mac)]);
                    }
                    crate::table::print(&t);
                }
            }
            RosterCmd::Add { mac, name } => {
                let e = c.call::<m::RosterAdd>(&m::RosterAddParams { mac, name }).await?;
                if args.json {
                    print_json(&e)?;
                } else {
                    outln!("adopted {} as {} (radio id {}, channel {})", e.mac, e.name, e.id, e.channel);
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    })
}
