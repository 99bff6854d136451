//! `mochi provision --port /dev/ttyACM0 --name b07`: writes the swarm key, swarm id, radio id
//! and name into a blimp's flash over its own USB serial.
//!
//! The radio id and swarm id come from the roster entry `--name`, the key from the key file
//! (refused when others can read it). The blimp is asked for its `Hello` first: its MAC must
//! be the roster entry's, so a key is never written into the wrong blimp. Then one
//! `Provision` frame goes out and the blimp's `ProvisionResult` (stored and read back, or why
//! not) is printed. This is the only path a swarm key takes to a blimp: the firmware refuses
//! a `Provision` from the radio.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, bail};
use mochi_link::UsbLink;
use mochi_link::framed::Incoming;
use mochi_link::keyfile;
use mochi_proto::auth::Key;
use mochi_proto::ids::Mac;
use mochi_proto::usb::{
    BlimpHello, BlimpUsbToHost, HostToBlimpUsb, MAX_NAME, Provision, ProvisionCode,
};
use mochi_station::config::Roster;

use crate::cmd_station::runtime;

/// Provision a blimp over USB: swarm key, ids and name into its flash.
#[derive(clap::Args, Debug)]
pub struct ProvisionArgs {
    /// The blimp's USB serial port.
    #[arg(long, value_name = "PATH")]
    pub port: PathBuf,
    /// Roster name of the blimp (its id and the swarm id come from the roster).
    #[arg(long)]
    pub name: String,
    /// Roster file.
    #[arg(long, value_name = "PATH", default_value = "config/swarm.toml")]
    pub roster: PathBuf,
    /// Swarm key file (default `~/.config/mochi/swarm.key`).
    #[arg(long, value_name = "PATH")]
    pub key: Option<PathBuf>,
    /// Seconds to wait for each answer.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Write even if the blimp's MAC is not the roster entry's.
    #[arg(long)]
    pub any_mac: bool,
}

/// What `mochi provision` will write, and to which blimp.
#[derive(Clone, PartialEq, Eq)]
pub struct Plan {
    /// The frame's contents.
    pub provision: Provision,
    /// The MAC the roster gives that blimp.
    pub mac: Mac,
}

/// Builds the `Provision` for roster entry `name`.
pub fn plan(roster: &Roster, name: &str, key: &Key) -> anyhow::Result<Plan> {
    let Some(m) = roster.members.iter().find(|m| m.name == name) else {
        let names: Vec<&str> = roster.members.iter().map(|m| m.name.as_str()).collect();
        bail!(
            "no blimp named {name:?} in the roster (known: {})",
            names.join(", ")
        );
    };
    let Ok(short) = heapless::String::<MAX_NAME>::try_from(m.name.as_str()) else {
        bail!("blimp name {:?} is longer than {MAX_NAME} bytes", m.name);
    };
    Ok(Plan {
        provision: Provision {
            swarm_key: key.0,
            swarm: roster.swarm,
            blimp_id: m.id,
            name: short,
        },
        mac: m.mac,
    })
}

/// Reads the key file, refusing one that others can read.
pub fn load_key(path: Option<&Path>) -> anyhow::Result<Key> {
    let path = match path {
        Some(p) => p.to_path_buf(),
        None => keyfile::default_path()?,
    };
    Ok(keyfile::load(&path)?)
}

/// The blimp's answer to a provisioning.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// Its `Hello` before the write.
    pub hello: BlimpHello,
    /// Stored and read back.
    pub ok: bool,
    /// Detail.
    pub code: ProvisionCode,
}

async fn next_frame(link: &mut UsbLink, timeout: Duration) -> anyhow::Result<BlimpUsbToHost> {
    loop {
        let got = tokio::time::timeout(timeout, link.recv())
            .await
            .map_err(|_| anyhow::anyhow!("the blimp did not answer within {timeout:?}"))??;
        match got {
            Incoming::Frame(BlimpUsbToHost::Log { .. }) | Incoming::Bad(_) => continue,
            Incoming::Frame(m) => return Ok(m),
        }
    }
}

/// Asks for the blimp's `Hello`, checks its MAC (unless `any_mac`), sends the `Provision`
/// and waits for the result.
pub async fn provision(
    link: &mut UsbLink,
    plan: &Plan,
    any_mac: bool,
    timeout: Duration,
) -> anyhow::Result<Outcome> {
    link.send(&HostToBlimpUsb::HelloRequest).await?;
    let hello = loop {
        if let BlimpUsbToHost::Hello(h) = next_frame(link, timeout).await? {
            break h;
        }
    };
    if hello.mac != plan.mac && !any_mac {
        bail!(
            "the blimp on this port has MAC {}, but the roster gives {:?} MAC {}; nothing was \
             written (pass --any-mac to provision it anyway)",
            hello.mac,
            plan.provision.name.as_str(),
            plan.mac
        );
    }
    link.send(&HostToBlimpUsb::Provision(plan.provision.clone()))
        .await?;
    loop {
        if let BlimpUsbToHost::ProvisionResult { ok, code } = next_frame(link, timeout).await? {
            return Ok(Outcome { hello, ok, code });
        }
    }
}

/// Runs the command.
pub fn run(a: ProvisionArgs) -> anyhow::Result<ExitCode> {
    let roster = Roster::load(&a.roster)
        .with_context(|| format!("reading the roster {}", a.roster.display()))?;
    let key = load_key(a.key.as_deref())?;
    let plan = plan(&roster, &a.name, &key)?;
    let timeout = Duration::from_secs_f64(a.timeout.clamp(0.1, 600.0));
    let out = runtime()?.block_on(async {
        let mut link = UsbLink::open_serial(&a.port, mochi_link::framed::DEFAULT_BAUD)?;
        provision(&mut link, &plan, a.any_mac, timeout).await
    })?;
    let p = &plan.provision;
    if out.ok {
        println!(
            "provisioned {} (MAC {}): swarm {}, radio id {}, key written and read back",
            p.name, out.hello.mac, p.swarm, p.blimp_id
        );
        Ok(ExitCode::SUCCESS)
    } else {
        let why = match out.code {
            ProvisionCode::NotSafe => "the blimp is not in a safe state (disarm or land it first)",
            ProvisionCode::FlashError => "its flash write or read-back failed",
            ProvisionCode::InvalidId => "the radio id is 0 or 255",
            ProvisionCode::InvalidName => "the name is empty",
            ProvisionCode::Ok => "it reported OK but not stored",
        };
        eprintln!(
            "mochi: provisioning {} refused: {why} ({:?})",
            p.name, out.code
        );
        Ok(ExitCode::FAILURE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_blimp::store::RamFlash;
    use mochi_blimp::{Blimp, BlimpConfig};
    use mochi_drivers::usb_link::UsbSession;
    use mochi_proto::frame::MAX_FRAME;
    use std::os::unix::fs::PermissionsExt;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    const ROSTER: &str = r#"
swarm = 7
[[blimp]]
name = "b07"
id = 42
mac = "02:4d:42:00:00:07"
"#;

    fn roster() -> Roster {
        Roster::parse("test", ROSTER).unwrap()
    }

    #[test]
    fn plan_takes_ids_from_the_roster_entry() {
        let p = plan(&roster(), "b07", &Key([9; 32])).unwrap();
        assert_eq!(p.provision.blimp_id, 42);
        assert_eq!(p.provision.swarm, 7);
        assert_eq!(p.provision.name.as_str(), "b07");
        assert_eq!(p.provision.swarm_key, [9; 32]);
        assert_eq!(p.mac, "02:4d:42:00:00:07".parse::<Mac>().unwrap());
        let e = plan(&roster(), "b99", &Key([9; 32])).err().unwrap();
        assert!(e.to_string().contains("no blimp named \"b99\""), "{e}");
    }

    #[test]
    fn key_file_readable_by_others_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("swarm.key");
        std::fs::write(&path, "ab".repeat(32)).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_key(Some(&path)).err().unwrap();
        assert!(e.to_string().contains("chmod 600"), "{e}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(load_key(Some(&path)).unwrap().0, [0xab; 32]);
    }

    /// A blimp on the other end of an in-memory USB line: the firmware's real USB session
    /// around a real brain on RAM flash. Returns the brain when the line closes.
    async fn fake_blimp(mut io: tokio::io::DuplexStream, mac: Mac) -> Blimp<RamFlash> {
        let mut brain = Blimp::new(BlimpConfig::new(mac, 1, 0), RamFlash::new());
        let mut session = UsbSession::new(mac, (0, 1, 0));
        let mut buf = [0u8; 256];
        let mut frame = [0u8; MAX_FRAME];
        loop {
            let n = match io.read(&mut buf).await {
                Ok(0) | Err(_) => return brain,
                Ok(n) => n,
            };
            session.on_bytes(&buf[..n], &mut brain);
            while let Some(k) = session.poll_tx(&mut frame) {
                if io.write_all(&frame[..k]).await.is_err() {
                    return brain;
                }
            }
        }
    }

    #[tokio::test]
    async fn provisions_the_right_blimp_end_to_end() {
        let plan = plan(&roster(), "b07", &Key([5; 32])).unwrap();
        let (host, dev) = tokio::io::duplex(1024);
        let blimp = tokio::spawn(fake_blimp(dev, plan.mac));
        let mut link = UsbLink::from_stream(host);
        let out = provision(&mut link, &plan, false, Duration::from_secs(5))
            .await
            .unwrap();
        assert!(out.ok, "{out:?}");
        assert_eq!(out.code, ProvisionCode::Ok);
        assert!(!out.hello.provisioned, "hello was taken before the write");
        drop(link);
        let brain = blimp.await.unwrap();
        assert_eq!(brain.radio_id(), 42);
        assert_eq!(brain.stored_identity(), Some(&plan.provision));
    }

    #[tokio::test]
    async fn wrong_mac_is_refused_before_the_key_leaves_the_host() {
        let plan = plan(&roster(), "b07", &Key([5; 32])).unwrap();
        let (host, dev) = tokio::io::duplex(1024);
        let other: Mac = "02:4d:42:00:00:99".parse().unwrap();
        let blimp = tokio::spawn(fake_blimp(dev, other));
        let mut link = UsbLink::from_stream(host);
        let e = provision(&mut link, &plan, false, Duration::from_secs(5))
            .await
            .err()
            .unwrap();
        assert!(e.to_string().contains("nothing was written"), "{e}");
        drop(link);
        let brain = blimp.await.unwrap();
        assert_eq!(brain.stored_identity(), None);
        assert_eq!(brain.radio_id(), 1);
    }
}
