//! The flight controller: height PID, yaw cascade, visual servo, forward feed-forward and the
//! fusion into a desired body wrench (paper eqs. height-control … torque-input, with the
//! original firmware's integrators, cascade and clamps as parameters).
//!
//! Units: metres, radians, seconds, newtons. The gains keep the original firmware's meaning
//! (and its numbers): the height PID and the yaw cascade produce a *normalised* force and
//! torque, where 1 is the full thrust of one rotor `f_max` (the original mixer's unit: a
//! motor command of 1). They are turned into the paper's desired accelerations,
//! `r̈^d_z = u_z · f_max / m` and `ω̇^d_z = u_τ · f_max / J_zz`, and the fusion multiplies them
//! back by the mass and the yaw inertia and adds gravity, buoyancy, the buoyancy restoring
//! torque and `ω × Jω`:
//! `f^d = Rᵀ(m r̈^d − f_e) + F_fwd·x`, `τ^d = J ω̇^d + ω × Jω − Rᵀ τ_e`, with
//! `f_e = [0, 0, f_b − m g]` and `τ_e = (R [0, 0, l]) × [0, 0, f_b]` (world frame).
//! The forward feed-forward is the original's normalised `fx` (`forward ∈ [−1, 1]` times
//! `f_max`). The returned [`WrenchReq`] is in newtons and newton-metres.

use crate::estimate::{Estimate, G};
use crate::math::{
    Mat3, clamp, clamp_abs, cross, finite_or, mat_t_vec, mat_vec, rot_from_euler, wrap_pi,
};
use crate::mix::WrenchReq;
use core::f32::consts::PI;

/// Height PID gains (original `kpz`, `kdz`, `kiz`, `z_int_low`, `z_int_high`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeightGains {
    /// Proportional gain, normalised force per m.
    pub kp: f32,
    /// Derivative gain on the vertical speed, normalised force per m/s.
    pub kd: f32,
    /// Integral gain, normalised force per m·s.
    pub ki: f32,
    /// Integrator lower limit, normalised force.
    pub i_lo: f32,
    /// Integrator upper limit, normalised force.
    pub i_hi: f32,
}

impl Default for HeightGains {
    fn default() -> Self {
        Self {
            kp: 0.9,
            kd: 1.2,
            ki: 0.0,
            i_lo: 0.0,
            i_hi: 0.15,
        }
    }
}

/// Height PID with a clamped integrator.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeightPid {
    /// Integrator state, normalised force.
    pub i: f32,
}

impl HeightPid {
    /// Normalised vertical force for setpoint `h_d`, height `h` and vertical speed `vz`.
    /// `I += ki·e·dt` (clamped), `a = kp·e − kd·vz + I`.
    pub fn update(&mut self, g: &HeightGains, h_d: f32, h: f32, vz: f32, dt: f32) -> f32 {
        let e = finite_or(h_d - h, 0.0);
        self.i = clamp(self.i + e * dt * g.ki, g.i_lo, g.i_hi);
        finite_or(g.kp * e - g.kd * vz + self.i, 0.0)
    }

    /// Clears the integrator.
    pub fn reset(&mut self) {
        self.i = 0.0;
    }
}

/// Yaw cascade gains (original `kpyaw`, `kppyaw`, `kdyaw`, `kddyaw`, `kiyaw`, `kiyawrate`
/// and clamps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawGains {
    /// Rate-setpoint to rate-error gain `kpyaw`.
    pub kp: f32,
    /// Feed-through of the rate setpoint `kppyaw`.
    pub kpp: f32,
    /// Rate-error gain `kdyaw`.
    pub kd: f32,
    /// Rate damping `kddyaw`.
    pub kdd: f32,
    /// Angle integrator gain `kiyaw`.
    pub ki: f32,
    /// Rate integrator gain `kiyawrate`.
    pub ki_rate: f32,
    /// Angle error clamp, rad (original π/5).
    pub e_max: f32,
    /// Angle integrator clamp, rad (original π/4).
    pub i_max: f32,
    /// Rate integrator clamp (original `yawRateIntRange`).
    pub rate_i_max: f32,
}

impl Default for YawGains {
    fn default() -> Self {
        Self {
            kp: 1.7,
            kpp: 0.03,
            kd: 0.045,
            kdd: 0.03,
            ki: 0.0,
            ki_rate: 0.0,
            e_max: PI / 5.0,
            i_max: PI / 4.0,
            rate_i_max: 0.0,
        }
    }
}

/// The original's yaw cascade (angle → rate setpoint → rate loop), state = two integrators.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct YawCascade {
    /// Angle integrator, rad.
    pub i_yaw: f32,
    /// Rate integrator.
    pub i_rate: f32,
}

impl YawCascade {
    /// Normalised yaw torque for setpoint `psi_d`, yaw `psi`, yaw rate `r`:
    /// `e = clamp(wrap(ψd − ψ), ±e_max)`, `Iψ += e·dt·ki` (±i_max), `r_d = e + Iψ`,
    /// `e_r = kp·r_d − r`, `Ir += e_r·dt·ki_rate` (±rate_i_max),
    /// `out = kpp·r_d + kd·e_r − kdd·r + Ir`.
    pub fn update(&mut self, g: &YawGains, psi_d: f32, psi: f32, r: f32, dt: f32) -> f32 {
        let e = clamp_abs(wrap_pi(psi_d - psi), g.e_max);
        self.i_yaw = clamp_abs(self.i_yaw + e * dt * g.ki, g.i_max);
        let r_d = e + self.i_yaw;
        let r = finite_or(r, 0.0);
        let e_r = g.kp * r_d - r;
        self.i_rate = clamp_abs(self.i_rate + e_r * dt * g.ki_rate, g.rate_i_max);
        finite_or(g.kpp * r_d + g.kd * e_r - g.kdd * r + self.i_rate, 0.0)
    }

    /// Clears both integrators.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

impl YawGains {
    /// The differential module's low-speed boost (original: up to +0.04 on `kpyaw` and
    /// `kdyaw` as `|fx| → 0`): adds `boost · (1 − |forward| / forward_max)` to both.
    pub fn boosted(&self, boost: f32, forward: f32, forward_max: f32) -> Self {
        let frac = if forward_max > 0.0 {
            clamp(libm::fabsf(forward) / forward_max, 0.0, 1.0)
        } else {
            1.0
        };
        let k = finite_or(boost * (1.0 - frac), 0.0);
        Self {
            kp: self.kp + k,
            kd: self.kd + k,
            ..*self
        }
    }
}

/// Visual-servo conversion matrix `K = diag(k_yaw, k_h)` (eq. detection-controller).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoGains {
    /// Yaw change per pixel of horizontal offset, rad/px.
    pub k_yaw: f32,
    /// Height change per pixel of vertical offset, m/px.
    pub k_h: f32,
}

/// `[e_ψ, e_h] = K (c_f − c_d)`: `c_f` is the image centre (or the aim point), `c_d` the
/// detection centre, both in pixels (x right, y down). A target right of centre gives a
/// negative `e_ψ` (turn right = clockwise seen from above, yaw decreases with z up); a target
/// above centre (smaller y) gives a positive `e_h` (climb).
pub fn visual_servo(k: &ServoGains, c_f: [f32; 2], c_d: [f32; 2]) -> (f32, f32) {
    let e_psi = k.k_yaw * (c_f[0] - c_d[0]);
    let e_h = k.k_h * (c_f[1] - c_d[1]);
    (finite_or(e_psi, 0.0), finite_or(e_h, 0.0))
}

/// The forward feed-forward ("charge"): `ff` when the detection `size` passes `threshold`,
/// otherwise 0.
pub fn charge_feed_forward(size: f32, threshold: f32, ff: f32) -> f32 {
    if size.is_finite() && size >= threshold {
        ff
    } else {
        0.0
    }
}

/// Physical model used by the fusion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Physical {
    /// Total mass `m`, kg (the mass the thrust accelerates).
    pub mass: f32,
    /// Buoyant force `f_b`, N.
    pub buoyancy: f32,
    /// Diagonal of the inertia `J`, kg·m².
    pub inertia: [f32; 3],
    /// Distance `l` from the centre of mass up to the centre of buoyancy, m.
    pub l_buoy: f32,
    /// Maximum thrust of one rotor, N (for the forward fraction).
    pub f_max: f32,
}

impl Default for Physical {
    fn default() -> Self {
        // A neutrally buoyant Mochi: 35 g rotors → 0.343 N each.
        Self {
            mass: 0.2,
            buoyancy: 0.2 * G,
            inertia: [0.02, 0.02, 0.02],
            l_buoy: 0.1,
            f_max: 0.035 * G,
        }
    }
}

/// Optional attitude damping (original `kproll`, `kdroll`, `kppitch`, `kdpitch`), default 0.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeGains {
    /// Roll proportional gain (normalised torque per rad).
    pub kp_roll: f32,
    /// Roll rate gain (normalised torque per rad/s).
    pub kd_roll: f32,
    /// Pitch proportional gain (normalised forward force per rad).
    pub kp_pitch: f32,
    /// Pitch rate gain (normalised forward force per rad/s).
    pub kd_pitch: f32,
}

/// What the controller is asked to do this step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    /// Desired height above ground, m.
    pub height: f32,
    /// Desired yaw, rad.
    pub yaw: f32,
    /// Forward feed-forward, fraction of the forward range `[−1, 1]`.
    pub forward: f32,
    /// Height control on (`zEn`); off = no vertical command beyond buoyancy compensation.
    pub height_enabled: bool,
    /// Yaw control on (`yawEn`).
    pub yaw_enabled: bool,
}

/// Fuses desired accelerations into a body wrench (eqs. force-input, torque-input).
/// `euler` = (roll, pitch, yaw), `omega` = body rates; `az_d` in m/s², `wz_dot_d` in rad/s²,
/// `forward_n` in N. Returns the full force and torque in the body frame.
pub fn fuse(
    p: &Physical,
    euler: (f32, f32, f32),
    omega: [f32; 3],
    az_d: f32,
    wz_dot_d: f32,
    forward_n: f32,
) -> ([f32; 3], [f32; 3]) {
    let r = rot_from_euler(euler.0, euler.1, euler.2);
    fuse_rot(p, &r, omega, az_d, wz_dot_d, forward_n)
}

/// [`fuse`] with the attitude given as its rotation matrix (body → world).
pub fn fuse_rot(
    p: &Physical,
    r: &Mat3,
    omega: [f32; 3],
    az_d: f32,
    wz_dot_d: f32,
    forward_n: f32,
) -> ([f32; 3], [f32; 3]) {
    let r = *r;
    let f_e = [0.0, 0.0, p.buoyancy - p.mass * G];
    let world = [-f_e[0], -f_e[1], p.mass * az_d - f_e[2]];
    let mut f = mat_t_vec(&r, world);
    f[0] += forward_n;
    let j = p.inertia;
    let jw = [j[0] * omega[0], j[1] * omega[1], j[2] * omega[2]];
    let gyro = cross(omega, jw);
    let up = mat_vec(&r, [0.0, 0.0, p.l_buoy]);
    let tau_e_w = cross(up, [0.0, 0.0, p.buoyancy]);
    let tau_e_b = mat_t_vec(&r, tau_e_w);
    let tau = [
        gyro[0] - tau_e_b[0],
        gyro[1] - tau_e_b[1],
        j[2] * wz_dot_d + gyro[2] - tau_e_b[2],
    ];
    let fin = |v: [f32; 3]| {
        [
            finite_or(v[0], 0.0),
            finite_or(v[1], 0.0),
            finite_or(v[2], 0.0),
        ]
    };
    (fin(f), fin(tau))
}

/// Everything the controller needs, grouped (built from the parameter table).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlGains {
    /// Height loop.
    pub height: HeightGains,
    /// Yaw loop.
    pub yaw: YawGains,
    /// Attitude damping.
    pub attitude: AttitudeGains,
    /// Physical model.
    pub physical: Physical,
    /// Roll channel on (`rollEn`): `τ_x` gets the paper's compensation and the roll PD;
    /// off = `τ_x = 0` (the original default, relying on natural roll stability).
    pub roll_enabled: bool,
    /// Pitch PD on the forward force (`pitchEn`).
    pub pitch_enabled: bool,
    /// Rotate the vertical request by roll and pitch (`rotateEn`; the paper's `Rᵀ`); off =
    /// only yaw is used, so the request stays vertical in the body frame.
    pub rotate_enabled: bool,
    /// Clamp of `|τ_x|` as a fraction of `f_z · d` (the original 0.9).
    pub roll_tx_frac: f32,
    /// Rotor half-distance `d`, m (for the roll clamp).
    pub arm_d: f32,
}

impl Default for ControlGains {
    fn default() -> Self {
        Self {
            height: HeightGains::default(),
            yaw: YawGains::default(),
            attitude: AttitudeGains::default(),
            physical: Physical::default(),
            roll_enabled: false,
            pitch_enabled: false,
            rotate_enabled: false,
            roll_tx_frac: 0.9,
            arm_d: 0.1,
        }
    }
}

/// The controller state (integrators).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Controller {
    /// Height PID.
    pub height: HeightPid,
    /// Yaw cascade.
    pub yaw: YawCascade,
    /// The rotation of the last attitude used: the estimate changes at the IMU's rate (half
    /// the loop's), so every other step reuses it instead of six sines and cosines.
    rot: Option<([f32; 3], Mat3)>,
}

impl Controller {
    /// One control step: from the estimate and the setpoint to the mixer request.
    pub fn step(&mut self, g: &ControlGains, est: &Estimate, sp: &Setpoint, dt: f32) -> WrenchReq {
        self.step_with_yaw(g, &g.yaw, est, sp, dt)
    }

    /// [`Controller::step`] with the yaw gains given apart from `g` (the differential
    /// airframe boosts them with forward speed every step).
    pub fn step_with_yaw(
        &mut self,
        g: &ControlGains,
        yaw: &YawGains,
        est: &Estimate,
        sp: &Setpoint,
        dt: f32,
    ) -> WrenchReq {
        let dt = clamp(finite_or(dt, 0.0), 0.0, 0.1);
        let az = if sp.height_enabled {
            self.height
                .update(&g.height, sp.height, est.height, est.vz, dt)
        } else {
            self.height.reset();
            0.0
        };
        let wz = if sp.yaw_enabled {
            self.yaw.update(yaw, sp.yaw, est.yaw, est.rates[2], dt)
        } else {
            self.yaw.reset();
            0.0
        };
        let ph = &g.physical;
        let f_max = ph.f_max.max(0.0);
        let az_d = az * f_max / ph.mass.max(1e-3);
        let wz_d = wz * f_max / ph.inertia[2].max(1e-6);
        let forward_n = clamp_abs(sp.forward, 1.0) * f_max;
        let (roll, pitch) = if g.rotate_enabled {
            (est.roll, est.pitch)
        } else {
            (0.0, 0.0)
        };
        let e = [roll, pitch, est.yaw];
        let r = match self.rot {
            Some((k, r)) if k == e => r,
            _ => {
                let r = rot_from_euler(e[0], e[1], e[2]);
                self.rot = Some((e, r));
                r
            }
        };
        let (f, t) = fuse_rot(ph, &r, est.rates, az_d, wz_d, forward_n);
        let a = &g.attitude;
        let mut fx = f[0];
        if g.pitch_enabled {
            fx -= f_max * (a.kp_pitch * est.pitch + a.kd_pitch * est.rates[1]);
        }
        let tx = if g.roll_enabled {
            let raw = t[0] - f_max * (a.kp_roll * est.roll + a.kd_roll * est.rates[0]);
            clamp_abs(raw, g.roll_tx_frac * libm::fabsf(f[2]) * g.arm_d)
        } else {
            0.0
        };
        WrenchReq {
            fx,
            fz: f[2],
            tx,
            tz: t[2],
        }
    }

    /// Clears the integrators (on disarm, mode change).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-5
    }

    #[test]
    fn height_pid_hand_values_and_integrator_limits() {
        let g = HeightGains {
            kp: 0.9,
            kd: 1.2,
            ki: 1.0,
            i_lo: -0.1,
            i_hi: 0.15,
        };
        let mut pid = HeightPid::default();
        // e = 1 m, vz = 0.5: 0.9 − 0.6 + I(=0.004).
        let a = pid.update(&g, 3.0, 2.0, 0.5, 0.004);
        assert!(close(a, 0.9 - 0.6 + 0.004), "{a}");
        for _ in 0..1000 {
            pid.update(&g, 3.0, 2.0, 0.0, 0.004);
        }
        assert!(close(pid.i, 0.15));
        for _ in 0..10000 {
            pid.update(&g, 0.0, 2.0, 0.0, 0.004);
        }
        assert!(close(pid.i, -0.1));
    }

    #[test]
    fn yaw_cascade_wraps_and_clamps() {
        let g = YawGains {
            kd: 0.0,
            kdd: 0.0,
            ..YawGains::default()
        };
        let mut y = YawCascade::default();
        // From 3.0 rad to −3.0 rad is +0.283 rad the short way, not −6 rad.
        let out = y.update(&g, -3.0, 3.0, 0.0, 0.004);
        let e = wrap_pi(-3.0 - 3.0);
        assert!(e > 0.0 && e < 0.3);
        assert!(close(out, 0.03 * e), "{out}");
        // A 2 rad error is clamped to π/5.
        let out = y.update(&g, 2.0, 0.0, 0.0, 0.004);
        assert!(close(out, 0.03 * PI / 5.0));
        // Rate damping opposes the yaw rate.
        let g = YawGains::default();
        let out = YawCascade::default().update(&g, 0.0, 0.0, 1.0, 0.004);
        assert!(close(out, -0.045 - 0.03), "{out}");
    }

    #[test]
    fn differential_yaw_boost_fades_with_forward_force() {
        let g = YawGains::default();
        let b = g.boosted(0.04, 0.0, 0.6);
        assert!(close(b.kp, 1.74) && close(b.kd, 0.085) && close(b.kpp, g.kpp));
        let b = g.boosted(0.04, -0.3, 0.6);
        assert!(close(b.kp, 1.72) && close(b.kd, 0.065));
        assert_eq!(g.boosted(0.04, 0.9, 0.6), g);
    }

    #[test]
    fn yaw_integrators_are_clamped() {
        let g = YawGains {
            ki: 10.0,
            ki_rate: 10.0,
            rate_i_max: 0.05,
            ..YawGains::default()
        };
        let mut y = YawCascade::default();
        for _ in 0..10000 {
            y.update(&g, 1.0, 0.0, 0.0, 0.004);
        }
        assert!(close(y.i_yaw, PI / 4.0));
        assert!(close(y.i_rate, 0.05));
    }

    #[test]
    fn visual_servo_signs() {
        let k = ServoGains {
            k_yaw: 0.01,
            k_h: 0.02,
        };
        let (ep, eh) = visual_servo(&k, [120.0, 80.0], [170.0, 60.0]);
        assert!(close(ep, -0.5)); // target to the right → turn right (yaw down)
        assert!(close(eh, 0.4)); // target above → climb
        assert_eq!(charge_feed_forward(30.0, 40.0, 0.5), 0.0);
        assert_eq!(charge_feed_forward(40.0, 40.0, 0.5), 0.5);
        assert_eq!(charge_feed_forward(f32::NAN, 40.0, 0.5), 0.0);
    }

    #[test]
    fn fusion_hand_values() {
        // Neutrally buoyant, level, at rest: force is m·a, no torque.
        let p = Physical::default();
        let (f, t) = fuse(&p, (0.0, 0.0, 0.7), [0.0; 3], 0.5, 2.0, 0.1);
        assert!(
            close(f[0], 0.1) && close(f[1], 0.0) && close(f[2], 0.1),
            "{f:?}"
        );
        assert!(close(t[0], 0.0) && close(t[2], 0.02 * 2.0), "{t:?}");
        // 10 g heavy: the controller adds the missing 0.098 N of lift.
        let heavy = Physical {
            buoyancy: 0.19 * G,
            ..p
        };
        let (f, _) = fuse(&heavy, (0.0, 0.0, 0.0), [0.0; 3], 0.0, 0.0, 0.0);
        assert!(close(f[2], 0.01 * G), "{f:?}");
        // Rolled by 0.2 rad: the restoring torque −l f_b sin φ is compensated by +l f_b sin φ.
        let (_, t) = fuse(&p, (0.2, 0.0, 0.0), [0.0; 3], 0.0, 0.0, 0.0);
        assert!(
            close(t[0], p.l_buoy * p.buoyancy * libm::sinf(0.2)),
            "{t:?}"
        );
        // Gyroscopic term: ω = [1, 0, 1] with J = diag(0.02, 0.03, 0.05) → ω×Jω = [0, −0.03, 0].
        let pj = Physical {
            inertia: [0.02, 0.03, 0.05],
            ..p
        };
        let (_, t) = fuse(&pj, (0.0, 0.0, 0.0), [1.0, 0.0, 1.0], 0.0, 0.0, 0.0);
        assert!(
            close(t[1], 0.02 - 0.05) && close(t[0], 0.0) && close(t[2], 0.0),
            "{t:?}"
        );
        // Pitched nose-down: the vertical request shows up partly as forward force.
        let (f, _) = fuse(&p, (0.0, 0.3, 0.0), [0.0; 3], 1.0, 0.0, 0.0);
        assert!(close(f[0], -0.2 * libm::sinf(0.3)) && close(f[2], 0.2 * libm::cosf(0.3)));
    }

    #[test]
    fn controller_disabled_loops_reset() {
        let g = ControlGains {
            height: HeightGains {
                ki: 1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let mut c = Controller::default();
        let est = Estimate::default();
        let sp = Setpoint {
            height: 1.0,
            height_enabled: true,
            yaw_enabled: true,
            ..Default::default()
        };
        let r = c.step(&g, &est, &sp, 0.004);
        // 1 m below the setpoint, at rest: kpz·1 = 0.9 of one rotor's thrust.
        assert!(
            (r.fz - (0.9 + 0.004) * g.physical.f_max).abs() < 1e-5,
            "{}",
            r.fz
        );
        assert_eq!(r.tx, 0.0, "roll channel off by default");
        assert!(c.height.i > 0.0);
        let off = Setpoint {
            height_enabled: false,
            yaw_enabled: false,
            ..sp
        };
        let r = c.step(&g, &est, &off, 0.004);
        assert!(close(r.fz, 0.0) && c.height.i == 0.0);
    }
}
