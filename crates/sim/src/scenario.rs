//! A twin set up the way the paper's experiments set one up: blimps provisioned with a fixed
//! in-memory swarm key, the hall's assumptions applied ([`Assumptions`]: wind model and
//! net size), booted, and switched to a mode by a sealed broadcast `SetMode` through dongle 0,
//! as a station would send it. The experiment runner (`mochi-experiments`), the benchmarks
//! and the tests that need flying blimps start from here.

use crate::camera::CameraKind;
use crate::twin::{Twin, TwinConfig};
use crate::wind::WindModel;
use crate::world::{ArenaConfig, NET_DIAMETER};
use mochi_proto::auth::{Key, seal};
use mochi_proto::frame::encode_to_array;
use mochi_proto::ids::{BROADCAST_ID, STATION_ID};
use mochi_proto::radio::{Body, Header, Mode};
use mochi_proto::serial::{Dest, HostToDongle, Payload, Priority, SendRequest};

/// Swarm key the scenario's blimps are provisioned with (the runs are in memory only).
pub const KEY: [u8; 32] = [0x5a; 32];
/// Time the brains get to boot, calibrate and arm before the mode command, µs.
pub const BOOT_US: u64 = 7_000_000;
/// The mode command is repeated this many times, 200 ms apart (the station retries too).
pub const MODE_REPEATS: u64 = 5;
/// Time from the twin's start to the end of [`start`], µs: when an experiment's task begins.
pub const TASK_START_US: u64 = BOOT_US + MODE_REPEATS * 200_000;

/// The assumptions about the hall a run is made under (what the paper does not measure).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assumptions {
    /// The hall's air.
    pub wind: WindModel,
    /// Diameter of the nets' openings, m.
    pub net_diameter: f64,
}

impl Default for Assumptions {
    fn default() -> Self {
        Self {
            wind: WindModel::default(),
            net_diameter: NET_DIAMETER,
        }
    }
}

impl Assumptions {
    /// `arena` under these assumptions (the wind's strengths, the net's size).
    pub fn apply(&self, arena: &mut ArenaConfig) {
        self.wind.apply(&mut arena.wind);
        arena.net.diameter = self.net_diameter;
    }
}

impl std::fmt::Display for Assumptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "wind {} net {} m", self.wind, self.net_diameter)
    }
}

/// Sends a sealed broadcast `SetMode(mode)` to every blimp through dongle 0, as a station
/// would (with [`KEY`]: use it on twins built by [`experiment_twin`] and its variants).
pub fn set_mode(t: &mut Twin, mode: Mode, counter: u32) {
    let key = Key::new(KEY);
    let mut h = Header::new(1, STATION_ID, BROADCAST_ID, 1, counter);
    h.seq = counter as u16;
    let mut buf = [0u8; 250];
    let Ok(n) = seal(&key, &h, &Body::SetMode(mode), &mut buf) else {
        return;
    };
    let mut payload = Payload::new();
    if payload.extend_from_slice(&buf[..n]).is_err() {
        return;
    }
    let req = HostToDongle::Send(SendRequest {
        dst: Dest::Broadcast,
        priority: Priority::Command,
        seq: counter as u16,
        payload,
    });
    if let Ok((f, len)) = encode_to_array(&req) {
        t.write_serial(0, &f[..len]);
    }
}

/// A twin as the experiments build it: `blimps` provisioned with [`KEY`], `balloons`
/// targets, everything else default (wind, noise, air, geometric camera).
pub fn experiment_twin(seed: u64, blimps: usize, balloons: usize) -> Twin {
    experiment_twin_with(seed, blimps, balloons, CameraKind::Geometric)
}

/// As [`experiment_twin`], with the given kind of camera.
pub fn experiment_twin_with(seed: u64, blimps: usize, balloons: usize, camera: CameraKind) -> Twin {
    experiment_twin_under(seed, blimps, balloons, camera, &Assumptions::default())
}

/// As [`experiment_twin_with`], under the given assumptions about the hall. A balloon taken
/// out of a net is back at its weight 5 s later (the paper's operator puts it back at once).
pub fn experiment_twin_under(
    seed: u64,
    blimps: usize,
    balloons: usize,
    camera: CameraKind,
    assumptions: &Assumptions,
) -> Twin {
    let mut arena = ArenaConfig {
        balloons,
        ..ArenaConfig::default()
    };
    assumptions.apply(&mut arena);
    arena.respawn_after = 5.0;
    Twin::new(TwinConfig {
        seed,
        blimps,
        key: Some(KEY),
        arena,
        camera_kind: camera,
        ..TwinConfig::default()
    })
}

/// Boots `t` and switches its blimps to `mode` (7 s of boot, five commands 200 ms apart);
/// returns at [`TASK_START_US`].
pub fn start(t: &mut Twin, mode: Mode) {
    t.step_until(BOOT_US);
    for k in 0..MODE_REPEATS {
        set_mode(t, mode, 10 + k as u32);
        t.step_until(BOOT_US + (k + 1) * 200_000);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_proto::radio::FlightState;

    #[test]
    fn started_blimps_fly_the_mode_they_were_sent() {
        let mut t = experiment_twin(2, 2, 1);
        start(&mut t, Mode::AutoBalloon);
        assert_eq!(t.now_us(), TASK_START_US);
        for b in t.blimps() {
            assert!(
                matches!(
                    b.brain.flight_state(),
                    FlightState::RandomWalk
                        | FlightState::MoveToGoal
                        | FlightState::PassThroughGoal
                ),
                "{:?}",
                b.brain.flight_state()
            );
        }
    }

    #[test]
    fn assumptions_set_the_net_and_the_wind() {
        let a = Assumptions {
            wind: WindModel::Calm,
            net_diameter: 0.45,
        };
        let t = experiment_twin_under(1, 1, 1, CameraKind::Geometric, &a);
        assert_eq!(t.world().cfg.net.diameter, 0.45);
        let mut calm = ArenaConfig::default();
        WindModel::Calm.apply(&mut calm.wind);
        assert_eq!(t.world().cfg.wind, calm.wind);
    }
}
