//! `mochi keygen`: create the swarm key file.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

/// Arguments of `mochi keygen`.
#[derive(clap::Args, Debug)]
pub struct KeygenArgs {
    /// Where to write the key [default: $XDG_CONFIG_HOME/mochi/swarm.key].
    #[arg(long, value_name = "FILE")]
    pub key: Option<PathBuf>,
    /// Replace an existing key (every blimp must then be provisioned again).
    #[arg(long)]
    pub force: bool,
}

/// Runs `mochi keygen`.
pub fn run(args: KeygenArgs) -> anyhow::Result<ExitCode> {
    let path = match args.key {
        Some(p) => p,
        None => mochi_link::keyfile::default_path()?,
    };
    mochi_link::keyfile::generate(&path, args.force)
        .with_context(|| format!("creating {}", path.display()))?;
    println!("wrote a new swarm key to {} (mode 0600)", path.display());
    println!("provision each blimp with it: mochi provision --port /dev/ttyACM0 --name <blimp>");
    Ok(ExitCode::SUCCESS)
}
