//! The one embedded twin station: the digital twin's blimps and simulated dongles behind the
//! station's native driver over in-memory streams. `mochi` (no arguments), `mochi console
//! --sim N` and `mochi station --sim N` all build theirs here, so they name the blimps alike
//! (`mochi-01`, `mochi-02`, … as in `config/swarm.toml`) and handle the key alike: the key
//! file given with `--key`, else a fresh random key for the run; a key that cannot be made is
//! an error.

use std::path::Path;

use anyhow::Context;
use mochi_proto::auth::Key;
use mochi_proto::ids::SwarmId;
use mochi_station::config::{Member, Roster};
use mochi_station::native::{NativeLink, NativeOptions};

/// What twin to run.
#[derive(Debug, Clone)]
pub struct TwinSpec {
    /// Blimps (1-254).
    pub blimps: u8,
    /// Simulated dongles (blimp k on the channel of dongle (k − 1) mod D).
    pub dongles: usize,
    /// How the simulated cameras see.
    pub camera: mochi_sim::CameraKind,
    /// Simulated-time speed factor (1 = real time).
    pub speed: f64,
    /// The native drivers also hand every radio frame to the recorder.
    pub tap_frames: bool,
}

impl TwinSpec {
    /// `n` blimps on one dongle in real time, geometric cameras, no frame tap.
    pub fn new(n: u8) -> Self {
        TwinSpec {
            blimps: n,
            dongles: 1,
            camera: mochi_sim::CameraKind::default(),
            speed: 1.0,
            tap_frames: false,
        }
    }

    fn config(&self, key: &Key, swarm: SwarmId) -> mochi_sim::TwinConfig {
        mochi_sim::TwinConfig {
            blimps: usize::from(self.blimps),
            dongles: self.dongles.max(1),
            key: Some(key.0),
            swarm,
            camera_kind: self.camera,
            ..Default::default()
        }
    }
}

/// A running twin and the station's links to its dongles.
pub struct TwinStation {
    /// The running twin (ground truth, stop).
    pub twin: mochi_sim::stream::TwinHandle,
    /// One native link per simulated dongle, named `sim:N` (`sim:N/d` for several).
    pub links: Vec<Box<dyn mochi_station::Link>>,
    /// The roster the station runs with.
    pub roster: Roster,
}

/// The twin's key: the key file `file` when given (an error if it cannot be read), else a
/// fresh random key for this run.
pub fn twin_key(file: Option<&Path>) -> anyhow::Result<Key> {
    twin_key_from(file, mochi_link::keyfile::fresh)
}

/// [`twin_key`] with the fresh key from `fresh`.
pub fn twin_key_from(
    file: Option<&Path>,
    fresh: impl FnOnce() -> Result<Key, mochi_link::keyfile::KeyError>,
) -> anyhow::Result<Key> {
    match file {
        Some(p) => mochi_link::keyfile::load(p)
            .with_context(|| format!("reading the swarm key {}", p.display())),
        None => fresh().context("making a key for the simulated swarm"),
    }
}

/// The roster of a twin: blimp k (1-based) is `mochi-kk` with radio id k, the twin's MAC for
/// it and the channel of its dongle.
pub fn sim_roster(twin: &mochi_sim::Twin, swarm: SwarmId) -> anyhow::Result<Roster> {
    let mut r = Roster::empty(swarm);
    for (k, b) in (1u8..).zip(twin.blimps()) {
        r.add(Member {
            name: format!("mochi-{k:02}"),
            id: k,
            mac: b.mac,
            channel: b.channel,
        })
        .map_err(anyhow::Error::msg)?;
    }
    Ok(r)
}

/// Start the twin of `spec` sealed with `key`, and the native links to it. `roster`: the
/// configured roster, used when it has members (its swarm id is the twin's); otherwise the
/// twin's own ([`sim_roster`]). Must be called inside a tokio runtime.
pub fn start(
    spec: &TwinSpec,
    key: &Key,
    roster: Option<Roster>,
    epoch: u32,
) -> anyhow::Result<TwinStation> {
    let roster = roster.filter(|r| !r.members.is_empty());
    let swarm = roster.as_ref().map_or(1, |r| r.swarm);
    let twin = mochi_sim::Twin::new(spec.config(key, swarm));
    let roster = match roster {
        Some(r) => r,
        None => sim_roster(&twin, swarm)?,
    };
    let mut handle =
        mochi_sim::stream::TwinHandle::spawn(twin, mochi_sim::stream::Pace::RealTime(spec.speed));
    let streams = handle.dongle_streams();
    let many = streams.len() > 1;
    let n = spec.blimps;
    let links = streams
        .into_iter()
        .enumerate()
        .map(|(d, s)| {
            let mut s = Some(s);
            let name = if many {
                format!("sim:{n}/{d}")
            } else {
                format!("sim:{n}")
            };
            Box::new(NativeLink::from_streams(
                name,
                move || s.take(),
                key.clone(),
                roster.swarm,
                epoch,
                NativeOptions {
                    tap_frames: spec.tap_frames,
                    ..Default::default()
                },
            )) as Box<dyn mochi_station::Link>
        })
        .collect();
    Ok(TwinStation {
        twin: handle,
        links,
        roster,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_twin_roster_puts_each_blimp_on_its_dongle_channel_with_the_shipped_names() {
        let spec = TwinSpec {
            dongles: 5,
            ..TwinSpec::new(12)
        };
        let twin = mochi_sim::Twin::new(spec.config(&Key::new([1; 32]), 1));
        let r = sim_roster(&twin, 1).unwrap();
        assert_eq!(r.members.len(), 12);
        for (m, b) in r.members.iter().zip(twin.blimps()) {
            assert_eq!(m.mac, b.mac, "{}", m.name);
            assert_eq!(m.channel, b.channel, "{}", m.name);
        }
        let chans: Vec<u8> = r.members.iter().take(6).map(|m| m.channel).collect();
        assert_eq!(chans, vec![1, 6, 11, 2, 7, 1]);
        // The shipped roster describes the same 8 blimps of a one-dongle twin.
        let shipped = Roster::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/swarm.toml"
        )))
        .unwrap();
        let one = mochi_sim::Twin::new(TwinSpec::new(8).config(&Key::new([1; 32]), 1));
        assert_eq!(sim_roster(&one, 1).unwrap(), shipped);
    }

    #[test]
    fn a_random_source_that_fails_is_an_error_not_a_weak_key() {
        let e = twin_key_from(None, || {
            mochi_link::keyfile::fresh_from(|_| Err("getrandom: no entropy"))
        })
        .unwrap_err();
        let shown = format!("{e:#}");
        assert!(shown.contains("no entropy"), "{shown}");
        // Positive control: a working source gives a key, and two runs get different keys.
        let a = twin_key(None).unwrap();
        let b = twin_key(None).unwrap();
        assert_ne!(a.0, b.0);
        assert_ne!(a.0, [0; 32]);
    }

    #[test]
    fn a_key_file_given_with_sim_is_the_twins_key() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("swarm.key");
        mochi_link::keyfile::write(&path, &[7; 32], false).unwrap();
        assert_eq!(twin_key(Some(&path)).unwrap().0, [7; 32]);
        // A key file that cannot be read is an error, not a silent fresh key.
        let e = twin_key(Some(&dir.path().join("missing.key"))).unwrap_err();
        assert!(format!("{e:#}").contains("missing.key"), "{e:#}");
    }
}
