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
mod table;
mod twin_station;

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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// The clap error for `args`, or a panic when they parse.
    fn refused(args: &[&str]) -> String {
        let mut all = vec!["mochi"];
        all.extend_from_slice(args);
        match Cli::try_parse_from(&all) {
            Ok(c) => panic!("{args:?} accepted: {c:?}"),
            Err(e) => e.to_string(),
        }
    }

    fn accepted(args: &[&str]) -> Cli {
        let mut all = vec!["mochi"];
        all.extend_from_slice(args);
        Cli::try_parse_from(&all).unwrap_or_else(|e| panic!("{args:?}: {e}"))
    }

    #[test]
    fn the_twins_speed_must_be_finite_positive_and_at_most_the_maximum() {
        for bad in ["inf", "1e6", "0", "-1", "nan", "101", "fast"] {
            let e = refused(&["station", "--sim", "2", "--speed", bad]);
            assert!(e.contains("--speed"), "{bad}: {e}");
            assert!(!e.contains("panicked"), "{bad}: {e}");
            refused(&["sim", "--speed", bad]);
        }
        assert!(refused(&["station", "--sim", "2", "--speed", "nan"]).contains("NaN"));
        // Positive control: the ends of the range.
        for ok in ["0.01", "1", "100"] {
            match accepted(&["station", "--sim", "2", "--speed", ok]).command {
                Some(Command::Station(a)) => assert_eq!(a.speed, ok.parse::<f64>().unwrap()),
                other => panic!("{other:?}"),
            }
        }
        // Counts: blimps 1-254, dongles 1-13 (no longer clamped silently).
        refused(&["station", "--sim", "0"]);
        refused(&["station", "--sim", "255"]);
        refused(&["station", "--fake", "0"]);
        refused(&["station", "--sim", "2", "--dongles", "0"]);
        refused(&["station", "--sim", "2", "--dongles", "14"]);
        accepted(&["station", "--sim", "254", "--dongles", "13"]);
    }

    #[test]
    fn manual_holds_are_finite_and_bounded_and_nan_is_named() {
        for bad in ["inf", "1e30", "nan", "-1", "601"] {
            let e = refused(&["blimp", "manual", "b1", "--seconds", bad]);
            assert!(e.contains("--seconds"), "{bad}: {e}");
        }
        let e = refused(&["blimp", "manual", "b1", "--height", "nan"]);
        assert!(e.contains("NaN"), "{e}");
        assert!(!e.contains("null"), "{e}");
        refused(&["blimp", "manual", "b1", "--height", "inf"]);
        refused(&["blimp", "manual", "b1", "--yaw", "nan"]);
        refused(&["blimp", "manual", "b1", "--forward", "5"]);
        refused(&["blimp", "manual", "b1", "--forward", "nan"]);
        // Positive control.
        match accepted(&[
            "blimp",
            "manual",
            "b1",
            "--seconds",
            "600",
            "--height",
            "1.5",
            "--yaw",
            "-3",
            "--forward",
            "-1",
        ])
        .command
        {
            Some(Command::Blimp(b)) => match b.cmd {
                cmd_blimp::BlimpCmd::Manual {
                    seconds,
                    height,
                    yaw,
                    forward,
                    ..
                } => {
                    assert_eq!(
                        (seconds, height, yaw, forward),
                        (600.0, Some(1.5), Some(-3.0), -1.0)
                    )
                }
                other => panic!("{other:?}"),
            },
            other => panic!("{other:?}"),
        }
        accepted(&["blimp", "manual", "b1", "--seconds", "0"]);
    }

    #[test]
    fn roster_names_follow_the_rosters_rule() {
        for bad in ["all", "3", "a,b", "bell\u{7}", "a b"] {
            let e = refused(&["roster", "add", "02:00:00:00:00:09", "--name", bad]);
            assert!(e.contains("--name"), "{bad}: {e}");
        }
        accepted(&["roster", "add", "02:00:00:00:00:09", "--name", "mochi-09"]);
    }

    #[test]
    fn damaged_recordings_are_accepted_only_when_asked() {
        accepted(&["replay", "x.mcap", "--allow-damaged"]);
        accepted(&["export", "x.mcap", "--csv", "out", "--allow-damaged"]);
        accepted(&["station", "--replay", "x.mcap", "--allow-damaged"]);
        refused(&["station", "--allow-damaged"]);
    }
}
