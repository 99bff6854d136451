//! A deterministic fake station: snapshots, series, events and parameters computed from a
//! blimp count and a time, with no randomness. Snapshot tests and the frame-rate measurement
//! feed the console from it.

use mochi_api::types::*;
use serde_json::json;

/// Wall clock of the fake at `t_ms = 0` (2026-01-01 12:00:00 UTC).
pub const FAKE_WALL0_MS: u64 = 1_767_268_800_000;

/// The MAC of fake blimp `i` (0-based).
pub fn fake_mac(i: usize) -> String {
    format!("02:4d:43:00:{:02x}:{:02x}", (i >> 8) & 0xff, i & 0xff)
}

fn wave(i: usize, t_ms: u64, period_ms: u64) -> f32 {
    // A triangle wave in [-1, 1], phase-shifted per blimp; integer maths so it is exact.
    let p = period_ms.max(2);
    let x = (t_ms + (i as u64) * 937) % p;
    let half = p / 2;
    if x < half {
        -1.0 + 2.0 * (x as f32) / (half as f32)
    } else {
        1.0 - 2.0 * ((x - half) as f32) / (half as f32)
    }
}

/// One fake blimp at time `t_ms`.
pub fn fake_blimp(i: usize, t_ms: u64) -> BlimpView {
    let modes = [
        "auto", "auto", "auto", "manual", "stop", "auto", "land", "auto",
    ];
    let states = [
        "random_walk",
        "move_to_goal",
        "random_walk",
        "manual",
        "disarmed",
        "pass_through_goal",
        "landing",
        "random_walk",
    ];
    let k = i % modes.len();
    let height = 2.0 + 1.2 * wave(i, t_ms, 20_000);
    let yaw = 2.5 * wave(i, t_ms, 31_000);
    let online = i % 11 != 10;
    let detection = match i % 3 {
        0 => Some("balloon".to_string()),
        1 => None,
        _ => Some("goal".to_string()),
    };
    let cells: Vec<[u8; 2]> = if detection.is_some() {
        let r0 = (3 + i % 6) as u8;
        let c0 = (5 + (i * 3) % 10) as u8;
        (0..3u8)
            .flat_map(|dr| (0..4u8).map(move |dc| [r0 + dr, c0 + dc]))
            .collect()
    } else {
        Vec::new()
    };
    let centre = detection
        .as_ref()
        .map(|_| [(4 + i % 6) as f32, (6.5 + ((i * 3) % 10) as f32)]);
    BlimpView {
        mac: fake_mac(i),
        name: Some(format!("blimp-{:02}", i + 1)),
        id: Some((i + 1) as u8),
        channel: Some(1),
        link_index: Some(0),
        known: true,
        online,
        mode: Some(modes[k].into()),
        state: Some(states[k].into()),
        proto: Some(1),
        proto_mismatch: false,
        battery_v: Some(4.15 - 0.013 * ((i * 7) % 50) as f32),
        telemetry: Some(TelemetryView {
            t_ms: t_ms as u32,
            rx_ms: t_ms,
            height,
            vz: 0.1 * wave(i, t_ms + 5000, 20_000),
            yaw,
            yaw_rate: 0.0,
            height_sp: 2.0 + 1.2 * wave(i, t_ms + 1500, 20_000),
            yaw_sp: 2.5 * wave(i, t_ms + 2000, 31_000),
            forward: 0.3,
            actuators: vec![
                0.45 + 0.2 * wave(i, t_ms, 7_000),
                0.40 + 0.2 * wave(i, t_ms + 900, 7_000),
                90.0 + 30.0 * wave(i, t_ms, 9_000),
                85.0 + 30.0 * wave(i, t_ms + 400, 9_000),
            ],
            extra: Default::default(),
        }),
        camera: Some(CameraView {
            rx_ms: t_ms,
            rows: 14,
            cols: 21,
            cells,
            centre,
            detection,
        }),
        link: LinkHealth {
            rx_loss: ((i * 13) % 20) as f32 / 100.0,
            tx_loss: ((i * 7) % 10) as f32 / 100.0,
            window_s: 10.0,
            rx_window: LossCounts {
                lost: ((i * 13) % 20) as u64,
                expected: 100,
            },
            tx_window: LossCounts {
                lost: ((i * 7) % 10) as u64,
                expected: 100,
            },
            rx_total: LossCounts {
                lost: ((i * 13) % 20) as u64 * 4 + 3,
                expected: 4000,
            },
            tx_total: LossCounts {
                lost: ((i * 7) % 10) as u64 * 2,
                expected: 900,
            },
            rssi: Some(-40 - ((i * 5) % 45) as i8),
            mac_fail: (i % 4) as u32,
            rx_frames: 1000 + i as u64 * 10,
            tx_frames: 400 + i as u64 * 3,
            age_ms: Some(if online {
                40 + (i as u64 * 17) % 90
            } else {
                4200
            }),
            duplicates: 0,
            ..Default::default()
        },
        params: ParamState {
            schema_hash: Some("5ca1ab1e".into()),
            active_hash: Some("0a0b0c0d".into()),
            stored_hash: Some(if i % 5 == 4 {
                "99999999".into()
            } else {
                "0a0b0c0d".into()
            }),
            expected_hash: Some("0a0b0c0d".into()),
            schema_drift: i % 17 == 16,
            uncommitted: i % 5 == 4,
            drift: i % 6 == 5,
        },
        lease: if modes[k] == "manual" {
            Some(LeaseView {
                holder: "console@lab-pc".into(),
                input_age_ms: 120,
                confirmed: true,
            })
        } else {
            None
        },
        estop: "none".into(),
    }
}

/// A whole fake snapshot of `n` blimps at `t_ms`, on a live native link.
pub fn fake_snapshot(n: usize, t_ms: u64) -> SwarmSnapshot {
    SwarmSnapshot {
        t_ms,
        wall_ms: FAKE_WALL0_MS + t_ms,
        links: vec![LinkStatus {
            name: "native:/dev/ttyACM0".into(),
            state: "up".into(),
            error: None,
            dongle_mac: Some("02:4d:43:ff:00:01".into()),
            channel: Some(1),
            firmware: Some("0.1.0".into()),
            connects: 1,
            capabilities: Capabilities::FULL_LINK,
            ..Default::default()
        }],
        blimps: (0..n).map(|i| fake_blimp(i, t_ms)).collect(),
        drops: Drops {
            link_rx: 0,
            link_tx: 0,
            api: 2,
            auth_failed: 1,
            bad_frames: 0,
            dongle_queue: 3,
        },
        estop_latched: false,
        airtime: vec![fake_airtime(1, n)],
        recording: Some(fake_recording(t_ms)),
        ..Default::default()
    }
}

/// The station's recording of the fake run at `t_ms`: 48 kB/s since the start.
pub fn fake_recording(t_ms: u64) -> RecordingStatus {
    RecordingStatus {
        path: "/home/lab/.local/state/mochi/recordings/mochi-20260101-120000.mcap".into(),
        bytes: 48 * t_ms,
        messages: t_ms / 4,
        state: "recording".into(),
        error: None,
        dropped: 0,
    }
}

/// The airtime of channel `channel` carrying `blimps` fake blimps: 40 frames/s per blimp
/// against 600 frames/s; above the budget the planned telemetry rate drops (throttled).
pub fn fake_airtime(channel: u8, blimps: usize) -> ChannelAirtime {
    let capacity = 600.0f32;
    let wanted = 40.0 * blimps as f32;
    let throttled = wanted > 0.8 * capacity;
    let telemetry_hz = if throttled {
        (0.8 * capacity / blimps.max(1) as f32 / 4.0)
            .floor()
            .max(1.0)
    } else {
        10.0
    };
    let used = wanted.min(capacity * 0.95);
    ChannelAirtime {
        channel,
        link: Some(0),
        blimps: blimps as u32,
        capacity_fps: capacity,
        used_fps: used,
        share: used / capacity,
        telemetry_hz,
        throttled,
    }
}

/// Length of the fake recording, ms (5 minutes).
pub const FAKE_RECORDING_MS: u64 = 300_000;

/// The replay clock of the fake recording standing at `position_ms`.
pub fn fake_replay_status(position_ms: u64, speed: f32, paused: bool) -> ReplayStatus {
    ReplayStatus {
        file: "/home/lab/mochi/recordings/flight-2026-01-01.mcap".into(),
        duration_ms: FAKE_RECORDING_MS,
        position_ms: position_ms.min(FAKE_RECORDING_MS),
        start_unix_ms: FAKE_WALL0_MS,
        speed,
        paused,
        indexed: true,
        ended: position_ms >= FAKE_RECORDING_MS,
    }
}

/// The same snapshot as seen through a replay link (cannot transmit, can seek), playing at
/// 1× and standing at `t_ms` of the recording.
pub fn fake_replay_snapshot(n: usize, t_ms: u64) -> SwarmSnapshot {
    let mut s = fake_snapshot(n, t_ms);
    for l in &mut s.links {
        l.name = "replay:flight-2026-01-01.mcap".into();
        l.capabilities = Capabilities {
            seek: true,
            read_back: true,
            ..Default::default()
        };
    }
    for b in &mut s.blimps {
        b.lease = None;
    }
    s.recording = None;
    s.replay = Some(fake_replay_status(t_ms, 1.0, false));
    s
}

/// What an original MochiSwarm transceiver can do (as mochi-legacy declares it).
pub fn legacy_capabilities() -> Capabilities {
    Capabilities {
        transmit: true,
        max_telemetry_hz: Some(3.0),
        telemetry_slots: Some(1),
        ..Default::default()
    }
}

/// `n` fake blimps of which the last `legacy` are reached through an original MochiSwarm
/// transceiver (link 1: no lease, no confirmations, no read-back, one telemetry slot at
/// ≤ 3 Hz): they report no hashes, hold no lease, and only the focus blimp has fresh
/// telemetry.
pub fn fake_mixed_snapshot(n: usize, legacy: usize, t_ms: u64) -> SwarmSnapshot {
    let mut s = fake_snapshot(n, t_ms);
    s.links.push(LinkStatus {
        name: "legacy:/dev/ttyUSB0 (one telemetry slot, ≤ 3 Hz)".into(),
        state: "up".into(),
        dongle_mac: Some("34:85:18:00:00:99".into()),
        channel: Some(1),
        connects: 1,
        capabilities: legacy_capabilities(),
        ..Default::default()
    });
    let first = n.saturating_sub(legacy);
    for (i, b) in s.blimps.iter_mut().enumerate().skip(first) {
        b.link_index = Some(1);
        b.name = Some(format!("orig-{:02}", i - first + 1));
        b.proto = None;
        b.state = None;
        b.params = ParamState::default();
        b.lease = None;
        b.camera = None;
        b.link.rssi = None;
        b.link.tx_loss = 0.0;
        b.link.tx_window = LossCounts::default();
        if i != first {
            // One telemetry slot: the others are heard rarely.
            b.link.age_ms = Some(2_400 + 300 * (i - first) as u64);
        }
    }
    s
}

/// Only original MochiSwarm blimps, on one legacy link (`mochi station --legacy`).
pub fn fake_legacy_snapshot(n: usize, t_ms: u64) -> SwarmSnapshot {
    let mut s = fake_mixed_snapshot(n, n, t_ms);
    s.links.remove(0);
    for b in &mut s.blimps {
        b.link_index = Some(0);
    }
    s.airtime.clear();
    s
}

/// The series of blimp `i` over `[t_ms - span_ms, t_ms]`, one point every 100 ms.
pub fn fake_series(i: usize, t_ms: u64, span_ms: u64) -> Vec<SeriesPoint> {
    let start = t_ms.saturating_sub(span_ms);
    (start / 100..=t_ms / 100)
        .map(|k| {
            let t = k * 100;
            let b = fake_blimp(i, t);
            let tel = b.telemetry.unwrap_or_default();
            SeriesSample::of(t, &tel, b.battery_v).point(&SeriesField::beyond_point())
        })
        .collect()
}

/// A few fake events up to `t_ms`.
pub fn fake_events(n: usize, t_ms: u64) -> Vec<Event> {
    let kinds = [
        ("info", "joined", "joined the swarm"),
        ("info", "mode", "mode auto confirmed"),
        ("warn", "link", "rx loss above 10 %"),
        ("info", "detect", "balloon detected"),
        ("error", "battery", "battery below 3.6 V"),
    ];
    (0..12u64)
        .filter(|k| k * 2500 <= t_ms)
        .map(|k| {
            let (level, kind, text) = kinds[(k as usize) % kinds.len()];
            let who = format!("blimp-{:02}", (k as usize * 3) % n.max(1) + 1);
            Event {
                t_ms: k * 2500,
                level: level.into(),
                blimp: Some(who.clone()),
                kind: kind.into(),
                message: format!("{who}: {text}"),
            }
        })
        .collect()
}

/// The fake parameter table.
pub fn fake_param_info() -> Vec<ParamInfo> {
    let p = |id: u16, name: &str, ty: &str, default, min, max, unit: &str, doc: &str| ParamInfo {
        id,
        name: name.into(),
        ty: ty.into(),
        default,
        min,
        max,
        unit: unit.into(),
        doc: doc.into(),
    };
    vec![
        p(
            1,
            "kpz",
            "f32",
            json!(0.6),
            Some(json!(0.0)),
            Some(json!(5.0)),
            "",
            "height P gain",
        ),
        p(
            2,
            "kdz",
            "f32",
            json!(0.8),
            Some(json!(0.0)),
            Some(json!(5.0)),
            "",
            "height D gain",
        ),
        p(
            3,
            "kpyaw",
            "f32",
            json!(0.4),
            Some(json!(0.0)),
            Some(json!(3.0)),
            "",
            "yaw P gain",
        ),
        p(
            4,
            "lease_ms",
            "i32",
            json!(500),
            Some(json!(100)),
            Some(json!(5000)),
            "ms",
            "lease",
        ),
        p(
            5,
            "land_on_lapse",
            "bool",
            json!(false),
            None,
            None,
            "",
            "land when the lease lapses",
        ),
        p(
            6,
            "z_max",
            "f32",
            json!(8.0),
            Some(json!(0.5)),
            Some(json!(15.0)),
            "m",
            "ceiling",
        ),
    ]
}

/// The fake parameter values of blimp `i`.
pub fn fake_params(i: usize) -> BlimpParams {
    let entry = |name: &str, active, stored, default| ParamEntry {
        name: name.into(),
        active: Some(active),
        stored: Some(stored),
        default,
    };
    BlimpParams {
        blimp: format!("blimp-{:02}", i + 1),
        entries: vec![
            entry("kpz", json!(0.6), json!(0.6), json!(0.6)),
            entry("kdz", json!(1.2), json!(0.8), json!(0.8)),
            entry("kpyaw", json!(0.5), json!(0.5), json!(0.4)),
            entry("lease_ms", json!(500), json!(500), json!(500)),
            entry("land_on_lapse", json!(false), json!(false), json!(false)),
            entry("z_max", json!(8.0), json!(8.0), json!(8.0)),
        ],
        error: None,
    }
}
