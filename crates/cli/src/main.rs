//! # mochi — the one binary of mochi
//!
//! Wires the station, the console, the digital twin and the tools into one command line.
//! This crate depends on every host crate; nothing depends on it. It holds no protocol or
//! flight logic of its own: each subcommand parses its arguments and calls a library.

mod cmd_blimp;
mod cmd_colors;
mod cmd_console;
mod cmd_decode;
mod cmd_experiment;
mod cmd_keygen;
mod cmd_param;
mod cmd_provision;
mod cmd_replay;
mod cmd_roster;
mod cmd_sim;
mod cmd_station;
mod out;
mod scene;

use clap::{Parser, Subcommand};

/// mochi: ground station, console and digital twin for a swarm of indoor robotic blimps.
#[derive(Parser, Debug)]
#[command(name = "mochi", version, propagate_version = true)]
struct Cli {
    /// What to do; without one, `mochi` opens the console on an embedded simulated swarm of 8
    /// blimps (the same as `mochi console --sim 8`).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The operator console: the swarm at a glance, one-key Manual, driving, parameters.
    Console(cmd_console::ConsoleArgs),
    /// Run the station daemon: links to dongles (or the twin), swarm state, local API.
    Station(cmd_station::StationArgs),
    /// Parameters: push a profile, get, set, diff, list, revert (through a running station).
    Param(cmd_param::ParamArgs),
    /// The roster (config/swarm.toml): list, adopt an unknown blimp.
    Roster(cmd_roster::RosterArgs),
    /// One blimp: status, mode, stop, land, service commands (through a running station).
    Blimp(cmd_blimp::BlimpArgs),
    /// Write the swarm key, radio id and name into a blimp's flash over its USB port.
    Provision(cmd_provision::ProvisionArgs),
    /// Create the swarm key file (32 random bytes, hex, mode 0600).
    Keygen(cmd_keygen::KeygenArgs),
    /// Decode a captured serial byte stream and print each frame (or each error), one per line.
    Decode(cmd_decode::DecodeArgs),
    /// Colour families for the balloon detector: train from labelled images, show, sample.
    Colors(cmd_colors::ColorsArgs),
    /// The digital twin: simulated blimps behind simulated dongles on pseudo-terminals.
    Sim(cmd_sim::SimArgs),
    /// Replay a recording in the console: pause, speed 0.1-64x, seek; never transmits.
    Replay(cmd_replay::ReplayArgs),
    /// Export a recording as CSV files, one per blimp and channel.
    Export(cmd_replay::ExportArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let command = cli.command.unwrap_or_else(|| {
        Command::Console(cmd_console::ConsoleArgs {
            sim: Some(8),
            ..Default::default()
        })
    });
    let result = match command {
        Command::Console(a) => cmd_console::run(a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Station(a) => cmd_station::run(a),
        Command::Param(a) => cmd_param::run(a),
        Command::Roster(a) => cmd_roster::run(a),
        Command::Blimp(a) => cmd_blimp::run(a),
        Command::Provision(a) => cmd_provision::run(a),
        Command::Keygen(a) => cmd_keygen::run(a),
        Command::Decode(a) => cmd_decode::run(a),
        Command::Sim(a) => cmd_sim::run(a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Colors(a) => cmd_colors::run(a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Replay(a) => cmd_replay::run_replay(a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Export(a) => cmd_replay::run_export(a).map(|()| std::process::ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mochi: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
