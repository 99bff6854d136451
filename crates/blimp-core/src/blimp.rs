//! [`Blimp`]: one blimp's brain, stepped at the control rate (200 Hz) with the time, the
//! sensors, the camera's UART bytes and the radio frames received since the last step; it
//! returns actuator commands, bytes for the camera and radio frames to send.
//!
//! Radio: every frame is opened with the swarm key (truncated HMAC), checked against a replay
//! window (one for frames addressed to this blimp, one for broadcasts, both with the station
//! epoch floor persisted in flash), and run through the station [`PeerLink`] (seq/ack) when
//! unicast. Duplicates are acknowledged, never acted on. Every frame sent carries the current
//! acks; a unicast command that gets no reply in the same step is answered with an `Ack`.
//! Reports go to the dongle MAC named by the station's latest authentic `StationHello`
//! (broadcast until one is heard), never to the MAC a frame arrived from (except in a brain
//! configured to speak protocol 1.0, [`BlimpConfig::proto_minor`], for the twin's
//! mixed-version swarms).
//! Frames that fail are counted by reason ([`DropStats`]); the heartbeat carries the total.
//! The blimp's own boot epoch comes from the flash store, which bumps and persists it at
//! boot; if that failed the blimp seals nothing (and reports the `FLASH` fault).
//!
//! Identity: [`Blimp::provision_usb`] (USB only, safe state only) writes the swarm key, swarm
//! id, radio id and name to the store's identity sectors; [`Blimp::new`] uses that stored
//! identity unless the configuration brings its own key (the twin), in which case the
//! configuration's key, swarm id and radio id win.

use crate::autonomy::{Percept, Rng, Target};
use crate::camera::CameraLink;
use crate::config::{BlimpConfig, MixerKind, Tuning};
use crate::control::{Controller, Setpoint};
use crate::estimate::{
    Estimator, FAULT_BARO_STALLED, FAULT_IMU_STALLED, FAULT_UNCALIBRATED, Sensors,
};
use crate::math::{clamp, finite_or};
use crate::mix::{bicopter, differential};
use crate::store::{Flash, Store, StoreError};
use crate::supervisor::{Drive, Phase, Request, Supervisor, Vitals};
use mochi_params::{COUNT, Params, param_flags};
use mochi_proto::auth::{AuthKey, Key, OpenError, ReplayWindow, TxCounter, authenticate_with};
use mochi_proto::ibus::CameraMode;
use mochi_proto::ids::{BROADCAST_ID, Mac, RadioId, STATION_ID, SwarmId, is_blimp_id};
use mochi_proto::peer::{PeerLink, RxVerdict};
use mochi_proto::radio::{
    Bank, Body, CameraGrid, GRID_COLS, GRID_ROWS, Heartbeat, Kind, MAX_PARAM_VALUES,
    MAX_RADIO_FRAME, PARAM_PAGE, ParamBatchResult, ParamRead, ParamResult, ParamSetBatch,
    ParamValues, ServiceResult, Telemetry, Value, faults,
};
use mochi_proto::usb::{HostToBlimpUsb, Provision, ProvisionCode};

/// Results of the latest parameter batches a brain keeps to answer a retransmitted batch
/// with the result it gave the first time (docs/protocol.md §6.5).
pub const BATCH_RESULTS_KEPT: usize = 8;

/// A step gap above this (twice the 200 Hz period) counts as an overrun, s.
pub const OVERRUN_S: f32 = 0.010;

/// Most radio frames one step can emit.
pub const MAX_TX_PER_STEP: usize = 16;

/// A radio frame received since the last step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RadioRx {
    /// Sender's MAC (the dongle).
    pub src_mac: Mac,
    /// The ESP-NOW payload (≤ 250 bytes).
    pub data: heapless::Vec<u8, MAX_RADIO_FRAME>,
    /// Received signal strength, dBm.
    pub rssi: i8,
}

/// A radio frame to send.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RadioTx {
    /// Destination MAC: the station's dongle named by its latest authentic
    /// [`Body::StationHello`], or broadcast if none yet.
    pub dst: Mac,
    /// The sealed frame (≤ 250 bytes).
    pub data: heapless::Vec<u8, MAX_RADIO_FRAME>,
}

/// Actuator commands.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Actuators {
    /// ESC pulse widths, µs (1100 = off).
    pub motors_us: [u16; 2],
    /// Servo commands, degrees 0–180. Bicopter: servo 0 tilts rotor 1, servo 1 (mirrored)
    /// rotor 2. Differential: servo 0 is the reel, servo 1 the shared tilt.
    pub servos_deg: [f32; 2],
    /// Unit motor commands 0..1 behind `motors_us`.
    pub motors: [f32; 2],
    /// Rotor tilt angles α_i, rad, behind the servo commands (0 when parked).
    pub tilt: [f32; 2],
}

/// What one step produces.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutput {
    /// Actuator commands.
    pub actuators: Actuators,
    /// Bytes for the camera UART (camera mode byte).
    pub camera_out: heapless::Vec<u8, 8>,
    /// Radio frames to send.
    pub radio_out: heapless::Vec<RadioTx, MAX_TX_PER_STEP>,
}

/// Radio frames dropped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DropStats {
    /// No key provisioned.
    pub no_key: u32,
    /// Too short / too long.
    pub malformed: u32,
    /// Other protocol major version.
    pub version: u32,
    /// Tag mismatch (forged or another key).
    pub bad_tag: u32,
    /// Another swarm, or addressed to another blimp, or not from the station.
    pub not_for_us: u32,
    /// Replay window refused it.
    pub replayed: u32,
    /// Authentic but unknown kind.
    pub unknown_kind: u32,
    /// Authentic but the body does not decode.
    pub decode: u32,
    /// A provisioning message arrived by radio (refused: USB only).
    pub provision_by_radio: u32,
    /// A seq seen before (acknowledged, not acted on).
    pub duplicates: u32,
    /// Outgoing frames that could not be sealed or queued.
    pub tx_failed: u32,
}

impl DropStats {
    /// All receive drops (the heartbeat's `drops`).
    pub fn total(&self) -> u32 {
        self.no_key
            .wrapping_add(self.malformed)
            .wrapping_add(self.version)
            .wrapping_add(self.bad_tag)
            .wrapping_add(self.not_for_us)
            .wrapping_add(self.replayed)
            .wrapping_add(self.unknown_kind)
            .wrapping_add(self.decode)
            .wrapping_add(self.provision_by_radio)
    }
}

/// A report schedule: due at the first step, then every period after it, so its timing is
/// the blimp's own (blimps that boot at different times never send in lockstep).
struct Periodic {
    period_ms: u64,
    /// None until the first step.
    next_ms: Option<u64>,
}

impl Periodic {
    fn new(hz: u8) -> Self {
        Self {
            period_ms: period(hz),
            next_ms: None,
        }
    }
    fn set_hz(&mut self, hz: u8) {
        self.period_ms = period(hz);
    }
    fn due(&mut self, now: u64) -> bool {
        let next = self.next_ms.unwrap_or(now);
        if self.period_ms == 0 || now < next {
            return false;
        }
        self.next_ms = Some(if now - next > self.period_ms {
            now.saturating_add(self.period_ms)
        } else {
            next.saturating_add(self.period_ms)
        });
        true
    }
}

/// Checks one value for `id` against the table and the blimp's state (`safe`: disarmed or
/// landed) and sets it in `bank` (the active bank or a copy of it).
fn set_checked(bank: &mut Params, id: u16, value: Value, safe: bool) -> ParamResult {
    match mochi_params::def(id) {
        None => ParamResult::UnknownId,
        Some(d) if d.flags & param_flags::READ_ONLY != 0 => ParamResult::ReadOnly,
        Some(d) if d.flags & param_flags::SAFE_ONLY != 0 && !safe => ParamResult::NotSafe,
        Some(_) => match bank.set(id, value) {
            Ok(()) => ParamResult::Ok,
            Err(e) => e,
        },
    }
}

fn period(hz: u8) -> u64 {
    if hz == 0 { 0 } else { 1000 / u64::from(hz) }
}

/// One blimp's brain. `F` is the flash the parameter store lives in.
pub struct Blimp<F: Flash> {
    cfg: BlimpConfig,
    flash: F,
    store: Store,
    epoch_ok: bool,
    active: Params,
    /// `active.hash()`, kept current by every change of `active` (sent in each heartbeat).
    active_hash: u32,
    tuning: Tuning,
    est: Estimator,
    ctrl: Controller,
    sup: Supervisor,
    cam: CameraLink,
    rng: Rng,
    /// The swarm key, HMAC state pre-keyed (frames cost only their own SHA-256 blocks).
    key: Option<AuthKey>,
    swarm: SwarmId,
    id: RadioId,
    station_mac: Option<Mac>,
    /// Version byte of the frames this brain seals ([`BlimpConfig::proto_minor`]).
    proto: u8,
    peer: PeerLink,
    tx: TxCounter,
    win_unicast: ReplayWindow,
    win_broadcast: ReplayWindow,
    drops: DropStats,
    rx_count: u32,
    tx_count: u32,
    hb: Periodic,
    telem: Periodic,
    grid: Periodic,
    last_ms: Option<u64>,
    boot_ms: Option<u64>,
    servo_hold: [f32; 2],
    tilt_ema: f32,
    last_act: Actuators,
    lease_lapsed_flag: bool,
    lapses_seen: u32,
    boot_esc_cal: bool,
    last_epoch_save_ms: u64,
    overruns: u16,
    overrun_flag: bool,
    /// Results of the latest parameter batches, oldest first.
    batch_results: heapless::Deque<ParamBatchResult, BATCH_RESULTS_KEPT>,
}

impl<F: Flash> Blimp<F> {
    /// Boots a blimp: reads the stored parameters and epochs from `flash` (bumping and
    /// persisting the boot epoch), and starts in `Booting`.
    ///
    /// Identity: when `config.key` is `None`, the provisioned identity stored in `flash`
    /// (if any) supplies key, swarm id and radio id; when `config.key` is `Some`, the
    /// configuration's key, swarm id and radio id are used as given.
    pub fn new(mut config: BlimpConfig, mut flash: F) -> Self {
        let (store, report) = Store::boot(&mut flash);
        if config.key.is_none()
            && let Some(p) = &report.identity
        {
            config.key = Some(Key::new(p.swarm_key));
            config.swarm = p.swarm;
            config.radio_id = p.blimp_id;
        }
        let active = report.params.clone();
        let tuning = Tuning::from_params(&active, &config);
        let active_hash = active.hash();
        let station_floor = report.station_epoch;
        let boot_esc_cal = active.bool(mochi_params::ids::ESC_CALIBRATE);
        let mut sup = Supervisor::new();
        sup.esc_cal_at_boot = boot_esc_cal;
        Self {
            key: config.key.as_ref().map(Key::keyed),
            swarm: config.swarm,
            id: config.radio_id,
            rng: Rng::new(config.seed),
            est: Estimator::new(tuning.estimator),
            ctrl: Controller::default(),
            sup,
            cam: CameraLink::new(CameraMode::Balloon),
            station_mac: None,
            proto: (mochi_proto::PROTO_MAJOR << 4) | (config.proto_minor & 0x0f),
            peer: PeerLink::new(),
            tx: TxCounter::new(report.epoch),
            epoch_ok: report.epoch_saved.is_ok(),
            win_unicast: ReplayWindow::with_floor(station_floor),
            win_broadcast: ReplayWindow::with_floor(station_floor),
            drops: DropStats::default(),
            rx_count: 0,
            tx_count: 0,
            hb: Periodic::new(tuning.rates.hb_hz),
            telem: Periodic::new(tuning.rates.telem_hz),
            grid: Periodic::new(tuning.rates.grid_hz),
            last_ms: None,
            boot_ms: None,
            servo_hold: [tuning.output.park_deg; 2],
            tilt_ema: 0.0,
            last_act: Actuators::default(),
            lease_lapsed_flag: false,
            lapses_seen: 0,
            boot_esc_cal,
            last_epoch_save_ms: 0,
            overruns: 0,
            overrun_flag: false,
            batch_results: heapless::Deque::new(),
            cfg: config,
            flash,
            store,
            active,
            tuning,
            active_hash,
        }
    }

    /// The active parameter set.
    pub fn params(&self) -> &Params {
        &self.active
    }

    /// The stored parameter set (flash).
    pub fn stored_params(&self) -> &Params {
        self.store.stored()
    }

    /// Current flight state.
    pub fn flight_state(&self) -> mochi_proto::radio::FlightState {
        self.sup.flight_state()
    }

    /// The supervisor (phase, requested mode, mission).
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }

    /// The current estimate.
    pub fn estimate(&self) -> &crate::estimate::Estimate {
        self.est.estimate()
    }

    /// Receive drop counters.
    pub fn drops(&self) -> &DropStats {
        &self.drops
    }

    /// Control-loop overruns (step gaps over 10 ms) since boot.
    pub fn overruns(&self) -> u16 {
        self.overruns
    }

    /// Frames accepted / sent.
    pub fn radio_counts(&self) -> (u32, u32) {
        (self.rx_count, self.tx_count)
    }

    /// This boot's epoch.
    pub fn boot_epoch(&self) -> u32 {
        self.tx.epoch()
    }

    /// Radio id in use.
    pub fn radio_id(&self) -> RadioId {
        self.id
    }

    /// The flash (tests and the twin inspect it).
    pub fn flash(&self) -> &F {
        &self.flash
    }

    /// Gives the flash back (e.g. to reboot the blimp on the same flash).
    pub fn into_flash(self) -> F {
        self.flash
    }

    /// The tuning derived from the active parameters.
    pub fn tuning(&self) -> &Tuning {
        &self.tuning
    }

    /// The provisioned identity stored in flash (what the next boot uses), `None` if never
    /// provisioned. It contains the swarm key: never log or send it.
    pub fn stored_identity(&self) -> Option<&Provision> {
        self.store.identity()
    }

    /// The provisioned name from flash (`None` if never provisioned).
    pub fn name(&self) -> Option<&str> {
        self.store.identity().map(|p| p.name.as_str())
    }

    /// True when a swarm key is in use (provisioned, or given by the configuration).
    pub fn has_key(&self) -> bool {
        self.key.is_some()
    }

    /// Swarm id in use.
    pub fn swarm(&self) -> SwarmId {
        self.swarm
    }

    /// Provisioning from the blimp's own USB (never from the radio): swarm key, swarm id,
    /// radio id and name, written to the store's identity sectors (power-cut safe, read
    /// back) and then used at once. Only while the motors cannot run under control:
    /// disarmed, landed, e-stopped, or still booting/arming on the bench; otherwise
    /// [`ProvisionCode::NotSafe`]. [`ProvisionCode::FlashError`] when the write or the read
    /// back failed (the blimp then keeps its previous identity in RAM; the next boot reads
    /// the previous one too, unless the cut fell after the commit word).
    pub fn provision_usb(&mut self, p: Provision) -> ProvisionCode {
        if !is_blimp_id(p.blimp_id) {
            return ProvisionCode::InvalidId;
        }
        if p.name.is_empty() {
            return ProvisionCode::InvalidName;
        }
        if !(self.sup.is_safe() || matches!(self.sup.phase, Phase::Booting | Phase::Arming { .. }))
        {
            return ProvisionCode::NotSafe;
        }
        if self.store.provision(&mut self.flash, &p).is_err() {
            return ProvisionCode::FlashError;
        }
        self.key = Some(Key::new(p.swarm_key).keyed());
        self.swarm = p.swarm;
        self.id = p.blimp_id;
        self.peer = PeerLink::new();
        self.win_unicast = ReplayWindow::with_floor(self.store.station_epoch());
        self.win_broadcast = ReplayWindow::with_floor(self.store.station_epoch());
        ProvisionCode::Ok
    }

    fn percept(&self, now: u64) -> Percept {
        let e = self.est.estimate();
        Percept {
            now_ms: now,
            height: e.height,
            yaw: e.yaw,
            range_cm: e.range_cm,
            seen: self.cam.seen(now, self.tuning.rates.det_lost_ms),
        }
    }

    fn retune(&mut self) {
        self.active_hash = self.active.hash();
        self.tuning = Tuning::from_params(&self.active, &self.cfg);
        self.est.set_config(self.tuning.estimator);
        self.hb.set_hz(self.tuning.rates.hb_hz);
        self.telem.set_hz(self.tuning.rates.telem_hz);
        self.grid.set_hz(self.tuning.rates.grid_hz);
    }

    /// One control step. `now_ms` is monotonic milliseconds (any origin).
    ///
    /// Returns the output by value; [`Blimp::step_into`] fills a caller's buffer instead
    /// (a [`StepOutput`] holds up to [`MAX_TX_PER_STEP`] frames, about 4 KiB).
    pub fn step(
        &mut self,
        now_ms: u64,
        sensors: &Sensors,
        camera_in: &[u8],
        radio_in: &[RadioRx],
    ) -> StepOutput {
        let mut out = StepOutput::default();
        self.step_into(now_ms, sensors, camera_in, radio_in, &mut out);
        out
    }

    /// As [`Blimp::step`], writing into `out` (cleared first): the allocation-free, copy-free
    /// form for loops that step many blimps (the twin).
    pub fn step_into(
        &mut self,
        now_ms: u64,
        sensors: &Sensors,
        camera_in: &[u8],
        radio_in: &[RadioRx],
        out: &mut StepOutput,
    ) {
        out.actuators = Actuators::default();
        out.camera_out.clear();
        out.radio_out.clear();
        let boot = *self.boot_ms.get_or_insert(now_ms);
        let dt = self
            .last_ms
            .map_or(0.005, |t| now_ms.saturating_sub(t) as f32 * 1e-3);
        self.last_ms = Some(now_ms);
        // A gap of more than twice the 5 ms period counts as a control-loop overrun.
        if dt > OVERRUN_S {
            self.overruns = self.overruns.saturating_add(1);
            self.overrun_flag = true;
        }
        self.est.update(now_ms, sensors);

        for rx in radio_in {
            self.receive(now_ms, boot, rx, out);
        }

        // Camera mode follows the mission's target.
        let want = match self.sup.mission.target {
            Target::Balloon => CameraMode::Balloon,
            Target::Goal => self.tuning.goal_mode,
        };
        self.cam.set_mode(want);
        self.cam.step(
            now_ms,
            camera_in,
            self.tuning.rates.cam_resend_ms,
            &mut out.camera_out,
        );

        let x = self.percept(now_ms);
        let e = *self.est.estimate();
        let vitals = Vitals {
            calibrated: e.calibrated,
            battery_v: e.battery_v,
        };
        let mut done = None;
        let drive = self.sup.step(
            &self.tuning.safety,
            &self.tuning.auto,
            &mut self.rng,
            &x,
            &vitals,
            &mut done,
        );
        if self.sup.lease_lapses() != self.lapses_seen {
            self.lapses_seen = self.sup.lease_lapses();
            self.lease_lapsed_flag = true;
        }
        if let Some(status) = done {
            if self.boot_esc_cal {
                self.boot_esc_cal = false;
                let _ = self
                    .active
                    .set_bool(mochi_params::ids::ESC_CALIBRATE, false);
                self.active_hash = self.active.hash();
                let _ = self.store.commit(&mut self.flash, &self.active);
            }
            let request = self
                .sup
                .last_service
                .unwrap_or(mochi_proto::radio::ServiceRequest::CalibrateEsc);
            self.send(&Body::ServiceResult(ServiceResult { request, status }), out);
        }
        let act = self.output(drive, dt);
        self.last_act = act;
        out.actuators = act;

        self.periodic(now_ms, boot, out);

        // Persist a raised station epoch floor, only in a safe state, at most every 10 s.
        if self.sup.is_safe()
            && self.store.station_epoch_dirty()
            && now_ms.saturating_sub(self.last_epoch_save_ms) >= 10_000
        {
            self.last_epoch_save_ms = now_ms;
            let _ = self.store.save_epochs(&mut self.flash);
        }
    }

    fn output(&mut self, drive: Drive, dt: f32) -> Actuators {
        let o = &self.tuning.output;
        let park = o.park_deg;
        match drive {
            Drive::Off => {
                self.ctrl.reset();
                self.servo_hold = [park; 2];
                Actuators {
                    motors_us: [o.thrust.us_min; 2],
                    servos_deg: [park; 2],
                    motors: [0.0; 2],
                    tilt: [0.0; 2],
                }
            }
            Drive::Raw { motors, servos_deg } => {
                self.ctrl.reset();
                let m = [clamp(motors[0], 0.0, 1.0), clamp(motors[1], 0.0, 1.0)];
                let s = servos_deg.unwrap_or([park; 2]);
                self.servo_hold = s;
                Actuators {
                    motors_us: [o.thrust.us_from_unit(m[0]), o.thrust.us_from_unit(m[1])],
                    servos_deg: [clamp(s[0], 0.0, 180.0), clamp(s[1], 0.0, 180.0)],
                    motors: m,
                    tilt: [0.0; 2],
                }
            }
            Drive::Fly { cmd, aux } => {
                let sp = Setpoint {
                    height: cmd.height,
                    yaw: cmd.yaw,
                    forward: cmd.forward,
                    height_enabled: self.tuning.z_en,
                    yaw_enabled: self.tuning.yaw_en,
                };
                let f_max = o.geometry.f_max.max(1e-6);
                let gains = &self.tuning.control;
                let yaw = if o.mixer == MixerKind::Differential {
                    gains
                        .yaw
                        .boosted(o.yaw_boost, cmd.forward, o.limits.fx_max / f_max)
                } else {
                    gains.yaw
                };
                let req = self
                    .ctrl
                    .step_with_yaw(gains, &yaw, self.est.estimate(), &sp, dt);
                let req = o.limits.apply(req);
                let (rotors, servos) = match o.mixer {
                    MixerKind::Bicopter => {
                        let r = bicopter(req, &o.geometry);
                        let mut extra = o.pitch_offset_deg.to_radians();
                        if self.tuning.control.pitch_enabled {
                            extra += self.est.estimate().pitch * o.pitch_invert;
                        }
                        let s = [
                            o.servo.command_deg(r.alpha[0] + extra, false),
                            o.servo.command_deg(r.alpha[1] + extra, true),
                        ];
                        (r, s)
                    }
                    MixerKind::Differential => {
                        let r = differential(req, &o.geometry);
                        let g = clamp(o.tilt_gamma, 0.0, 0.99);
                        self.tilt_ema = g * self.tilt_ema + (1.0 - g) * r.alpha[0];
                        let reel = 90.0 + clamp(aux, -1.0, 1.0) * o.reel_speed * 90.0;
                        (
                            r,
                            [
                                clamp(reel, 0.0, 180.0),
                                o.servo.command_deg(self.tilt_ema, false),
                            ],
                        )
                    }
                };
                let lo = if o.mixer == MixerKind::Differential {
                    o.motor_min
                } else {
                    0.0
                };
                let m = [
                    clamp(rotors.f[0] / f_max, lo, 1.0),
                    clamp(rotors.f[1] / f_max, lo, 1.0),
                ];
                for (held, new) in self.servo_hold.iter_mut().zip(servos) {
                    if libm::fabsf(new - *held) >= o.move_min_deg {
                        *held = new;
                    }
                }
                Actuators {
                    motors_us: [o.thrust.us_from_unit(m[0]), o.thrust.us_from_unit(m[1])],
                    servos_deg: self.servo_hold,
                    motors: m,
                    tilt: rotors.alpha,
                }
            }
        }
    }

    fn send(&mut self, body: &Body, out: &mut StepOutput) -> bool {
        let Some(key) = self.key.as_ref() else {
            return false;
        };
        if !self.epoch_ok {
            self.drops.tx_failed = self.drops.tx_failed.wrapping_add(1);
            return false;
        }
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let sealed = self.peer.seal_new_as(
            self.proto,
            key,
            &mut self.tx,
            self.swarm,
            self.id,
            STATION_ID,
            body,
            &mut buf,
        );
        let Ok((n, _seq)) = sealed else {
            self.drops.tx_failed = self.drops.tx_failed.wrapping_add(1);
            return false;
        };
        let mut data = heapless::Vec::new();
        let ok = data.extend_from_slice(&buf[..n]).is_ok()
            && out
                .radio_out
                .push(RadioTx {
                    dst: self.station_mac.unwrap_or(Mac::BROADCAST),
                    data,
                })
                .is_ok();
        if ok {
            self.tx_count = self.tx_count.wrapping_add(1);
        } else {
            self.drops.tx_failed = self.drops.tx_failed.wrapping_add(1);
        }
        ok
    }

    fn refused_provision(data: &[u8]) -> bool {
        let mut buf = [0u8; MAX_RADIO_FRAME];
        let n = data.len().min(buf.len());
        buf[..n].copy_from_slice(&data[..n]);
        let end = buf[..n].iter().position(|b| *b == 0).unwrap_or(n);
        let framed = mochi_proto::frame::decode::<HostToBlimpUsb>(&mut buf[..end]);
        let raw = postcard::from_bytes::<HostToBlimpUsb>(data);
        matches!(framed, Ok(HostToBlimpUsb::Provision(_)))
            || matches!(raw, Ok(HostToBlimpUsb::Provision(_)))
    }

    fn receive(&mut self, now: u64, boot: u64, rx: &RadioRx, out: &mut StepOutput) {
        let d = &mut self.drops;
        let data = rx.data.as_slice();
        let radio_major = data
            .first()
            .map(|&b| mochi_proto::version::split_proto_byte(b).0);
        if radio_major != Some(mochi_proto::PROTO_MAJOR) && Self::refused_provision(data) {
            d.provision_by_radio = d.provision_by_radio.wrapping_add(1);
            return;
        }
        let Some(key) = self.key.as_ref() else {
            d.no_key = d.no_key.wrapping_add(1);
            return;
        };
        let (h, raw) = match authenticate_with(key, data) {
            Ok(v) => v,
            Err(e) => {
                match e {
                    OpenError::Truncated | OpenError::TooLong => {
                        d.malformed = d.malformed.wrapping_add(1)
                    }
                    OpenError::Version(_) => d.version = d.version.wrapping_add(1),
                    _ => d.bad_tag = d.bad_tag.wrapping_add(1),
                }
                return;
            }
        };
        if h.swarm != self.swarm || h.src != STATION_ID || !h.is_for(self.id) {
            d.not_for_us = d.not_for_us.wrapping_add(1);
            return;
        }
        let unicast = h.dst != BROADCAST_ID;
        let win = if unicast {
            &mut self.win_unicast
        } else {
            &mut self.win_broadcast
        };
        if win.accept(h.epoch, h.counter).is_err() {
            d.replayed = d.replayed.wrapping_add(1);
            return;
        }
        self.store.note_station_epoch(h.epoch);
        let minor = self.proto & 0x0f;
        if minor < mochi_proto::version::STATION_HELLO_SINCE {
            // A 1.0 blimp replies to whoever delivered the last authentic frame.
            self.station_mac = Some(rx.src_mac);
        }
        // A brain of an older minor does not know the kinds added after it.
        if Kind::from_u8(h.kind).is_some_and(|k| k.since() > minor) {
            d.unknown_kind = d.unknown_kind.wrapping_add(1);
            return;
        }
        let body = match Body::decode(h.kind, raw) {
            Ok(b) => b,
            Err(mochi_proto::radio::BodyDecodeError::UnknownKind(_)) => {
                d.unknown_kind = d.unknown_kind.wrapping_add(1);
                return;
            }
            Err(_) => {
                d.decode = d.decode.wrapping_add(1);
                return;
            }
        };
        if unicast {
            let verdict = self.peer.receive(&h).verdict;
            if verdict != RxVerdict::New {
                self.drops.duplicates = self.drops.duplicates.wrapping_add(1);
                match body {
                    // Answered again with the result of the first time: not applied twice.
                    Body::ParamSetBatch(b) => match self.batch_result_of(&b) {
                        Some(r) => {
                            self.send(&Body::ParamBatchResult(r), out);
                        }
                        None => {
                            self.send(&Body::Ack, out);
                        }
                    },
                    // Reading changes nothing: answered again.
                    Body::ParamRead(r) => self.param_values(r, out),
                    Body::Ack | Body::Control(_) => {}
                    _ => {
                        self.send(&Body::Ack, out);
                    }
                }
                return;
            }
        }
        self.rx_count = self.rx_count.wrapping_add(1);
        let sent_before = out.radio_out.len();
        self.handle(now, boot, body, out);
        let needs_ack = unicast && out.radio_out.len() == sent_before;
        if needs_ack
            && !matches!(h.kind, k if k == mochi_proto::radio::Kind::Ack as u8 || k == mochi_proto::radio::Kind::Control as u8)
        {
            self.send(&Body::Ack, out);
        }
    }

    fn param_value(&mut self, id: u16, bank: Bank, result: ParamResult, out: &mut StepOutput) {
        let value = match bank {
            Bank::Default => Params::defaults().get(id),
            Bank::Active => self.active.get(id),
            Bank::Stored => self.store.stored().get(id),
        };
        let (value, result) = match value {
            Some(v) => (v, result),
            None => (Value::I32(0), ParamResult::UnknownId),
        };
        self.send(
            &Body::ParamValue {
                id,
                bank,
                value,
                result,
            },
            out,
        );
    }

    /// Applies a batch all or nothing: every entry is checked on a copy of the active bank,
    /// which replaces the active bank only if every entry passed.
    fn apply_batch(&mut self, b: &ParamSetBatch) -> ParamBatchResult {
        let safe = self.sup.is_safe();
        let mut next = self.active.clone();
        let mut previous = heapless::Vec::new();
        let mut refusal = None;
        for e in &b.entries {
            let before = next.get(e.id).unwrap_or(Value::I32(0));
            let r = set_checked(&mut next, e.id, e.value, safe);
            if r != ParamResult::Ok {
                refusal = Some((r, e.id));
                break;
            }
            // Capacity: `entries` and `previous` hold the same number of items.
            let _ = previous.push(before);
        }
        let (result, failed) = match refusal {
            Some((r, id)) => {
                previous.clear();
                (r, Some(id))
            }
            None => {
                self.active = next;
                self.retune();
                (ParamResult::Ok, None)
            }
        };
        ParamBatchResult {
            txn: b.txn,
            first: b.first,
            count: u8::try_from(b.entries.len()).unwrap_or(u8::MAX),
            result,
            failed,
            active_hash: self.active_hash,
            previous,
            commit: None,
        }
    }

    /// Writes the active bank to the stored bank, in a safe state only.
    fn commit_active(&mut self) -> ParamResult {
        if !self.sup.is_safe() {
            return ParamResult::NotSafe;
        }
        match self.store.commit(&mut self.flash, &self.active) {
            Ok(()) => ParamResult::Ok,
            Err(
                StoreError::Flash(_)
                | StoreError::Verify
                | StoreError::TooSmall
                | StoreError::EpochExhausted,
            ) => ParamResult::FlashError,
        }
    }

    /// The result this brain gave to `b` (same transaction and position), if it still has it.
    fn batch_result_of(&self, b: &ParamSetBatch) -> Option<ParamBatchResult> {
        self.batch_results
            .iter()
            .rev()
            .find(|r| r.txn == b.txn && r.first == b.first)
            .cloned()
    }

    fn param_values(&mut self, r: ParamRead, out: &mut StepOutput) {
        let bank = match r.bank {
            Bank::Default => Params::defaults(),
            Bank::Active => self.active.clone(),
            Bank::Stored => self.store.stored().clone(),
        };
        let first = usize::from(r.first);
        let n = usize::from(r.count).min(MAX_PARAM_VALUES);
        let values = (first..COUNT.min(first.saturating_add(n)))
            .filter_map(|i| bank.value_at(i).map(|(_, v)| v))
            .collect();
        self.send(
            &Body::ParamValues(ParamValues {
                bank: r.bank,
                first: r.first,
                table_len: u16::try_from(COUNT).unwrap_or(u16::MAX),
                hash: bank.hash(),
                values,
            }),
            out,
        );
    }

    fn handle(&mut self, now: u64, _boot: u64, body: Body, out: &mut StepOutput) {
        let x = self.percept(now);
        let s = self.tuning.safety;
        let p = self.tuning.auto;
        let req = match body {
            Body::Control(c) => Some(Request::Control(c)),
            Body::SetMode(m) => Some(Request::SetMode(m)),
            Body::Stop => Some(Request::Stop),
            Body::EStop(a) => Some(Request::EStop(a)),
            Body::Land(_) => Some(Request::Land),
            Body::Service(r) => Some(Request::Service(r)),
            _ => None,
        };
        if let Some(r) = req {
            let status = self.sup.request(r, &s, &p, &mut self.rng, &x);
            if let (Some(status), Request::Service(request)) = (status, r) {
                self.send(&Body::ServiceResult(ServiceResult { request, status }), out);
            }
            return;
        }
        match body {
            Body::ParamGet { id, bank } => self.param_value(id, bank, ParamResult::Ok, out),
            Body::ParamSet { id, value } => {
                let safe = self.sup.is_safe();
                let result = set_checked(&mut self.active, id, value, safe);
                if result == ParamResult::Ok {
                    self.retune();
                }
                self.param_value(id, Bank::Active, result, out);
            }
            Body::ParamSetBatch(b) => {
                let mut r = self.apply_batch(&b);
                // The commit it asks for: only of the bank the station expects.
                if r.result == ParamResult::Ok && b.commit == Some(r.active_hash) {
                    r.commit = Some(self.commit_active());
                }
                if self.batch_results.is_full() {
                    self.batch_results.pop_front();
                }
                let _ = self.batch_results.push_back(r.clone());
                self.send(&Body::ParamBatchResult(r), out);
            }
            Body::ParamRead(r) => self.param_values(r, out),
            Body::ParamCommit => {
                let result = self.commit_active();
                let stored_hash = self.store.stored_hash();
                self.send(
                    &Body::ParamCommitResult {
                        result,
                        stored_hash,
                    },
                    out,
                );
            }
            Body::ParamRevert => {
                self.active = self.store.stored().clone();
                self.retune();
                let stored_hash = self.store.stored_hash();
                self.send(
                    &Body::ParamCommitResult {
                        result: ParamResult::Ok,
                        stored_hash,
                    },
                    out,
                );
            }
            Body::ParamTable { page } => {
                let start = usize::from(page) * usize::from(PARAM_PAGE);
                for i in start..(start + usize::from(PARAM_PAGE)).min(COUNT) {
                    if let Some(e) = mochi_params::entry(i) {
                        self.send(&Body::ParamEntry(e), out);
                    }
                }
            }
            Body::TelemetryRate { hz } => self.telem.set_hz(hz),
            // Where reports go is decided by this authentic announcement only, never by the
            // MAC a frame arrived from (a relay of a fresh station frame must not move it).
            Body::StationHello { dongle } if dongle != Mac::BROADCAST && dongle != Mac([0; 6]) => {
                self.station_mac = Some(dongle);
            }
            _ => {}
        }
    }

    fn fault_bits(&mut self, now: u64) -> u8 {
        let e = self.est.estimate();
        let mut f = 0;
        if e.faults & FAULT_IMU_STALLED != 0 {
            f |= faults::IMU;
        }
        if e.faults & (FAULT_BARO_STALLED | FAULT_UNCALIBRATED) != 0 {
            f |= faults::BARO;
        }
        if self.cam.silent(now, self.tuning.rates.det_lost_ms) || !self.cam.confirmed() {
            f |= faults::CAMERA;
        }
        let low = self.tuning.safety.low_batt_v;
        if e.battery_v > 0.0 && e.battery_v < low {
            f |= faults::LOW_BATTERY;
        }
        if core::mem::take(&mut self.lease_lapsed_flag) {
            f |= faults::LEASE_LAPSED;
        }
        if core::mem::take(&mut self.overrun_flag) {
            f |= faults::OVERRUN;
        }
        if !self.epoch_ok {
            f |= faults::FLASH;
        }
        if self.key.is_none() {
            f |= faults::AUTH;
        }
        f
    }

    fn periodic(&mut self, now: u64, boot: u64, out: &mut StepOutput) {
        let t_ms = u32::try_from(now.saturating_sub(boot)).unwrap_or(u32::MAX);
        if self.hb.due(now) {
            let faults = self.fault_bits(now);
            let e = self.est.estimate();
            let hb = Heartbeat {
                mode: self.sup.mode,
                state: self.sup.flight_state(),
                battery_mv: clamp(finite_or(e.battery_v, 0.0) * 1000.0, 0.0, 65535.0) as u16,
                schema_hash: mochi_params::schema_hash(),
                active_hash: self.active_hash,
                stored_hash: self.store.stored_hash(),
                rx: self.rx_count,
                tx: self.tx_count,
                drops: self.drops.total(),
                uptime_ms: t_ms,
                faults,
            };
            self.send(&Body::Heartbeat(hb), out);
        }
        if self.telem.due(now) {
            let e = *self.est.estimate();
            let c = self.sup.last_command();
            let lost = self.tuning.rates.det_lost_ms;
            let det = self.cam.detection(now, lost);
            let (balloon, goal) = match self.cam.desired() {
                CameraMode::Balloon => (det, Default::default()),
                _ => (Default::default(), det),
            };
            let a = self.last_act;
            let tm = Telemetry {
                t_ms,
                height: e.height,
                vz: e.vz,
                roll: e.roll,
                pitch: e.pitch,
                yaw: e.yaw,
                yaw_rate: e.rates[2],
                height_sp: c.height,
                yaw_sp: c.yaw,
                fx_sp: c.forward,
                motors: a.motors,
                servos: a.tilt,
                balloon,
                goal,
                overruns: self.overruns,
            };
            self.send(&Body::Telemetry(tm), out);
        }
        if self.grid.due(now) {
            let mut g = CameraGrid::empty(t_ms);
            let lost = self.tuning.rates.det_lost_ms;
            if let Some(s) = self.cam.seen(now, lost) {
                // iBus carries no cell map: mark the cells the bounding box covers.
                let cw = 240.0 / f32::from(GRID_COLS);
                let ch = 160.0 / f32::from(GRID_ROWS);
                let cell =
                    |v: f32, size: f32, n: u8| clamp(v / size, 0.0, f32::from(n) - 1.0) as u8;
                let (c0, c1) = (
                    cell(s.x - s.w / 2.0, cw, GRID_COLS),
                    cell(s.x + s.w / 2.0, cw, GRID_COLS),
                );
                let (r0, r1) = (
                    cell(s.y - s.h / 2.0, ch, GRID_ROWS),
                    cell(s.y + s.h / 2.0, ch, GRID_ROWS),
                );
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        g.set(r, c, true);
                    }
                }
                g.centre = Some((cell(s.y, ch, GRID_ROWS), cell(s.x, cw, GRID_COLS)));
            }
            self.send(&Body::CameraGrid(g), out);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests;
