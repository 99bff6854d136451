//! # mochi — the one binary of mochi
//!
//! Wires the station, the console, the digital twin and the tools into one command line.
//! This crate depends on every host crate; nothing depends on it. It holds no protocol or
//! flight logic of its own: each subcommand parses its arguments and calls a library.

mod cmd_colors;
mod cmd_decode;
mod cmd_keygen;
mod cmd_sim;

use clap::{Parser, Subcommand};

/// mochi: ground station, console and digital twin for a swarm of indoor robotic blimps.
#[derive(Parser, Debug)]
#[command(name = "mochi", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Create the swarm key file (32 random bytes, hex, mode 0600).
    Keygen(cmd_keygen::KeygenArgs),
    /// Decode a captured serial byte stream and print each frame (or each error), one per line.
    Decode(cmd_decode::DecodeArgs),
    /// Colour families for the balloon detector: train from labelled images, show, sample.
    Colors(cmd_colors::ColorsArgs),
    /// The digital twin: simulated blimps behind simulated dongles on pseudo-terminals.
    Sim(cmd_sim::SimArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Keygen(a) => cmd_keygen::run(a),
        Command::Decode(a) => cmd_decode::run(a),
        Command::Sim(a) => cmd_sim::run(a).map(|()| std::process::ExitCode::SUCCESS),
        Command::Colors(a) => cmd_colors::run(a).map(|()| std::process::ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mochi: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
