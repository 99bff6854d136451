//! This console's Manual control of one blimp: taking it, driving it (keys step the
//! setpoints, the gamepad drives them, the latest input is repeated), handing it back to
//! autonomy, noticing the lease end, quitting while holding it; and the answers to all
//! of these.

use mochi_api::codes;
use mochi_api::methods::ManualInputParams;
use mochi_api::types::CommandResult;
use serde_json::Value;

use super::App;
use crate::gamepad::Drive;
use crate::request::{CallError, Request};
use crate::view::{Level, Modal};

/// While holding a blimp the console repeats its latest input this often.
pub const INPUT_REPEAT_MS: u64 = 250;

/// Keyboard driving steps (each key press moves a setpoint by one step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Steps {
    /// Height step, m.
    pub height: f32,
    /// Yaw step, rad.
    pub yaw: f32,
    /// Thrust step (of -1…1).
    pub thrust: f32,
}

impl Default for Steps {
    fn default() -> Self {
        Steps {
            height: 0.1,
            yaw: 10f32.to_radians(),
            thrust: 0.1,
        }
    }
}

/// This console's Manual control of one blimp.
#[derive(Debug, Clone, PartialEq)]
pub struct Manual {
    /// Blimp MAC.
    pub mac: String,
    /// Blimp label.
    pub label: String,
    /// Height setpoint, m.
    pub height: f32,
    /// Yaw setpoint, rad.
    pub yaw: f32,
    /// Forward thrust, -1…1.
    pub forward: f32,
    /// Auxiliary (reel), -1…1.
    pub aux: f32,
    /// `manual.take` answered (true: the blimp confirmed).
    pub granted: bool,
    /// A snapshot has shown this console's lease on the blimp.
    pub seen: bool,
    /// Last input sent, console ms.
    pub sent_ms: u64,
}

impl Manual {
    /// The input to send.
    pub fn input(&self) -> ManualInputParams {
        ManualInputParams {
            blimp: self.mac.clone(),
            height: self.height,
            yaw: self.yaw,
            forward: self.forward,
            aux: self.aux,
        }
    }
}

/// Wrap an angle to (-π, π].
pub fn wrap_pi(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let mut x = a % tau;
    if x > std::f32::consts::PI {
        x -= tau;
    } else if x <= -std::f32::consts::PI {
        x += tau;
    }
    x
}

fn round2(x: f32) -> f32 {
    (x * 100.0).round() / 100.0
}

impl App {
    // ---- taking and handing back -------------------------------------------------------

    /// `m`: take the selected blimp into Manual (a blimp held before goes back to autonomy).
    pub(super) fn take_manual(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("Manual");
        }
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        let other = b
            .lease
            .as_ref()
            .filter(|_| !self.lease_is_mine(b))
            .map(|l| l.holder.clone());
        let (height, yaw) = b
            .telemetry
            .as_ref()
            .map(|t| (t.height, t.yaw))
            .unwrap_or((0.0, 0.0));
        if let Some(h) = other {
            // Ask anyway: the station decides, and names the holder in its refusal.
            self.set_status(Level::Warn, format!("{label} is held in Manual by {h}"));
        }
        let mut out = Vec::new();
        if let Some(old) = self.manual.take() {
            if old.mac == mac {
                self.manual = Some(old);
                self.set_status(Level::Info, format!("{label}: already in Manual"));
                return Vec::new();
            }
            out.push(Request::Release {
                blimp: old.mac,
                mode: mochi_api::Mode::Auto,
            });
        }
        self.manual = Some(Manual {
            mac: mac.clone(),
            label: label.clone(),
            height: round2(height),
            yaw,
            forward: 0.0,
            aux: 0.0,
            granted: false,
            seen: false,
            sent_ms: self.now_ms,
        });
        self.set_status(Level::Info, format!("taking {label} into Manual…"));
        out.push(Request::TakeManual { blimp: mac });
        out
    }

    /// `a`: the selected blimp back to autonomy (a release when this console holds it).
    pub(super) fn autonomy(&mut self) -> Vec<Request> {
        if !self.can_transmit() {
            return self.unavailable("autonomy");
        }
        let Some(b) = self.selected_blimp() else {
            return Vec::new();
        };
        let (mac, label) = (b.mac.clone(), b.label().to_string());
        self.set_status(Level::Info, format!("handing {label} back to autonomy…"));
        if self.manual.as_ref().is_some_and(|m| m.mac == mac) {
            self.manual = None;
            vec![Request::Release {
                blimp: mac,
                mode: mochi_api::Mode::Auto,
            }]
        } else {
            vec![Request::SetMode {
                blimp: mac,
                mode: mochi_api::Mode::Auto,
            }]
        }
    }

    /// `q`: quit, asking first while this console holds a blimp.
    pub(super) fn ask_quit(&mut self) -> Vec<Request> {
        if let Some(m) = &self.manual {
            self.view.modal = Some(Modal::ConfirmQuit {
                label: m.label.clone(),
            });
        } else {
            self.quit = true;
        }
        Vec::new()
    }

    /// Quitting confirmed: the held blimp goes back to autonomy.
    pub(super) fn quit_releasing(&mut self) -> Vec<Request> {
        self.view.modal = None;
        self.quit = true;
        match self.manual.take() {
            Some(m) => vec![Request::Release {
                blimp: m.mac,
                mode: mochi_api::Mode::Auto,
            }],
            None => Vec::new(),
        }
    }

    // ---- driving -----------------------------------------------------------------------

    /// A height step of `k` steps.
    pub(super) fn step_height(&mut self, k: i8) -> Vec<Request> {
        self.drive(|m, s| m.height += f32::from(k) * s.height)
    }

    /// A yaw step of `k` steps.
    pub(super) fn step_yaw(&mut self, k: i8) -> Vec<Request> {
        self.drive(|m, s| m.yaw = wrap_pi(m.yaw + f32::from(k) * s.yaw))
    }

    /// A thrust step of `k` steps.
    pub(super) fn step_thrust(&mut self, k: i8) -> Vec<Request> {
        self.drive(|m, s| {
            m.forward = round2((m.forward + f32::from(k) * s.thrust).clamp(-1.0, 1.0))
        })
    }

    /// Thrust off.
    pub(super) fn zero_thrust(&mut self) -> Vec<Request> {
        self.drive(|m, _| m.forward = 0.0)
    }

    fn drive(&mut self, f: impl FnOnce(&mut Manual, &Steps)) -> Vec<Request> {
        let steps = self.steps;
        let now = self.now_ms;
        match self.manual.as_mut() {
            Some(m) => {
                f(m, &steps);
                m.height = round2(m.height);
                m.sent_ms = now;
                vec![Request::ManualInput(m.input())]
            }
            None => {
                let msg = if self.can_transmit() {
                    "not driving: m takes the selected blimp into Manual first"
                } else {
                    "driving: unavailable, this link cannot transmit (replay)"
                };
                self.set_status(Level::Warn, msg);
                Vec::new()
            }
        }
    }

    /// A gamepad drive (setpoint deltas, thrust and reel) on the held blimp; an input only
    /// when something changed.
    pub(super) fn drive_by(&mut self, d: Drive) -> Vec<Request> {
        let now_ms = self.now_ms;
        let Some(m) = self.manual.as_mut() else {
            return Vec::new();
        };
        let before = (m.height, m.yaw, m.forward, m.aux);
        m.height += d.d_height;
        m.yaw = wrap_pi(m.yaw + d.d_yaw);
        m.forward = d.forward.clamp(-1.0, 1.0);
        m.aux = d.aux.clamp(-1.0, 1.0);
        if (m.height, m.yaw, m.forward, m.aux) == before {
            return Vec::new();
        }
        m.sent_ms = now_ms;
        vec![Request::ManualInput(m.input())]
    }

    /// The latest input again once [`INPUT_REPEAT_MS`] passed since the last one, so its
    /// age stays low while this console lives.
    pub(super) fn repeat_input(&mut self) -> Vec<Request> {
        let now_ms = self.now_ms;
        match self.manual.as_mut() {
            Some(m) if m.granted && now_ms.saturating_sub(m.sent_ms) >= INPUT_REPEAT_MS => {
                m.sent_ms = now_ms;
                vec![Request::ManualInput(m.input())]
            }
            _ => Vec::new(),
        }
    }

    // ---- the lease ending --------------------------------------------------------------

    /// The connection was lost and is back: the station ended the lease with it.
    pub(super) fn end_manual_on_disconnection(&mut self) {
        if let Some(m) = self.manual.take() {
            self.set_status(
                Level::Warn,
                format!("{}: Manual ended by the disconnection", m.label),
            );
        }
    }

    /// After a snapshot: did our lease end under us (stop, e-stop, land, lapse)? Only once
    /// a snapshot has shown it: snapshots and answers travel separately, so one taken just
    /// before the lease began may arrive after the grant.
    pub(super) fn notice_lease_end(&mut self) {
        let mine = self.manual.as_ref().map(|m| {
            self.state
                .snapshot
                .blimps
                .iter()
                .find(|b| b.mac == m.mac)
                .is_some_and(|b| b.lease.is_some() && self.lease_is_mine(b))
        });
        if let (Some(mine), Some(m)) = (mine, self.manual.as_mut()) {
            if mine {
                m.seen = true;
            } else if m.seen {
                let label = m.label.clone();
                self.manual = None;
                self.set_status(
                    Level::Warn,
                    format!("{label}: the station ended this console's Manual lease"),
                );
            }
        }
    }

    // ---- answers -----------------------------------------------------------------------

    /// The answers to `manual.take`, `manual.input`, `manual.release` and `blimp.set_mode`.
    pub(super) fn on_manual_reply(
        &mut self,
        req: Request,
        result: Result<Value, CallError>,
    ) -> Vec<Request> {
        match (req, result) {
            (Request::TakeManual { blimp }, Ok(v)) => {
                let Some(r) = self.answer::<CommandResult>(&v) else {
                    return Vec::new();
                };
                if let Some(m) = self.manual.as_mut().filter(|m| m.mac == blimp) {
                    m.granted = true;
                    let label = m.label.clone();
                    let input = m.input();
                    if r.confirmed {
                        self.set_status(
                            Level::Ok,
                            format!(
                                "{label} in Manual, confirmed by the blimp in {} ms",
                                r.elapsed_ms
                            ),
                        );
                    } else if let Some(d) = r.detail.filter(|_| !self.confirms_mac(&blimp)) {
                        // A link without leases or confirmations (the original transceiver).
                        self.set_status(
                            Level::Warn,
                            format!("{label} in Manual: {d}; it has no lease"),
                        );
                    } else {
                        self.set_status(
                            Level::Info,
                            format!("{label}: Manual granted, waiting for the blimp to confirm"),
                        );
                    }
                    return vec![Request::ManualInput(input)];
                }
                Vec::new()
            }
            (Request::TakeManual { blimp }, Err(e)) => {
                if self.manual.as_ref().is_some_and(|m| m.mac == blimp) {
                    self.manual = None;
                }
                let label = self.label_of(&blimp);
                let text = match (&e.holder, e.code) {
                    (Some(h), _) => format!("{label} is held in Manual by {h}: not taken"),
                    (None, Some(codes::UNSUPPORTED)) => {
                        format!("Manual: unavailable ({})", e.message)
                    }
                    _ => format!("{label}: Manual refused: {}", e.message),
                };
                self.set_status(Level::Warn, text);
                Vec::new()
            }
            (Request::ManualInput(p), Err(e)) => {
                if self.manual.as_ref().is_some_and(|m| m.mac == p.blimp) {
                    if matches!(e.code, Some(codes::NOT_HOLDER) | Some(codes::LEASE_HELD)) {
                        self.manual = None;
                    }
                    self.set_status(Level::Warn, format!("input refused: {}", e.message));
                }
                Vec::new()
            }
            (Request::ManualInput(_), Ok(_)) => Vec::new(),
            (Request::Release { blimp, mode } | Request::SetMode { blimp, mode }, r) => {
                let label = self.label_of(&blimp);
                let sure = self.confirms_mac(&blimp);
                self.command_status(&label, &format!("mode {mode}"), sure, r);
                Vec::new()
            }
            (req, r) => self.other_answer(&req, r),
        }
    }
}
