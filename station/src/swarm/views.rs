//! The API's views of the swarm state: the snapshot, each blimp's view, the roster, the airtime
//! budget, and the conversions of radio words to API words.

use super::*;

/// The API's word for a radio mode.
pub fn api_mode(m: Mode) -> api::Mode {
    match m {
        Mode::Stop => api::Mode::Stop,
        Mode::Manual => api::Mode::Manual,
        Mode::Auto => api::Mode::Auto,
        Mode::AutoBalloon => api::Mode::AutoBalloon,
        Mode::AutoGoal => api::Mode::AutoGoal,
        Mode::Land => api::Mode::Land,
    }
}

/// The radio mode of an API mode (`None` for [`api::Mode::Unknown`]).
pub fn proto_mode(m: api::Mode) -> Option<Mode> {
    Some(match m {
        api::Mode::Stop => Mode::Stop,
        api::Mode::Manual => Mode::Manual,
        api::Mode::Auto => Mode::Auto,
        api::Mode::AutoBalloon => Mode::AutoBalloon,
        api::Mode::AutoGoal => Mode::AutoGoal,
        api::Mode::Land => Mode::Land,
        api::Mode::Unknown => return None,
    })
}

/// Parse an API mode word.
pub fn parse_mode(s: &str) -> Option<Mode> {
    api::Mode::parse(s).and_then(proto_mode)
}

/// The API's word for a radio flight state.
pub fn api_state(s: FlightState) -> api::FlightState {
    use api::FlightState as A;
    match s {
        FlightState::Booting => A::Booting,
        FlightState::Arming => A::Arming,
        FlightState::CalibratingEsc => A::CalibratingEsc,
        FlightState::Disarmed => A::Disarmed,
        FlightState::Manual => A::Manual,
        FlightState::LeaseHold => A::LeaseHold,
        FlightState::RandomWalk => A::RandomWalk,
        FlightState::MoveToGoal => A::MoveToGoal,
        FlightState::PassThroughGoal => A::PassThroughGoal,
        FlightState::Landing => A::Landing,
        FlightState::Landed => A::Landed,
        FlightState::EStopped => A::Estopped,
        FlightState::LowBattery => A::LowBattery,
        FlightState::Service => A::Service,
    }
}

/// A parameter value as JSON.
pub fn value_json(v: Value) -> serde_json::Value {
    match v {
        Value::Bool(b) => json!(b),
        Value::I32(i) => json!(i),
        // The shortest decimal that reads back as the same f32 (1.1, not 1.100000023841858).
        Value::F32(f) => f
            .to_string()
            .parse::<f64>()
            .map(|x| json!(x))
            .unwrap_or(json!(f)),
    }
}

/// A driver's capabilities as the API reports them (`LinkStatus.capabilities`).
pub fn api_capabilities(c: Capabilities) -> api::Capabilities {
    let Capabilities {
        transmit,
        leases,
        confirmations,
        read_back,
        commit,
        seek,
        authenticated,
        max_telemetry_hz,
        telemetry_slots,
    } = c;
    api::Capabilities {
        transmit,
        leases,
        confirmations,
        read_back,
        commit,
        seek,
        authenticated,
        max_telemetry_hz,
        telemetry_slots,
    }
}

impl SwarmState {
    /// The airtime budget per channel, as last planned.
    pub fn airtime(&self) -> Vec<api::ChannelAirtime> {
        let cap = self.steering.cfg().capacity_fps;
        self.steering
            .plans()
            .iter()
            .map(|v| api::ChannelAirtime {
                channel: v.plan.channel,
                link: v.link,
                blimps: v.blimps,
                capacity_fps: cap,
                used_fps: v.used_fps,
                share: if cap > 0.0 { v.used_fps / cap } else { 0.0 },
                telemetry_hz: v.plan.telemetry_hz,
                throttled: v.plan.throttled,
            })
            .collect()
    }

    /// The swarm as the API shows it (`now`: the caller's clock, as for [`Self::handle`]).
    pub fn snapshot(&self, now: Millis) -> api::SwarmSnapshot {
        self.snapshot_at(self.replay_now(now))
    }

    pub(super) fn snapshot_at(&self, now: Millis) -> api::SwarmSnapshot {
        let mut blimps = Vec::with_capacity(self.blimps.len());
        for b in &self.blimps {
            blimps.push(self.blimp_view(b, now));
        }
        api::SwarmSnapshot {
            t_ms: now,
            wall_ms: 0,
            links: self
                .links
                .iter()
                .map(|l| api::LinkStatus {
                    name: l.name.clone(),
                    state: l.state,
                    error: l.error.clone(),
                    dongle_mac: l.hello.map(|h| h.mac.to_string()),
                    channel: l.hello.map(|h| h.channel),
                    firmware: l.hello.map(|h| {
                        format!("{}.{}.{}", h.fw_version.0, h.fw_version.1, h.fw_version.2)
                    }),
                    connects: l.connects,
                    capabilities: api_capabilities(l.caps),
                    rejects: l.rejects,
                    rejects_by_id: l.rejects_by_id.clone(),
                })
                .collect(),
            blimps,
            drops: api::Drops {
                link_rx: self.drops.link_rx,
                link_tx: self.drops.link_tx,
                api: self.drops.api,
                auth_failed: self.auth_failed,
                bad_frames: self.bad_frames,
                dongle_queue: self.links.iter().map(|l| l.queue_drops).sum(),
            },
            estop_latched: self.estop.latched(),
            airtime: self.airtime(),
            replay: self.replay.as_ref().map(|r| api::ReplayStatus {
                duration_ms: r.clock.duration_ms,
                position_ms: now,
                speed: r.clock.speed,
                paused: r.clock.paused,
                ended: r.clock.ended,
                ..self.replay_source.clone().unwrap_or_default()
            }),
            ..Default::default()
        }
    }

    pub(super) fn blimp_view(&self, b: &Blimp, now: Millis) -> api::BlimpView {
        let schema = mochi_params::schema_hash();
        api::BlimpView {
            mac: b.mac.to_string(),
            name: b.name.clone(),
            id: b.id,
            channel: b.channel,
            link_index: self.index.get(&b.mac).and_then(|&i| self.link_of(i)),
            known: b.name.is_some(),
            online: b.online,
            mode: b.hb.map(|h| api_mode(h.mode)),
            state: b.hb.map(|h| api_state(h.state)),
            proto: b.proto_major.map(u16::from),
            proto_mismatch: b.proto_major.is_some_and(|p| p != PROTO_MAJOR),
            battery_v: b.battery(),
            telemetry: b.telemetry.map(|(t, at)| telemetry_view(&t, at)),
            camera: b.camera.as_ref().map(|(g, at)| {
                let mut cells = Vec::new();
                for r in 0..g.rows {
                    for c in 0..g.cols {
                        if g.get(r, c) {
                            cells.push([r, c]);
                        }
                    }
                }
                let det = b.telemetry.and_then(|(t, _)| {
                    use mochi_proto::DetectionKind as K;
                    match (t.balloon.kind, t.goal.kind) {
                        (K::Balloon, _) => Some("balloon".to_string()),
                        (_, K::GoalYellow) => Some("goal_yellow".to_string()),
                        (_, K::GoalOrange) => Some("goal_orange".to_string()),
                        _ => None,
                    }
                });
                api::CameraView {
                    rx_ms: *at,
                    rows: g.rows,
                    cols: g.cols,
                    cells,
                    centre: g.centre.map(|(r, c)| [f32::from(r), f32::from(c)]),
                    detection: det,
                }
            }),
            link: b.link.view(now, b.rejects),
            params: api::ParamState {
                schema_hash: b.hb.map(|h| format!("{:08x}", h.schema_hash)),
                active_hash: b.hb.map(|h| format!("{:08x}", h.active_hash)),
                stored_hash: b.hb.map(|h| format!("{:08x}", h.stored_hash)),
                expected_hash: b.expected_hash.map(|h| format!("{h:08x}")),
                schema_drift: b.hb.is_some_and(|h| h.schema_hash != schema),
                uncommitted: b.hb.is_some_and(|h| h.stored_hash != h.active_hash),
                drift: match (b.hb, b.expected_hash) {
                    (Some(h), Some(e)) => h.active_hash != e,
                    _ => false,
                },
            },
            lease: b.lease.as_ref().map(|l| l.view(now)),
            estop: b.estop.view(),
        }
    }

    pub(super) fn roster_entries(&self) -> Vec<api::RosterEntry> {
        self.roster
            .members
            .iter()
            .map(|m| api::RosterEntry {
                name: m.name.clone(),
                id: m.id,
                mac: m.mac.to_string(),
                channel: m.channel,
            })
            .collect()
    }
}

/// The API's view of a telemetry frame received at station time `at`.
pub(super) fn telemetry_view(t: &Telemetry, at: Millis) -> api::TelemetryView {
    api::TelemetryView {
        t_ms: t.t_ms,
        rx_ms: at,
        height: t.height,
        vz: t.vz,
        yaw: t.yaw,
        yaw_rate: t.yaw_rate,
        height_sp: t.height_sp,
        yaw_sp: t.yaw_sp,
        forward: t.fx_sp,
        actuators: vec![t.motors[0], t.motors[1], t.servos[0], t.servos[1]],
        extra: Default::default(),
    }
}

impl Blimp {
    /// Its battery, V: from its latest heartbeat, else from the roster's last known value.
    pub(super) fn battery(&self) -> Option<f32> {
        self.hb
            .map(|h| f32::from(h.battery_mv) / 1000.0)
            .or(self.battery_v)
    }
}
