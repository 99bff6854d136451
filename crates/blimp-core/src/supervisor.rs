//! Flight supervisor: arming at boot, the Manual lease, stop / e-stop / land, service
//! (ESC calibration, actuator test), low battery and the ceiling. It owns the autonomous
//! state and decides every step what drives the actuators.
//!
//! Rules (all time-driven by the `now_ms` argument):
//! - Boot: `Booting` until the barometer is calibrated, then `Arming` (minimum throttle for
//!   `arm_ms`), then `Disarmed`. Mode requests before that are ignored.
//! - `Manual` is entered only by a station command (`SetMode(Manual)` or a `Control` with
//!   `mode = Manual`). Each `Control` renews the lease (`lease_ms`, 0 = parameter default).
//!   When the lease lapses: `LeaseHold` (hold the height and yaw of that moment, zero forward
//!   thrust); after `lapse_hold_ms`, back to the last autonomous mode or `Landing`
//!   (parameter). A `Control` during the hold resumes Manual.
//! - Autonomy ignores the link: no command, no change.
//! - `Stop` → `Disarmed` (motors off, servos parked). `EStop(Latch)` → `EStopped`, which
//!   ignores everything but `EStop(Release)` (→ `Disarmed`).
//! - `Land` → `Landing`: the height setpoint ramps down at `land_rate`; landed (height under
//!   `landed_height` for `landed_ms`, or `land_timeout_ms` passed) → `Landed` (disarmed).
//! - Battery under `low_batt_v` for `low_batt_ms` while flying → `LowBattery` (descends like
//!   Landing, refuses flying modes).
//! - `Service` only in `Disarmed` / `Landed`: ESC calibration (full throttle `esc_high_ms`,
//!   minimum `esc_low_ms`) or a timed actuator test at ≤ `service_max_level` for
//!   ≤ `service_max_ms`.
//! - The height setpoint never exceeds `ceiling_m` in any state.

use crate::autonomy::{
    AutoMode, AutoParams, AutoState, Command, Mission, Percept, RandomWalk, Rng,
};
use crate::math::{clamp, finite_or};
use mochi_proto::radio::{
    Control, EStopAction, FlightState, ManualInputs, Mode, ServiceRequest, ServiceStatus,
};

/// What to do when a Manual lease lapses and the hold time is over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LapseAction {
    /// Return to the last autonomous mode.
    ReturnToAuto,
    /// Descend and disarm.
    Land,
}

/// Supervisor tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyParams {
    /// Default Manual lease, ms.
    pub lease_ms: u32,
    /// Hold after a lapse, ms.
    pub lapse_hold_ms: u32,
    /// Action after the hold.
    pub lapse_action: LapseAction,
    /// Height setpoint ceiling, m.
    pub ceiling_m: f32,
    /// Landing descent rate, m/s.
    pub land_rate: f32,
    /// Considered on the ground below this height, m.
    pub landed_height: f32,
    /// ... for this long, ms.
    pub landed_ms: u32,
    /// Give up descending and disarm after this long, ms.
    pub land_timeout_ms: u32,
    /// Low-battery threshold, V (0 = off): descend and land.
    pub low_batt_v: f32,
    /// Critical battery, V (0 = off): motors off at once when below `crit_low_height`,
    /// otherwise land at once.
    pub crit_batt_v: f32,
    /// See `crit_batt_v`, m.
    pub crit_low_height: f32,
    /// Low battery must persist this long, ms.
    pub low_batt_ms: u32,
    /// Arming (minimum throttle) at boot, ms.
    pub arm_ms: u32,
    /// ESC calibration: full throttle, ms.
    pub esc_high_ms: u32,
    /// ESC calibration: minimum throttle, ms.
    pub esc_low_ms: u32,
    /// Actuator test: highest level.
    pub service_max_level: f32,
    /// Actuator test: longest duration, ms.
    pub service_max_ms: u32,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            lease_ms: 500,
            lapse_hold_ms: 3000,
            lapse_action: LapseAction::ReturnToAuto,
            ceiling_m: 12.0,
            land_rate: 0.3,
            landed_height: 0.3,
            landed_ms: 1000,
            land_timeout_ms: 60_000,
            low_batt_v: 3.5,
            crit_batt_v: 3.3,
            crit_low_height: 0.5,
            low_batt_ms: 2000,
            arm_ms: 3700,
            esc_high_ms: 8000,
            esc_low_ms: 8000,
            service_max_level: 0.2,
            service_max_ms: 5000,
        }
    }
}

/// How the actuators are driven this step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// Motors at minimum (off), servos parked.
    Off,
    /// Direct unit motor commands (arming, ESC calibration, test); servos parked unless given
    /// (0–180° commands).
    Raw {
        /// Unit motor commands 0..1.
        motors: [f32; 2],
        /// Servo commands, degrees, or `None` = parked.
        servos_deg: Option<[f32; 2]>,
    },
    /// Closed-loop flight to a setpoint.
    Fly {
        /// Height, yaw and forward.
        cmd: Command,
        /// Auxiliary output (reel / gripper), −1..1.
        aux: f32,
    },
}

/// Service in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ServiceJob {
    /// ESC calibration.
    EscCal {
        /// Full throttle until, ms.
        high_until: u64,
        /// Minimum throttle until, ms.
        low_until: u64,
    },
    /// Actuator test.
    Test {
        /// Index 0, 1 motors; 2, 3 servos.
        index: u8,
        /// Level 0..1.
        level: f32,
        /// Until, ms.
        until: u64,
    },
}

/// The supervisor's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// Waiting for the barometer calibration.
    Booting,
    /// Minimum throttle until the time.
    Arming {
        /// End, ms.
        until: u64,
    },
    /// Motors off, servos parked.
    Disarmed,
    /// Operator control.
    Manual {
        /// Lease end, ms.
        lease_until: u64,
        /// Latest inputs.
        inputs: ManualInputs,
    },
    /// Lease lapsed: holding.
    LeaseHold {
        /// Lapse time, ms.
        since: u64,
        /// Held height, m.
        height: f32,
        /// Held yaw, rad.
        yaw: f32,
    },
    /// Autonomy.
    Auto(AutoState),
    /// Descending (commanded, lease-lapse or low battery).
    Landing {
        /// Start, ms.
        since: u64,
        /// Height at the start, m.
        from: f32,
        /// Yaw held, rad.
        yaw: f32,
        /// Low-ground since, ms.
        low_since: Option<u64>,
        /// Because of low battery.
        low_battery: bool,
    },
    /// On the ground, disarmed.
    Landed,
    /// Latched off.
    EStopped,
    /// Maintenance.
    Service(ServiceJob),
}

/// A station command the supervisor acts on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// `SetMode`.
    SetMode(Mode),
    /// `Control`.
    Control(Control),
    /// `Stop`.
    Stop,
    /// `EStop`.
    EStop(EStopAction),
    /// `Land`.
    Land,
    /// `Service`.
    Service(ServiceRequest),
}

/// What the supervisor needs from the estimate each step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vitals {
    /// Barometer calibrated.
    pub calibrated: bool,
    /// Filtered battery, V (0 = unknown).
    pub battery_v: f32,
}

/// The supervisor.
#[derive(Clone, Debug)]
pub struct Supervisor {
    /// Current phase.
    pub phase: Phase,
    /// Requested mode (for the heartbeat).
    pub mode: Mode,
    /// The mission (balloon ↔ goal).
    pub mission: Mission,
    last_auto: AutoMode,
    low_batt_since: Option<u64>,
    lease_lapses: u32,
    last_cmd: Command,
    /// Run the ESC calibration instead of arming at boot (parameter `esc_calibrate`).
    pub esc_cal_at_boot: bool,
    /// The last service request started (for its `Done` result).
    pub last_service: Option<ServiceRequest>,
}

fn auto_mode(m: Mode) -> Option<AutoMode> {
    match m {
        Mode::Auto => Some(AutoMode::Alternate),
        Mode::AutoBalloon => Some(AutoMode::BalloonOnly),
        Mode::AutoGoal => Some(AutoMode::GoalOnly),
        _ => None,
    }
}

impl Default for Supervisor {
    fn default() -> Self {
        Self::new()
    }
}

impl Supervisor {
    /// A supervisor at boot.
    pub fn new() -> Self {
        Self {
            phase: Phase::Booting,
            mode: Mode::Stop,
            mission: Mission::new(AutoMode::Alternate, 0),
            last_auto: AutoMode::Alternate,
            low_batt_since: None,
            lease_lapses: 0,
            last_cmd: Command::default(),
            esc_cal_at_boot: false,
            last_service: None,
        }
    }

    /// The state for the heartbeat.
    pub fn flight_state(&self) -> FlightState {
        match self.phase {
            Phase::Booting => FlightState::Booting,
            Phase::Arming { .. } => FlightState::Arming,
            Phase::Disarmed => FlightState::Disarmed,
            Phase::Manual { .. } => FlightState::Manual,
            Phase::LeaseHold { .. } => FlightState::LeaseHold,
            Phase::Auto(AutoState::RandomWalk(_)) => FlightState::RandomWalk,
            Phase::Auto(AutoState::MoveToGoal(_)) => FlightState::MoveToGoal,
            Phase::Auto(AutoState::PassThroughGoal(_)) => FlightState::PassThroughGoal,
            Phase::Landing {
                low_battery: true, ..
            } => FlightState::LowBattery,
            Phase::Landing { .. } => FlightState::Landing,
            Phase::Landed => FlightState::Landed,
            Phase::EStopped => FlightState::EStopped,
            Phase::Service(ServiceJob::EscCal { .. }) => FlightState::CalibratingEsc,
            Phase::Service(_) => FlightState::Service,
        }
    }

    /// Disarmed, landed or e-stopped: flash may be written.
    pub fn is_safe(&self) -> bool {
        matches!(
            self.phase,
            Phase::Disarmed | Phase::Landed | Phase::EStopped
        )
    }

    /// True while actuators may spin under closed-loop control.
    pub fn is_flying(&self) -> bool {
        matches!(
            self.phase,
            Phase::Manual { .. } | Phase::LeaseHold { .. } | Phase::Auto(_) | Phase::Landing { .. }
        )
    }

    /// Lease lapses since boot.
    pub fn lease_lapses(&self) -> u32 {
        self.lease_lapses
    }

    /// The last flight command (setpoints for telemetry).
    pub fn last_command(&self) -> Command {
        self.last_cmd
    }

    fn land(&mut self, now: u64, x: &Percept, low_battery: bool) {
        self.phase = Phase::Landing {
            since: now,
            from: x.height,
            yaw: x.yaw,
            low_since: None,
            low_battery,
        };
    }

    fn enter_auto(&mut self, m: AutoMode, p: &AutoParams, rng: &mut Rng, x: &Percept) {
        if self.mission.mode != m || !matches!(self.phase, Phase::Auto(_)) {
            self.mission = Mission::new(m, x.now_ms);
            if m == AutoMode::Alternate && p.start_goal {
                self.mission.target = crate::autonomy::Target::Goal;
            }
        }
        self.last_auto = m;
        self.phase = Phase::Auto(AutoState::RandomWalk(RandomWalk::enter(
            p,
            &self.mission,
            rng,
            x,
        )));
    }

    fn can_arm(&self) -> bool {
        matches!(
            self.phase,
            Phase::Disarmed
                | Phase::Landed
                | Phase::Manual { .. }
                | Phase::LeaseHold { .. }
                | Phase::Auto(_)
        ) || matches!(
            self.phase,
            Phase::Landing {
                low_battery: false,
                ..
            }
        )
    }

    /// Applies a station command. Returns a service outcome when the request was a service
    /// request (to be answered with a `ServiceResult`).
    pub fn request(
        &mut self,
        r: Request,
        s: &SafetyParams,
        p: &AutoParams,
        rng: &mut Rng,
        x: &Percept,
    ) -> Option<ServiceStatus> {
        let now = x.now_ms;
        if matches!(self.phase, Phase::EStopped) {
            if r == Request::EStop(EStopAction::Release) {
                self.phase = Phase::Disarmed;
                self.mode = Mode::Stop;
            }
            return match r {
                Request::Service(_) => Some(ServiceStatus::NotSafe),
                _ => None,
            };
        }
        match r {
            Request::EStop(EStopAction::Latch) => {
                self.phase = Phase::EStopped;
                self.mode = Mode::Stop;
            }
            Request::EStop(EStopAction::Release) => {}
            Request::Stop | Request::SetMode(Mode::Stop) => {
                if !matches!(self.phase, Phase::Booting | Phase::Arming { .. }) {
                    self.phase = Phase::Disarmed;
                }
                self.mode = Mode::Stop;
            }
            Request::Land | Request::SetMode(Mode::Land) => {
                self.mode = Mode::Land;
                if self.is_flying() && !matches!(self.phase, Phase::Landing { .. }) {
                    self.land(now, x, false);
                } else if matches!(self.phase, Phase::Service(_)) {
                    self.phase = Phase::Disarmed;
                }
            }
            Request::SetMode(Mode::Manual) => self.manual(now, None, s, x),
            Request::SetMode(m) => {
                if let Some(am) = auto_mode(m) {
                    if self.can_arm() {
                        self.mode = m;
                        self.enter_auto(am, p, rng, x);
                    } else if matches!(self.phase, Phase::Booting | Phase::Arming { .. }) {
                        // Remembered: the heartbeat reports it as the requested mode, and
                        // the blimp enters it as soon as arming is done.
                        self.mode = m;
                    }
                }
            }
            Request::Control(c) => match c.mode {
                Some(Mode::Manual) => self.manual(now, Some(c), s, x),
                Some(m) => {
                    let _ = self.request(Request::SetMode(m), s, p, rng, x);
                }
                None => {
                    if matches!(self.phase, Phase::Manual { .. } | Phase::LeaseHold { .. }) {
                        self.manual(now, Some(c), s, x);
                    }
                }
            },
            Request::Service(req) => {
                if !matches!(self.phase, Phase::Disarmed | Phase::Landed) {
                    return Some(ServiceStatus::NotSafe);
                }
                match req {
                    ServiceRequest::CalibrateEsc => {
                        let high_until = now.saturating_add(u64::from(s.esc_high_ms));
                        self.phase = Phase::Service(ServiceJob::EscCal {
                            high_until,
                            low_until: high_until.saturating_add(u64::from(s.esc_low_ms)),
                        });
                    }
                    ServiceRequest::TestActuator { index, level, ms } => {
                        if index > 3 || !level.is_finite() || !(0.0..=1.0).contains(&level) {
                            return Some(ServiceStatus::Invalid);
                        }
                        let level = if index < 2 {
                            level.min(s.service_max_level)
                        } else {
                            level
                        };
                        let ms = u32::from(ms).min(s.service_max_ms);
                        self.phase = Phase::Service(ServiceJob::Test {
                            index,
                            level,
                            until: now.saturating_add(u64::from(ms)),
                        });
                    }
                }
                self.last_service = Some(req);
                return Some(ServiceStatus::Started);
            }
        }
        None
    }

    fn manual(&mut self, now: u64, c: Option<Control>, s: &SafetyParams, x: &Percept) {
        if !self.can_arm() {
            return;
        }
        let lease = match c {
            Some(c) if c.lease_ms > 0 => u32::from(c.lease_ms),
            _ => s.lease_ms,
        };
        let inputs = match (c, self.phase) {
            (Some(c), _) => c.manual,
            (None, Phase::Manual { inputs, .. }) => inputs,
            (None, _) => ManualInputs {
                height_sp: x.height,
                yaw_sp: x.yaw,
                fx: 0.0,
                aux: 0.0,
            },
        };
        self.mode = Mode::Manual;
        self.phase = Phase::Manual {
            lease_until: now.saturating_add(u64::from(lease)),
            inputs,
        };
    }

    /// One step: time-driven transitions and the drive for the actuators. `done` receives a
    /// finished service job's status (`Done`).
    pub fn step(
        &mut self,
        s: &SafetyParams,
        p: &AutoParams,
        rng: &mut Rng,
        x: &Percept,
        v: &Vitals,
        done: &mut Option<ServiceStatus>,
    ) -> Drive {
        let now = x.now_ms;
        // Low battery while flying.
        let known = v.battery_v > 0.0;
        let low = s.low_batt_v > 0.0 && known && v.battery_v < s.low_batt_v;
        let crit = s.crit_batt_v > 0.0 && known && v.battery_v < s.crit_batt_v;
        if low && self.is_flying() {
            let since = *self.low_batt_since.get_or_insert(now);
            let held = now.saturating_sub(since) >= u64::from(s.low_batt_ms);
            let already = matches!(
                self.phase,
                Phase::Landing {
                    low_battery: true,
                    ..
                }
            );
            if held && crit && x.height < s.crit_low_height {
                self.phase = Phase::Landed;
            } else if held && !already {
                self.land(now, x, true);
            }
        } else if !low {
            self.low_batt_since = None;
        }

        let drive = match self.phase {
            Phase::Booting => {
                if v.calibrated && core::mem::take(&mut self.esc_cal_at_boot) {
                    let high_until = now.saturating_add(u64::from(s.esc_high_ms));
                    self.last_service = Some(ServiceRequest::CalibrateEsc);
                    self.phase = Phase::Service(ServiceJob::EscCal {
                        high_until,
                        low_until: high_until.saturating_add(u64::from(s.esc_low_ms)),
                    });
                } else if v.calibrated {
                    self.phase = Phase::Arming {
                        until: now.saturating_add(u64::from(s.arm_ms)),
                    };
                }
                Drive::Off
            }
            Phase::Arming { until } => {
                if now >= until {
                    self.phase = Phase::Disarmed;
                    if let Some(am) = auto_mode(self.mode) {
                        self.enter_auto(am, p, rng, x);
                    }
                }
                Drive::Raw {
                    motors: [0.0; 2],
                    servos_deg: None,
                }
            }
            Phase::Disarmed | Phase::Landed | Phase::EStopped => Drive::Off,
            Phase::Manual {
                lease_until,
                inputs,
            } => {
                if now >= lease_until {
                    self.lease_lapses = self.lease_lapses.saturating_add(1);
                    self.phase = Phase::LeaseHold {
                        since: now,
                        height: x.height,
                        yaw: x.yaw,
                    };
                    Drive::Fly {
                        cmd: Command {
                            height: x.height,
                            yaw: x.yaw,
                            forward: 0.0,
                        },
                        aux: 0.0,
                    }
                } else {
                    Drive::Fly {
                        cmd: Command {
                            height: finite_or(inputs.height_sp, x.height),
                            yaw: finite_or(inputs.yaw_sp, x.yaw),
                            forward: clamp(inputs.fx, -1.0, 1.0),
                        },
                        aux: clamp(inputs.aux, -1.0, 1.0),
                    }
                }
            }
            Phase::LeaseHold { since, height, yaw } => {
                if now.saturating_sub(since) >= u64::from(s.lapse_hold_ms) {
                    match s.lapse_action {
                        LapseAction::ReturnToAuto => {
                            let m = self.last_auto;
                            self.mode = match m {
                                AutoMode::Alternate => Mode::Auto,
                                AutoMode::BalloonOnly => Mode::AutoBalloon,
                                AutoMode::GoalOnly => Mode::AutoGoal,
                            };
                            self.enter_auto(m, p, rng, x);
                        }
                        LapseAction::Land => {
                            self.mode = Mode::Land;
                            self.land(now, x, false);
                        }
                    }
                }
                Drive::Fly {
                    cmd: Command {
                        height,
                        yaw,
                        forward: 0.0,
                    },
                    aux: 0.0,
                }
            }
            Phase::Auto(mut a) => {
                let cmd = a.step(p, &mut self.mission, rng, x);
                self.phase = Phase::Auto(a);
                Drive::Fly { cmd, aux: 0.0 }
            }
            Phase::Landing {
                since,
                from,
                yaw,
                low_since,
                low_battery,
            } => {
                let t = now.saturating_sub(since) as f32 * 1e-3;
                let sp = (from - s.land_rate * t).max(0.0);
                let low_since = if x.height < s.landed_height {
                    Some(low_since.unwrap_or(now))
                } else {
                    None
                };
                let on_ground =
                    low_since.is_some_and(|t0| now.saturating_sub(t0) >= u64::from(s.landed_ms));
                if on_ground || now.saturating_sub(since) >= u64::from(s.land_timeout_ms) {
                    self.phase = Phase::Landed;
                    Drive::Off
                } else {
                    self.phase = Phase::Landing {
                        since,
                        from,
                        yaw,
                        low_since,
                        low_battery,
                    };
                    Drive::Fly {
                        cmd: Command {
                            height: sp,
                            yaw,
                            forward: 0.0,
                        },
                        aux: 0.0,
                    }
                }
            }
            Phase::Service(ServiceJob::EscCal {
                high_until,
                low_until,
            }) => {
                if now >= low_until {
                    self.phase = Phase::Disarmed;
                    *done = Some(ServiceStatus::Done);
                    Drive::Off
                } else {
                    let m = if now < high_until { 1.0 } else { 0.0 };
                    Drive::Raw {
                        motors: [m; 2],
                        servos_deg: None,
                    }
                }
            }
            Phase::Service(ServiceJob::Test {
                index,
                level,
                until,
            }) => {
                if now >= until {
                    self.phase = Phase::Disarmed;
                    *done = Some(ServiceStatus::Done);
                    Drive::Off
                } else {
                    let mut motors = [0.0; 2];
                    let mut servos = None;
                    match index {
                        0 | 1 => motors[usize::from(index)] = level,
                        _ => {
                            let mut sv = [90.0; 2];
                            sv[usize::from(index - 2)] = level * 180.0;
                            servos = Some(sv);
                        }
                    }
                    Drive::Raw {
                        motors,
                        servos_deg: servos,
                    }
                }
            }
        };
        match drive {
            Drive::Fly { mut cmd, aux } => {
                cmd.height = cmd.height.min(s.ceiling_m);
                self.last_cmd = cmd;
                Drive::Fly { cmd, aux }
            }
            d => d,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::autonomy::Seen;

    struct Rig {
        sup: Supervisor,
        s: SafetyParams,
        p: AutoParams,
        rng: Rng,
        x: Percept,
        v: Vitals,
        done: Option<ServiceStatus>,
    }

    impl Rig {
        fn new() -> Self {
            Self {
                sup: Supervisor::new(),
                s: SafetyParams::default(),
                p: AutoParams::default(),
                rng: Rng::new(3),
                x: Percept {
                    height: 2.0,
                    ..Default::default()
                },
                v: Vitals {
                    calibrated: false,
                    battery_v: 4.0,
                },
                done: None,
            }
        }
        fn armed() -> Self {
            let mut r = Self::new();
            r.v.calibrated = true;
            r.run(5000);
            assert_eq!(r.sup.phase, Phase::Disarmed);
            r
        }
        fn step(&mut self) -> Drive {
            self.sup.step(
                &self.s,
                &self.p,
                &mut self.rng,
                &self.x,
                &self.v,
                &mut self.done,
            )
        }
        fn run(&mut self, ms: u64) -> Drive {
            let mut d = Drive::Off;
            for _ in 0..ms / 5 {
                self.x.now_ms += 5;
                d = self.step();
            }
            d
        }
        fn req(&mut self, r: Request) -> Option<ServiceStatus> {
            self.sup
                .request(r, &self.s, &self.p, &mut self.rng, &self.x)
        }
        fn control(&mut self, mode: Option<Mode>, h: f32, fx: f32, lease: u16) {
            self.req(Request::Control(Control {
                mode,
                manual: ManualInputs {
                    height_sp: h,
                    yaw_sp: 0.5,
                    fx,
                    aux: 0.0,
                },
                lease_ms: lease,
            }));
        }
        fn state(&self) -> FlightState {
            self.sup.flight_state()
        }
    }

    #[test]
    fn boot_waits_for_calibration_then_arms_then_disarmed() {
        let mut r = Rig::new();
        assert_eq!(r.run(1000), Drive::Off);
        assert_eq!(r.state(), FlightState::Booting);
        r.v.calibrated = true;
        r.run(5);
        assert_eq!(r.state(), FlightState::Arming);
        let d = r.run(3690);
        assert_eq!(
            d,
            Drive::Raw {
                motors: [0.0; 2],
                servos_deg: None
            }
        );
        assert_eq!(r.state(), FlightState::Arming);
        r.run(10);
        assert_eq!(r.state(), FlightState::Disarmed);
        assert!(r.sup.is_safe());
    }

    #[test]
    fn an_auto_mode_requested_during_boot_is_entered_once_armed() {
        let mut r = Rig::new();
        r.run(500);
        r.req(Request::SetMode(Mode::Auto));
        assert_eq!(r.state(), FlightState::Booting, "no flight before arming");
        assert_eq!(r.sup.mode, Mode::Auto, "reported as the requested mode");
        r.v.calibrated = true;
        r.run(5);
        assert_eq!(r.state(), FlightState::Arming);
        r.run(1000);
        assert_eq!(
            r.state(),
            FlightState::Arming,
            "still arming: motors at minimum"
        );
        r.run(3000);
        assert_eq!(r.state(), FlightState::RandomWalk);
        // A Stop during boot cancels the remembered request.
        let mut r = Rig::new();
        r.req(Request::SetMode(Mode::AutoBalloon));
        r.req(Request::Stop);
        r.v.calibrated = true;
        r.run(5000);
        assert_eq!(r.state(), FlightState::Disarmed);
    }

    #[test]
    fn manual_only_by_command_and_lease_lapse_holds_then_returns_to_auto() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::AutoBalloon));
        r.run(100);
        assert_eq!(r.state(), FlightState::RandomWalk);
        // A Control without a mode does not take Manual.
        r.control(None, 3.0, 0.5, 0);
        r.run(5);
        assert_eq!(r.state(), FlightState::RandomWalk);
        r.control(Some(Mode::Manual), 3.0, 0.5, 0);
        let d = r.run(5);
        assert_eq!(r.state(), FlightState::Manual);
        let Drive::Fly { cmd, .. } = d else {
            panic!("{d:?}")
        };
        assert_eq!((cmd.height, cmd.yaw, cmd.forward), (3.0, 0.5, 0.5));
        // Renewed within the lease: stays Manual for 2 s of 100 ms refreshes.
        for _ in 0..20 {
            r.run(100);
            r.control(None, 3.0, 0.5, 0);
        }
        assert_eq!(r.state(), FlightState::Manual);
        // Link lost: lapse after 500 ms → hold height, zero thrust.
        r.x.height = 2.7;
        r.x.yaw = 0.4;
        r.run(495);
        assert_eq!(r.state(), FlightState::Manual);
        let d = r.run(10);
        assert_eq!(r.state(), FlightState::LeaseHold);
        assert_eq!(
            d,
            Drive::Fly {
                cmd: Command {
                    height: 2.7,
                    yaw: 0.4,
                    forward: 0.0
                },
                aux: 0.0
            }
        );
        assert_eq!(r.sup.lease_lapses(), 1);
        r.run(2990);
        assert_eq!(r.state(), FlightState::LeaseHold);
        r.run(10);
        assert_eq!(r.state(), FlightState::RandomWalk);
        assert_eq!(r.sup.mode, Mode::AutoBalloon);
        assert_eq!(r.sup.mission.mode, AutoMode::BalloonOnly);
    }

    #[test]
    fn lease_from_frame_and_lapse_to_land_by_parameter() {
        let mut r = Rig::armed();
        r.s.lapse_action = LapseAction::Land;
        r.control(Some(Mode::Manual), 3.0, 0.2, 1200);
        r.run(1195);
        assert_eq!(r.state(), FlightState::Manual);
        r.run(10);
        assert_eq!(r.state(), FlightState::LeaseHold);
        // A Control during the hold resumes Manual.
        r.control(None, 4.0, 0.0, 0);
        r.run(5);
        assert_eq!(r.state(), FlightState::Manual);
        r.run(505 + 3000);
        assert_eq!(r.state(), FlightState::Landing);
    }

    #[test]
    fn start_target_parameter() {
        let mut r = Rig::armed();
        r.p.start_goal = true;
        r.req(Request::SetMode(Mode::Auto));
        assert_eq!(r.sup.mission.target, crate::autonomy::Target::Goal);
        r.req(Request::SetMode(Mode::AutoBalloon));
        assert_eq!(r.sup.mission.target, crate::autonomy::Target::Balloon);
    }

    #[test]
    fn link_loss_in_autonomy_changes_nothing() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::Auto));
        r.run(60_000);
        assert!(matches!(r.sup.phase, Phase::Auto(_)));
        assert_eq!(r.sup.mode, Mode::Auto);
    }

    #[test]
    fn stop_parks_and_estop_latches_until_release() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::Auto));
        r.run(100);
        r.req(Request::Stop);
        assert_eq!(r.run(5), Drive::Off);
        assert_eq!(r.state(), FlightState::Disarmed);
        r.req(Request::SetMode(Mode::Auto));
        r.run(5);
        assert_eq!(r.state(), FlightState::RandomWalk, "Stop does not latch");
        r.req(Request::EStop(EStopAction::Latch));
        assert_eq!(r.run(5), Drive::Off);
        for q in [
            Request::SetMode(Mode::Auto),
            Request::SetMode(Mode::Manual),
            Request::Land,
            Request::Stop,
        ] {
            r.req(q);
            assert_eq!(r.run(5), Drive::Off);
            assert_eq!(r.state(), FlightState::EStopped);
        }
        r.control(Some(Mode::Manual), 3.0, 1.0, 0);
        assert_eq!(r.run(5), Drive::Off);
        assert_eq!(
            r.req(Request::Service(ServiceRequest::CalibrateEsc)),
            Some(ServiceStatus::NotSafe)
        );
        assert!(r.sup.is_safe());
        r.req(Request::EStop(EStopAction::Release));
        assert_eq!(r.state(), FlightState::Disarmed, "released, still disarmed");
        r.req(Request::SetMode(Mode::Auto));
        r.run(5);
        assert_eq!(r.state(), FlightState::RandomWalk);
    }

    #[test]
    fn land_descends_and_disarms() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::AutoBalloon));
        r.run(100);
        r.x.height = 3.0;
        r.req(Request::Land);
        let Drive::Fly { cmd, .. } = r.run(1000) else {
            panic!()
        };
        assert!((cmd.height - 2.7).abs() < 0.01, "{}", cmd.height);
        assert_eq!(cmd.forward, 0.0);
        assert!(!r.sup.is_safe());
        r.x.height = 0.2;
        r.run(995);
        assert_eq!(r.state(), FlightState::Landing);
        assert_eq!(r.run(10), Drive::Off);
        assert_eq!(r.state(), FlightState::Landed);
        assert!(r.sup.is_safe());
    }

    #[test]
    fn low_battery_descends() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::Auto));
        r.run(100);
        r.v.battery_v = 3.4;
        r.run(1995);
        assert_eq!(r.state(), FlightState::RandomWalk);
        r.run(10);
        assert_eq!(r.state(), FlightState::LowBattery);
        r.req(Request::SetMode(Mode::Auto));
        r.control(Some(Mode::Manual), 5.0, 1.0, 0);
        r.run(5);
        assert_eq!(r.state(), FlightState::LowBattery, "refuses flying modes");
        // Critical and low: motors off at once.
        r.v.battery_v = 3.1;
        r.x.height = 0.4;
        assert_eq!(r.run(5), Drive::Off);
        assert_eq!(r.state(), FlightState::Landed);
        // Disarmed on the ground with a low battery: no descent needed.
        let mut q = Rig::armed();
        q.v.battery_v = 3.0;
        q.run(5000);
        assert_eq!(q.state(), FlightState::Disarmed);
    }

    #[test]
    fn ceiling_caps_every_state() {
        let mut r = Rig::armed();
        r.s.ceiling_m = 4.0;
        r.control(Some(Mode::Manual), 9.0, 0.0, 0);
        let Drive::Fly { cmd, .. } = r.run(5) else {
            panic!()
        };
        assert_eq!(cmd.height, 4.0);
        r.x.height = 9.0; // goal band is 9 ± 3: autonomy would ask for 9 m
        r.req(Request::SetMode(Mode::AutoGoal));
        let Drive::Fly { cmd, .. } = r.run(5) else {
            panic!()
        };
        assert_eq!(cmd.height, 4.0);
        r.x.seen = Some(Seen {
            x: 120.0,
            y: 0.0,
            w: 10.0,
            h: 10.0,
            new: true,
        });
        let Drive::Fly { cmd, .. } = r.run(5) else {
            panic!()
        };
        assert_eq!(cmd.height, 4.0);
        r.req(Request::Land);
        let Drive::Fly { cmd, .. } = r.run(5) else {
            panic!()
        };
        assert!(cmd.height <= 4.0);
    }

    #[test]
    fn service_only_when_disarmed_and_timed() {
        let mut r = Rig::armed();
        r.req(Request::SetMode(Mode::Auto));
        r.run(5);
        assert_eq!(
            r.req(Request::Service(ServiceRequest::CalibrateEsc)),
            Some(ServiceStatus::NotSafe)
        );
        r.req(Request::Stop);
        assert_eq!(
            r.req(Request::Service(ServiceRequest::TestActuator {
                index: 9,
                level: 0.1,
                ms: 100
            })),
            Some(ServiceStatus::Invalid)
        );
        // Motor test is capped to the low-power level and the time limit.
        assert_eq!(
            r.req(Request::Service(ServiceRequest::TestActuator {
                index: 1,
                level: 0.9,
                ms: 60000
            })),
            Some(ServiceStatus::Started)
        );
        assert_eq!(r.state(), FlightState::Service);
        assert_eq!(
            r.run(5),
            Drive::Raw {
                motors: [0.0, 0.2],
                servos_deg: None
            }
        );
        r.run(4990);
        assert_eq!(r.done, None);
        assert_eq!(r.run(10), Drive::Off);
        assert_eq!(r.done, Some(ServiceStatus::Done));
        assert_eq!(r.state(), FlightState::Disarmed);
        // ESC calibration: full for 8 s, minimum for 8 s, then disarmed.
        r.done = None;
        r.req(Request::Service(ServiceRequest::CalibrateEsc));
        assert_eq!(r.state(), FlightState::CalibratingEsc);
        assert_eq!(
            r.run(7995),
            Drive::Raw {
                motors: [1.0; 2],
                servos_deg: None
            }
        );
        assert_eq!(
            r.run(10),
            Drive::Raw {
                motors: [0.0; 2],
                servos_deg: None
            }
        );
        r.run(7990);
        assert_eq!(r.state(), FlightState::CalibratingEsc);
        r.run(10);
        assert_eq!(r.state(), FlightState::Disarmed);
        assert_eq!(r.done, Some(ServiceStatus::Done));
        // Stop aborts a running test.
        r.req(Request::Service(ServiceRequest::TestActuator {
            index: 2,
            level: 1.0,
            ms: 1000,
        }));
        assert_eq!(
            r.run(5),
            Drive::Raw {
                motors: [0.0; 2],
                servos_deg: Some([180.0, 90.0])
            }
        );
        r.req(Request::Stop);
        assert_eq!(r.run(5), Drive::Off);
    }
}
