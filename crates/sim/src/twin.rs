//! The twin: the world, N blimps each running the real brain (mochi-blimp) at 200 Hz with
//! simulated sensors and camera, D dongles each running the real bridge logic
//! (mochi-dongle), and the air between them. Hosts reach each dongle through its serial byte
//! stream ([`Twin::write_serial`] / [`Twin::take_serial`]), the same bytes a USB dongle
//! carries; [`crate::stream`] wraps that as tokio duplex streams and [`crate::pty`] as
//! pseudo-terminals.

use crate::air::{Air, AirConfig, AirEvent, Frame, Listener, Node};
use crate::camera::{Camera, CameraConfig, CameraKind};
use crate::physics::{Actuation, BlimpParams, PhysicalSpec};
use crate::rng::{Rng, RngExt, stream};
use crate::sensors::{Faults, SensorConfig, SensorReadings, SensorSuite};
use crate::world::{ArenaConfig, Balloon, Event, Hoop, World};
use mochi_blimp::store::RamFlash;
use mochi_blimp::{Airframe, Blimp, BlimpConfig, RadioRx, Sensors, StepOutput};
use mochi_dongle::{Dongle, DongleConfig, RadioOp, RadioResult};
use mochi_proto::auth::Key;
use mochi_proto::frame::MAX_FRAME;
use mochi_proto::ids::{Mac, RadioId, SwarmId};
use mochi_proto::radio::FlightState;
use nalgebra::Vector3;
use rand::seq::SliceRandom;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Control period of the brains and physics step, µs (200 Hz).
pub const STEP_US: u64 = 5_000;

/// Everything a twin is built from.
#[derive(Clone, Debug)]
pub struct TwinConfig {
    /// Seed of every random stream: the same seed gives the same run bit for bit.
    pub seed: u64,
    /// Number of blimps.
    pub blimps: usize,
    /// Number of dongles; blimp i is on the channel of dongle i mod D.
    pub dongles: usize,
    /// Wi-Fi channel of each dongle (cycled: 1, 6, 11, 2, 7, 12, …).
    pub channels: Vec<u8>,
    /// Swarm key the blimps are provisioned with (None: unprovisioned blimps).
    pub key: Option<[u8; 32]>,
    /// Swarm id.
    pub swarm: SwarmId,
    /// Arena.
    pub arena: ArenaConfig,
    /// Air.
    pub air: AirConfig,
    /// Sensors.
    pub sensors: SensorConfig,
    /// Camera.
    pub camera: CameraConfig,
    /// Geometric or rendered camera, for every blimp of the run.
    pub camera_kind: CameraKind,
    /// Physical constants of the blimps.
    pub physical: PhysicalSpec,
    /// Blimps power on at random times in [0, boot_spread) s.
    pub boot_spread: f64,
    /// Blimps whose brains speak an older minor protocol version, as (index, minor): a
    /// swarm of mixed firmware (`BlimpConfig::proto_minor`).
    pub older_minor: Vec<(usize, u8)>,
}

impl Default for TwinConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            blimps: 8,
            dongles: 1,
            channels: vec![1, 6, 11, 2, 7, 12, 3, 8, 13, 4, 9, 5, 10],
            key: None,
            swarm: 1,
            arena: ArenaConfig::default(),
            air: AirConfig::default(),
            sensors: SensorConfig::default(),
            camera: CameraConfig::default(),
            camera_kind: CameraKind::Geometric,
            physical: PhysicalSpec::default(),
            boot_spread: 1.0,
            older_minor: Vec::new(),
        }
    }
}

/// MAC of simulated blimp `i` (locally administered).
pub fn blimp_mac(i: usize) -> Mac {
    Mac([0x02, 0x4d, 0x42, 0x00, (i >> 8) as u8, i as u8])
}

/// MAC of simulated dongle `d`.
pub fn dongle_mac(d: usize) -> Mac {
    Mac([0x02, 0x4d, 0x44, 0x00, (d >> 8) as u8, d as u8])
}

/// Something that happened in the twin.
#[derive(Clone, Debug, PartialEq)]
pub enum TwinEvent {
    /// An arena event (capture, delivery, collisions, respawn).
    World(Event),
    /// A dongle was unplugged and rebooted.
    DongleReboot {
        /// Time, s.
        t: f64,
        /// Dongle index.
        dongle: usize,
    },
    /// A blimp's brain was power-cycled in flight.
    BlimpReboot {
        /// Time, s.
        t: f64,
        /// Blimp index.
        blimp: usize,
    },
}

/// One simulated blimp.
pub struct SimBlimp {
    /// Hardware identity.
    pub mac: Mac,
    /// Radio id (1-based index).
    pub radio_id: RadioId,
    /// Channel it listens on.
    pub channel: u8,
    /// The brain.
    pub brain: Blimp<RamFlash>,
    /// Its sensors (faults can be injected through `sensors.faults`).
    pub sensors: SensorSuite,
    /// Its camera.
    pub camera: Camera,
    rx: Vec<RadioRx>,
    prev_vel: Vector3<f64>,
    /// Power-on time, µs (blimps are switched on one after another).
    pub boot_us: u64,
    /// Where it was switched on (its barometer's zero), {W}, m.
    pub launch: Vector3<f64>,
}

/// One simulated dongle.
pub struct SimDongle {
    /// The bridge logic.
    pub core: Dongle,
    /// Its MAC.
    pub mac: Mac,
    host_in: VecDeque<u8>,
    host_out: Vec<u8>,
    /// Outstanding transmission: (end, acknowledged).
    pending: Option<(u64, bool)>,
    /// When the last transmission ended, µs.
    free_at: u64,
    /// Monitor mode: it also hears unicasts between other nodes of its channel.
    sniffing: bool,
}

/// Ground truth of one blimp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlimpTruth {
    /// MAC.
    pub mac: Mac,
    /// Radio id.
    pub radio_id: RadioId,
    /// Position of the centre of mass, m.
    pub pos: Vector3<f64>,
    /// Velocity, m/s.
    pub vel: Vector3<f64>,
    /// Roll, pitch, yaw, rad.
    pub rpy: (f64, f64, f64),
    /// Balloon carried.
    pub carrying: Option<usize>,
    /// Battery state of charge.
    pub soc: f64,
    /// Where it was switched on, m: the point its height is measured from.
    pub launch: Vector3<f64>,
}

impl BlimpTruth {
    /// True height above the launch point, m (what the blimp's height estimate measures).
    pub fn height_above_launch(&self) -> f64 {
        self.pos.z - self.launch.z
    }
}

/// The digital twin.
pub struct Twin {
    cfg: TwinConfig,
    t_us: u64,
    world: World,
    blimps: Vec<SimBlimp>,
    dongles: Vec<SimDongle>,
    air: Air,
    events: Vec<TwinEvent>,
    profile: Option<PhaseTimes>,
    /// The brains' output buffer, reused by every blimp every step (no 4 KiB copies).
    out: Box<StepOutput>,
    /// Scratch: the listeners of the frame being sent.
    listening: Vec<Listener>,
    /// The order the blimps step in, drawn afresh every step: frames that are ready at the
    /// same instant contend for the air in a random order, as CSMA's random backoff makes
    /// them (in index order, the same blimps would always come last on a full channel).
    contention: Rng,
    order: Vec<usize>,
}

/// Wall-clock time spent in each phase of [`Twin::step`], summed over steps (see
/// [`Twin::set_profiling`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// World physics: rigid bodies (semi-implicit Euler), wind, collisions, balloons, events.
    pub world: Duration,
    /// Air: delivering due frames, finding listeners, scheduling transmissions.
    pub air: Duration,
    /// Dongles: the bridge cores' serial and radio handling.
    pub dongles: Duration,
    /// Sensors: IMU, barometer, rangefinder, battery models with noise and faults.
    pub sensors: Duration,
    /// Cameras: geometric projection or rendering plus the real detectors, tracker, iBus.
    pub camera: Duration,
    /// Brains: `mochi_blimp::Blimp::step` (estimator, control, autonomy, radio sealing).
    pub brains: Duration,
    /// Steps measured.
    pub steps: u64,
}

impl PhaseTimes {
    /// Phase names and times, in a fixed order.
    pub fn phases(&self) -> [(&'static str, Duration); 6] {
        [
            ("world physics", self.world),
            ("air/radio", self.air),
            ("dongles", self.dongles),
            ("sensors", self.sensors),
            ("camera/render", self.camera),
            ("brains", self.brains),
        ]
    }

    /// Time in all phases.
    pub fn total(&self) -> Duration {
        self.phases().iter().map(|p| p.1).sum()
    }

    /// Adds another measurement.
    pub fn add(&mut self, o: &PhaseTimes) {
        self.world += o.world;
        self.air += o.air;
        self.dongles += o.dongles;
        self.sensors += o.sensors;
        self.camera += o.camera;
        self.brains += o.brains;
        self.steps += o.steps;
    }

    /// A small table: per phase, µs per simulated second and share of the total.
    pub fn table(&self) -> String {
        use std::fmt::Write as _;
        let total = self.total().as_secs_f64().max(1e-12);
        let sim_s = (self.steps as f64 * STEP_US as f64 * 1e-6).max(1e-12);
        let mut s = String::new();
        let _ = writeln!(s, "phase            µs per sim s   share");
        for (name, d) in self.phases() {
            let _ = writeln!(
                s,
                "{name:<16} {:>12.0}   {:>5.1} %",
                d.as_secs_f64() * 1e6 / sim_s,
                100.0 * d.as_secs_f64() / total
            );
        }
        let _ = writeln!(
            s,
            "{:<16} {:>12.0}   real-time factor {:.0}×",
            "total",
            total * 1e6 / sim_s,
            sim_s / total
        );
        s
    }
}

/// Lap timer for the profile (a no-op when profiling is off).
struct Laps(Option<Instant>);

impl Laps {
    #[inline]
    fn lap(&mut self, d: &mut Duration) {
        if let Some(last) = self.0 {
            let now = Instant::now();
            *d += now - last;
            self.0 = Some(now);
        }
    }
}

fn airframe(p: &BlimpParams) -> Airframe {
    Airframe {
        mass: p.mass as f32,
        buoyancy: p.buoyancy as f32,
        inertia: [p.inertia.x as f32, p.inertia.y as f32, p.inertia.z as f32],
        l_buoy: p.cob_height as f32,
        arm_below: p.arm_drop as f32,
    }
}

impl Twin {
    /// Builds a twin: arena, blimps at random spots of the start square, dongles booted.
    pub fn new(cfg: TwinConfig) -> Self {
        let mut world = World::new(cfg.arena.clone(), cfg.seed);
        let params = BlimpParams::derive(&cfg.physical);
        let ndongles = cfg.dongles.max(1);
        let chan = |d: usize| {
            cfg.channels
                .get(d % cfg.channels.len().max(1))
                .copied()
                .unwrap_or(1)
        };
        let mut blimps = Vec::new();
        let mut boot_rng = stream(cfg.seed, 4);
        for i in 0..cfg.blimps.min(254) {
            let body = world.spawn_blimp(params.clone());
            let launch = world.bodies[body].state.pos;
            let mac = blimp_mac(i);
            let radio_id = (i + 1) as RadioId;
            let mut bc = BlimpConfig::new(mac, radio_id, cfg.swarm);
            bc.key = cfg.key.map(Key::new);
            bc.seed = cfg.seed.wrapping_mul(1000).wrapping_add(i as u64);
            bc.airframe = airframe(&params);
            if let Some(&(_, minor)) = cfg.older_minor.iter().find(|(b, _)| *b == i) {
                bc.proto_minor = minor.min(mochi_proto::PROTO_MINOR);
            }
            let brain = Blimp::new(bc, RamFlash::new());
            let id = 100 + 10 * i as u64;
            blimps.push(SimBlimp {
                mac,
                radio_id,
                channel: chan(i % ndongles),
                brain,
                sensors: SensorSuite::new(cfg.sensors.clone(), stream(cfg.seed, id)),
                camera: Camera::with_kind(
                    cfg.camera.clone(),
                    cfg.camera_kind,
                    stream(cfg.seed, id + 1),
                    cfg.seed.wrapping_mul(1000).wrapping_add(i as u64),
                ),
                rx: Vec::new(),
                prev_vel: Vector3::zeros(),
                boot_us: (boot_rng.unit() * cfg.boot_spread * 1e6) as u64,
                launch,
            });
        }
        let dongles = (0..ndongles)
            .map(|d| {
                let mac = dongle_mac(d);
                let mut dc = DongleConfig::new(mac);
                dc.channel = chan(d);
                SimDongle {
                    core: Dongle::new(dc, 0),
                    mac,
                    host_in: VecDeque::new(),
                    host_out: Vec::new(),
                    pending: None,
                    free_at: 0,
                    sniffing: false,
                }
            })
            .collect();
        let air = Air::new(cfg.air.clone(), stream(cfg.seed, 3));
        let contention = stream(cfg.seed, 5);
        Self {
            cfg,
            t_us: 0,
            world,
            blimps,
            dongles,
            air,
            events: Vec::new(),
            profile: None,
            out: Box::default(),
            listening: Vec::new(),
            contention,
            order: Vec::new(),
        }
    }

    /// Turns the per-phase wall-clock profile on (from zero) or off. It costs a few clock
    /// reads per blimp and step.
    pub fn set_profiling(&mut self, on: bool) {
        self.profile = on.then(PhaseTimes::default);
    }

    /// Time spent per phase since profiling was turned on.
    pub fn phase_times(&self) -> Option<PhaseTimes> {
        self.profile
    }

    /// Configuration.
    pub fn config(&self) -> &TwinConfig {
        &self.cfg
    }

    /// Simulated time, µs.
    pub fn now_us(&self) -> u64 {
        self.t_us
    }

    /// Number of dongles.
    pub fn dongle_count(&self) -> usize {
        self.dongles.len()
    }

    /// The world (ground truth: blimp bodies, balloons, hoops, wind).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, mutable: for embedders that play the human operator of an experiment
    /// (put a captured balloon back, carry a blimp to another spot). Physics only: the
    /// brains are not told.
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// The simulated blimps.
    pub fn blimps(&self) -> &[SimBlimp] {
        &self.blimps
    }

    /// The simulated dongles.
    pub fn dongles(&self) -> &[SimDongle] {
        &self.dongles
    }

    /// Airtime and frame counters of a Wi-Fi channel.
    pub fn channel_stats(&self, channel: u8) -> crate::air::ChannelStats {
        self.air.channel_stats(channel)
    }

    /// Injects sensor faults into blimp `i`.
    pub fn set_faults(&mut self, i: usize, faults: Faults) {
        if let Some(b) = self.blimps.get_mut(i) {
            b.sensors.faults = faults;
        }
    }

    /// Ground truth of every blimp.
    pub fn blimp_truth(&self) -> Vec<BlimpTruth> {
        self.blimps
            .iter()
            .zip(&self.world.bodies)
            .map(|(b, body)| BlimpTruth {
                mac: b.mac,
                radio_id: b.radio_id,
                pos: body.state.pos,
                vel: body.state.vel,
                rpy: body.state.euler(),
                carrying: body.carrying,
                soc: b.sensors.soc(),
                launch: b.launch,
            })
            .collect()
    }

    /// Target balloons (ground truth).
    pub fn balloons(&self) -> &[Balloon] {
        &self.world.balloons
    }

    /// Goal hoops.
    pub fn hoops(&self) -> &[Hoop] {
        &self.world.cfg.hoops
    }

    /// Takes the events since the last call.
    pub fn drain_events(&mut self) -> Vec<TwinEvent> {
        std::mem::take(&mut self.events)
    }

    /// Bytes from the host to dongle `d`'s serial port.
    pub fn write_serial(&mut self, d: usize, bytes: &[u8]) {
        if let Some(x) = self.dongles.get_mut(d) {
            x.host_in.extend(bytes.iter().copied());
        }
    }

    /// Bytes dongle `d` has written to its serial port since the last call.
    pub fn take_serial(&mut self, d: usize) -> Vec<u8> {
        self.dongles
            .get_mut(d)
            .map(|x| std::mem::take(&mut x.host_out))
            .unwrap_or_default()
    }

    /// Unplug dongle `d`: its serial buffers are lost and it reboots (says `Hello` again).
    pub fn unplug(&mut self, d: usize) {
        let now_ms = self.t_us / 1000;
        if let Some(x) = self.dongles.get_mut(d) {
            x.host_in.clear();
            x.host_out.clear();
            x.core.reboot(now_ms);
        }
        self.events.push(TwinEvent::DongleReboot {
            t: self.world.t,
            dongle: d,
        });
    }

    /// Power-cycles blimp `i`'s brain where it floats: it boots again on its own flash (a
    /// new epoch, its frame numbering from the start, its stored parameters), as a blimp
    /// whose battery connector bounced. The body, sensors and camera keep their state.
    pub fn reboot_blimp(&mut self, i: usize) {
        let params = BlimpParams::derive(&self.cfg.physical);
        let (swarm, key, seed) = (self.cfg.swarm, self.cfg.key, self.cfg.seed);
        let Some(b) = self.blimps.get_mut(i) else {
            return;
        };
        let mut bc = BlimpConfig::new(b.mac, b.radio_id, swarm);
        bc.key = key.map(Key::new);
        bc.seed = seed.wrapping_mul(1000).wrapping_add(i as u64);
        bc.airframe = airframe(&params);
        let old = std::mem::replace(&mut b.brain, Blimp::new(bc.clone(), RamFlash::new()));
        b.brain = Blimp::new(bc, old.into_flash());
        b.rx.clear();
        self.events.push(TwinEvent::BlimpReboot {
            t: self.world.t,
            blimp: i,
        });
    }

    /// Puts dongle `d` in monitor mode (`on`) or back: in monitor mode it also hears every
    /// unicast between other nodes of its channel, as an ESP32 in promiscuous mode does (an
    /// attacker's receiver; the bridge firmware never does this).
    pub fn set_sniffing(&mut self, d: usize, on: bool) {
        if let Some(x) = self.dongles.get_mut(d) {
            x.sniffing = on;
        }
    }

    /// Runs until simulated time `t_us` (in whole 5 ms steps).
    pub fn step_until(&mut self, t_us: u64) {
        while self.t_us + STEP_US <= t_us {
            self.step();
        }
    }

    /// Fills `l` with the nodes listening on `channel` (a reused buffer: no allocation per
    /// frame).
    fn listeners(&self, channel: u8, include_blimps: bool, l: &mut Vec<Listener>) {
        l.clear();
        l.extend(
            self.dongles
                .iter()
                .enumerate()
                .filter(|(_, d)| d.core.channel() == channel)
                .map(|(k, d)| Listener {
                    node: Node::Dongle(k),
                    mac: d.mac,
                }),
        );
        if include_blimps {
            for (i, b) in self.blimps.iter().enumerate() {
                if b.channel == channel {
                    l.push(Listener {
                        node: Node::Blimp(i),
                        mac: b.mac,
                    });
                }
            }
        }
    }

    /// One 5 ms step of everything.
    pub fn step(&mut self) {
        let dt = STEP_US as f64 * 1e-6;
        self.t_us += STEP_US;
        let now = self.t_us;
        let now_ms = now / 1000;
        let mut pt = PhaseTimes::default();
        let mut laps = Laps(self.profile.is_some().then(Instant::now));
        // Air events due.
        while let Some(e) = self.air.pop_due(now) {
            match e {
                AirEvent::Deliver {
                    to: Node::Blimp(i),
                    src,
                    rssi,
                    payload,
                } => {
                    if let Some(b) = self.blimps.get_mut(i) {
                        let mut data = heapless::Vec::new();
                        if data.extend_from_slice(&payload).is_ok() {
                            b.rx.push(RadioRx {
                                src_mac: src,
                                data,
                                rssi,
                            });
                        }
                    }
                }
                AirEvent::Deliver {
                    to: Node::Dongle(d),
                    src,
                    rssi,
                    payload,
                } => {
                    if let Some(x) = self.dongles.get_mut(d) {
                        x.core.on_radio_rx(src, rssi, &payload);
                    }
                }
                // Dongle transmissions complete through `SimDongle::pending` (exact end
                // times); blimps do not look at their send results.
                AirEvent::TxDone { .. } => {}
            }
        }
        laps.lap(&mut pt.air);
        // Dongles: serial in, radio out, serial out.
        for d in 0..self.dongles.len() {
            let bytes: Vec<u8> = self.dongles[d].host_in.drain(..).collect();
            self.dongles[d].core.on_serial(&bytes, now_ms);
            // Back-to-back transmissions within the step: the next frame starts when the
            // previous one ended (not at the next 5 ms tick), as the radio's send-done
            // callback would allow.
            loop {
                let x = &mut self.dongles[d];
                if let Some((end, acked)) = x.pending
                    && end <= now
                {
                    x.core.on_radio_done(if acked {
                        RadioResult::Ok
                    } else {
                        RadioResult::NoAck
                    });
                    x.free_at = end;
                    x.pending = None;
                }
                let Some(op) = x.core.poll_radio(now_ms) else {
                    break;
                };
                if let RadioOp::Transmit(tx) = op {
                    let ch = x.core.channel();
                    let start = x.free_at.max(now - STEP_US);
                    let mut l = std::mem::take(&mut self.listening);
                    self.listeners(ch, true, &mut l);
                    let f = Frame {
                        from: Node::Dongle(d),
                        src: self.dongles[d].mac,
                        dst: tx.dst,
                        payload: &tx.payload,
                    };
                    let r = self.air.transmit(start, ch, &f, &l);
                    self.listening = l;
                    let src = self.dongles[d].mac;
                    sniffed(&mut self.dongles, ch, src, tx.dst, &tx.payload);
                    self.dongles[d].pending = Some((r.end_us, r.acked));
                }
            }
            let mut buf = [0u8; MAX_FRAME];
            while let Some(n) = self.dongles[d].core.poll_serial(&mut buf) {
                self.dongles[d].host_out.extend_from_slice(&buf[..n]);
            }
        }
        // (Dongle transmissions are counted with the dongles.)
        laps.lap(&mut pt.dongles);
        // Blimps: sense, think, act.
        let g = self.world.bodies.first().map_or(9.81, |b| b.params.g);
        let inv_dt = 1.0 / dt;
        self.order.clear();
        self.order.extend(0..self.blimps.len());
        self.order.shuffle(&mut self.contention);
        for k in 0..self.order.len() {
            let i = self.order[k];
            let sb = &mut self.blimps[i];
            let body = &self.world.bodies[i];
            let acc_w = (body.state.vel - sb.prev_vel) * inv_dt + Vector3::new(0.0, 0.0, g);
            sb.prev_vel = body.state.vel;
            let r = sb.sensors.sample(&self.world, i, dt);
            // The specific force in {B}, only when the IMU reports (the brain ignores it
            // otherwise).
            let acc_b = if r.imu_fresh {
                body.state.att.inverse_transform_vector(&acc_w)
            } else {
                Vector3::zeros()
            };
            let s = to_brain_sensors(r, acc_b);
            laps.lap(&mut pt.sensors);
            let cam_bytes = self.blimps[i].camera.step(&self.world, i);
            laps.lap(&mut pt.camera);
            if now < self.blimps[i].boot_us {
                // Not switched on yet: motors off, nothing heard, nothing sent.
                self.blimps[i].rx.clear();
                continue;
            }
            let b = &mut self.blimps[i];
            b.brain
                .step_into(now_ms, &s, &cam_bytes, &b.rx, &mut self.out);
            b.rx.clear();
            laps.lap(&mut pt.brains);
            b.camera.receive(&self.out.camera_out);
            let a = self.out.actuators;
            // ESC calibration runs the motors from full throttle down with the propellers
            // off (the operator takes them off first, as the calibration requires): the
            // motors push nothing.
            let props_off = b.brain.flight_state() == FlightState::CalibratingEsc;
            let thrust = if props_off {
                [0.0; 2]
            } else {
                [f64::from(a.motors[0]), f64::from(a.motors[1])]
            };
            self.world.bodies[i].cmd = Actuation {
                thrust,
                tilt: [f64::from(a.tilt[0]), f64::from(a.tilt[1])],
            };
            if !self.out.radio_out.is_empty() {
                let (ch, src) = (self.blimps[i].channel, self.blimps[i].mac);
                // Blimp frames matter only to dongles (blimps drop each other's frames).
                let mut l = std::mem::take(&mut self.listening);
                self.listeners(ch, false, &mut l);
                for tx in &self.out.radio_out {
                    let f = Frame {
                        from: Node::Blimp(i),
                        src,
                        dst: tx.dst,
                        payload: &tx.data,
                    };
                    self.air.transmit(now, ch, &f, &l);
                    sniffed(&mut self.dongles, ch, src, tx.dst, &tx.data);
                }
                self.listening = l;
            }
            laps.lap(&mut pt.air);
        }
        self.world.step(dt);
        for e in self.world.drain_events() {
            self.events.push(TwinEvent::World(e));
        }
        laps.lap(&mut pt.world);
        if let Some(p) = &mut self.profile {
            pt.steps = 1;
            p.add(&pt);
        }
    }
}

/// Hand a copy of a unicast on `channel` from `src` to `dst` to every sniffing dongle of
/// the channel (other than the two ends).
fn sniffed(dongles: &mut [SimDongle], channel: u8, src: Mac, dst: Mac, payload: &[u8]) {
    if dst == Mac::BROADCAST {
        return;
    }
    for x in dongles {
        if x.sniffing && x.core.channel() == channel && x.mac != src && x.mac != dst {
            x.core.on_radio_rx(src, -50, payload);
        }
    }
}

fn to_brain_sensors(r: &SensorReadings, acc_b: Vector3<f64>) -> Sensors {
    let imu = r.imu_fresh;
    let q = r.quat;
    let quat = imu.then_some([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]);
    Sensors {
        baro_alt_m: r.baro_fresh.then_some(r.baro_altitude as f32),
        accel: imu.then_some([acc_b.x as f32, acc_b.y as f32, acc_b.z as f32]),
        gyro: imu.then_some([r.rates[0] as f32, r.rates[1] as f32, r.rates[2] as f32]),
        quat,
        range_cm: Some(r.range.map_or(999.0, |d| (d * 100.0) as f32)),
        battery_v: Some(r.battery_voltage as f32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mochi_proto::frame::FrameDecoder;
    use mochi_proto::radio::Body;
    use mochi_proto::serial::DongleToHost;
    use std::collections::BTreeSet;

    const KEY: [u8; 32] = [7; 32];

    fn host_messages(
        t: &mut Twin,
        d: usize,
        dec: &mut FrameDecoder<DongleToHost>,
    ) -> Vec<DongleToHost> {
        let mut out = vec![];
        dec.feed_slice(&t.take_serial(d), |r| {
            if let Ok(m) = r {
                out.push(m);
            }
        });
        out
    }

    #[test]
    fn blimps_heartbeat_through_the_dongle_sealed_with_the_key() {
        let mut t = Twin::new(TwinConfig {
            blimps: 4,
            key: Some(KEY),
            ..TwinConfig::default()
        });
        let mut dec = FrameDecoder::new();
        t.step_until(3_000_000);
        let msgs = host_messages(&mut t, 0, &mut dec);
        assert!(
            matches!(msgs.first(), Some(DongleToHost::Hello(_))),
            "{:?}",
            msgs.first()
        );
        let key = Key::new(KEY);
        let mut seen = BTreeSet::new();
        for m in &msgs {
            if let DongleToHost::Received { payload, .. } = m
                && let Ok((h, Body::Heartbeat(_))) = mochi_proto::auth::open(&key, payload)
            {
                seen.insert(h.src);
            }
        }
        assert_eq!(seen, (1..=4).collect::<BTreeSet<u8>>());
    }

    #[test]
    fn same_seed_same_run_bit_for_bit() {
        let run = |seed: u64| {
            let cfg = TwinConfig {
                seed,
                blimps: 3,
                key: Some(KEY),
                ..TwinConfig::default()
            };
            let mut t = Twin::new(cfg);
            let mut bytes = vec![];
            for k in 1..=20 {
                t.step_until(k * 200_000);
                bytes.extend(t.take_serial(0));
            }
            let truth: Vec<u64> = t
                .blimp_truth()
                .iter()
                .flat_map(|b| {
                    [
                        b.pos.x.to_bits(),
                        b.pos.y.to_bits(),
                        b.pos.z.to_bits(),
                        b.rpy.2.to_bits(),
                    ]
                })
                .collect();
            (bytes, truth)
        };
        let a = run(5);
        let b = run(5);
        assert_eq!(a, b);
        let c = run(6);
        assert_ne!(a.1, c.1);
    }
}

#[cfg(test)]
mod more_tests {
    use super::*;

    #[test]
    fn unplug_reboots_the_dongle_and_is_an_event() {
        let mut t = Twin::new(TwinConfig {
            blimps: 1,
            ..TwinConfig::default()
        });
        t.step_until(100_000);
        t.take_serial(0);
        t.unplug(0);
        // The blimp rests on the floor at launch (a floor contact): only the dongle's events.
        let ev: Vec<_> = t
            .drain_events()
            .into_iter()
            .filter(|e| !matches!(e, TwinEvent::World(_)))
            .collect();
        assert!(
            matches!(ev.as_slice(), [TwinEvent::DongleReboot { dongle: 0, .. }]),
            "{ev:?}"
        );
        t.step_until(200_000);
        let mut dec = mochi_proto::frame::FrameDecoder::<mochi_proto::serial::DongleToHost>::new();
        let mut hello = false;
        dec.feed_slice(&t.take_serial(0), |m| {
            hello |= matches!(m, Ok(mochi_proto::serial::DongleToHost::Hello(_)))
        });
        assert!(hello);
        assert_eq!(t.dongles()[0].core.extra_stats().reboots, 1);
    }

    #[test]
    fn world_events_reach_the_embedder_and_faults_reach_the_sensors() {
        let mut t = Twin::new(TwinConfig {
            blimps: 2,
            ..TwinConfig::default()
        });
        // Throw blimp 1 at blimp 0.
        let p0 = t.world.bodies[0].state.pos;
        t.world.bodies[1].state.pos = p0 + Vector3::new(2.0, 0.0, 0.0);
        t.world.bodies[1].state.vel = Vector3::new(-1.0, 0.0, 0.0);
        t.set_faults(
            0,
            Faults {
                imu_stalled: true,
                ..Faults::default()
            },
        );
        t.step_until(2_000_000);
        let ev = t.drain_events();
        assert!(
            ev.iter().any(|e| matches!(
                e,
                TwinEvent::World(Event::BlimpCollision { a: 0, b: 1, .. })
            )),
            "{ev:?}"
        );
        // The brain notices the stalled IMU; the healthy blimp does not.
        let f0 = t.blimps()[0].brain.estimate().faults;
        let f1 = t.blimps()[1].brain.estimate().faults;
        assert_ne!(f0 & mochi_blimp::estimate::FAULT_IMU_STALLED, 0);
        assert_eq!(f1 & mochi_blimp::estimate::FAULT_IMU_STALLED, 0);
    }

    #[test]
    fn profiling_counts_every_step_and_changes_nothing() {
        let run = |profile: bool| {
            let mut t = Twin::new(TwinConfig {
                blimps: 3,
                key: Some([3; 32]),
                ..TwinConfig::default()
            });
            t.set_profiling(profile);
            t.step_until(2_000_000);
            let truth: Vec<u64> = t.blimp_truth().iter().map(|b| b.pos.x.to_bits()).collect();
            (t.take_serial(0), truth, t.phase_times())
        };
        let (bytes_a, truth_a, off) = run(false);
        let (bytes_b, truth_b, on) = run(true);
        assert_eq!((bytes_a, truth_a), (bytes_b, truth_b));
        assert!(off.is_none());
        let p = on.unwrap();
        assert_eq!(p.steps, 400);
        assert!(p.world > Duration::ZERO && p.brains > Duration::ZERO);
        assert!(p.sensors > Duration::ZERO && p.camera > Duration::ZERO);
        let table = p.table();
        for (name, _) in p.phases() {
            assert!(table.contains(name), "{table}");
        }
    }
}
