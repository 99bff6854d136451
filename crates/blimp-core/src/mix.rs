//! Actuation: from a desired body wrench to rotor thrusts and tilt angles `(f_i, α_i)`, and
//! from those to ESC pulse widths and servo angles.
//!
//! # Geometry and sign convention (paper, eqs. forceB / torqueB)
//! Rotor `i` sits at `p_1 = [0, −d, l_b]`, `p_2 = [0, d, l_b]` in the body frame and pushes
//! `f_i·[cos α_i, 0, sin α_i]`. Then
//! `f = Σ f_i [cos α_i, 0, sin α_i]` and `τ = Σ f_i (p_i × [cos α_i, 0, sin α_i])`, i.e.
//! `τ_x = d (f_2z − f_1z)`, `τ_y = l_b f_x`, `τ_z = d (f_1x − f_2x)`.
//! Solving for the bicopter gives `f_1x = ½(f_x + τ_z/d)`, `f_2x = ½(f_x − τ_z/d)`,
//! `f_1z = ½(f_z − τ_x/d)`, `f_2z = ½(f_z + τ_x/d)`, `f_i = √(f_ix² + f_iz²)`,
//! `α_i = atan2(f_iz, f_ix)`. (The paper's printed eq. actuation has the opposite signs on the
//! torque terms for its own `p_i`; the forms here are the ones that satisfy forceB/torqueB,
//! checked by a property test. `atan2` replaces `arctan` so backward thrust works.)
//! `τ_y` is not controllable (it always equals `l_b f_x`), nor is `f_y`.
//!
//! # Saturation
//! When a rotor would exceed `f_max`, both thrusts are scaled by the same factor: the
//! direction of every force and torque component (and so its sign) is kept. Non-finite
//! requests are treated as zero: no output is ever NaN.

use crate::math::{clamp, clamp_abs, finite_or};
use core::f32::consts::PI;

/// Desired body-frame force and torque components the mixers can act on (N, N·m).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WrenchReq {
    /// Forward force `f_x`, N.
    pub fx: f32,
    /// Upward force `f_z`, N.
    pub fz: f32,
    /// Roll torque `τ_x`, N·m.
    pub tx: f32,
    /// Yaw torque `τ_z`, N·m.
    pub tz: f32,
}

impl WrenchReq {
    fn sanitized(self) -> Self {
        Self {
            fx: finite_or(self.fx, 0.0),
            fz: finite_or(self.fz, 0.0),
            tx: finite_or(self.tx, 0.0),
            tz: finite_or(self.tz, 0.0),
        }
    }
}

/// Limits applied to a request before mixing (the original's input clamps, in SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixLimits {
    /// `|f_x| ≤ fx_max`, N.
    pub fx_max: f32,
    /// `f_z ≥ fz_min`, N.
    pub fz_min: f32,
    /// `f_z ≤ fz_max`, N.
    pub fz_max: f32,
    /// `|τ_x| ≤ tx_max`, N·m.
    pub tx_max: f32,
    /// `|τ_z| ≤ tz_max`, N·m.
    pub tz_max: f32,
}

impl MixLimits {
    /// Applies the limits.
    pub fn apply(&self, r: WrenchReq) -> WrenchReq {
        let r = r.sanitized();
        WrenchReq {
            fx: clamp_abs(r.fx, self.fx_max),
            fz: clamp(r.fz, self.fz_min, self.fz_max),
            tx: clamp_abs(r.tx, self.tx_max),
            tz: clamp_abs(r.tz, self.tz_max),
        }
    }
}

/// Rotor geometry and thrust limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// Half the distance between the rotors, `d`, m (> 0).
    pub d: f32,
    /// Distance of the arm below the centre of mass, `l_b`, m (the paper's `p_i` z component).
    pub lb: f32,
    /// Maximum thrust of one rotor, N.
    pub f_max: f32,
}

impl Geometry {
    fn arm(&self) -> f32 {
        if self.d.is_finite() && self.d > 1e-4 {
            self.d
        } else {
            1e-4
        }
    }
}

/// Rotor thrusts (N, ≥ 0) and tilt angles (rad, `α = 0` pushes along body x).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RotorCmd {
    /// Thrust of rotor 1 and 2, N.
    pub f: [f32; 2],
    /// Tilt of rotor 1 and 2, rad in `(−π, π]`.
    pub alpha: [f32; 2],
    /// True when saturation scaled the thrusts down.
    pub saturated: bool,
}

/// Body force and torque produced by `cmd` (eqs. forceB and torqueB).
pub fn wrench_of(cmd: &RotorCmd, g: &Geometry) -> ([f32; 3], [f32; 3]) {
    let mut f = [0.0; 3];
    let mut t = [0.0; 3];
    let ys = [-g.d, g.d];
    for ((fi, ai), y) in cmd.f.iter().zip(cmd.alpha).zip(ys) {
        let u = [libm::cosf(ai), 0.0, libm::sinf(ai)];
        let c = crate::math::cross([0.0, y, g.lb], u);
        for k in 0..3 {
            f[k] += fi * u[k];
            t[k] += fi * c[k];
        }
    }
    (f, t)
}

fn saturate(mut f: [f32; 2], f_max: f32) -> ([f32; 2], bool) {
    let f_max = if f_max.is_finite() && f_max > 0.0 {
        f_max
    } else {
        0.0
    };
    for x in &mut f {
        *x = finite_or(*x, 0.0).max(0.0);
    }
    let m = f[0].max(f[1]);
    if m > f_max {
        let k = if m > 0.0 { f_max / m } else { 0.0 };
        (
            [clamp(f[0] * k, 0.0, f_max), clamp(f[1] * k, 0.0, f_max)],
            true,
        )
    } else {
        (f, false)
    }
}

/// Bicopter mixer: two rotors, each on its own tilt servo.
pub fn bicopter(req: WrenchReq, g: &Geometry) -> RotorCmd {
    let r = req.sanitized();
    let d = g.arm();
    let f1x = 0.5 * (r.fx + r.tz / d);
    let f2x = 0.5 * (r.fx - r.tz / d);
    let f1z = 0.5 * (r.fz - r.tx / d);
    let f2z = 0.5 * (r.fz + r.tx / d);
    let f = [
        libm::sqrtf(f1x * f1x + f1z * f1z),
        libm::sqrtf(f2x * f2x + f2z * f2z),
    ];
    let alpha = [libm::atan2f(f1z, f1x), libm::atan2f(f2z, f2x)];
    let (f, saturated) = saturate(f, g.f_max);
    RotorCmd {
        f,
        alpha: [finite_or(alpha[0], 0.0), finite_or(alpha[1], 0.0)],
        saturated,
    }
}

/// Differential-drive mixer (the paper's module): one shared tilt servo, so `α_1 = α_2 = α`.
///
/// The achievable set is `f_x, f_z, τ_z` with `τ_x = −tan α · τ_z` and `|τ_z| ≤ d |f_x|`.
/// When yaw torque is asked with too little forward force (`|τ_z| > d|f_x|`), `f_x` is raised
/// to `|τ_z|/d` in its own direction (forward if zero), as the original does (`fx = 10|τz|`),
/// so the blimp keeps yaw authority; `τ_x` is ignored.
pub fn differential(req: WrenchReq, g: &Geometry) -> RotorCmd {
    let r = req.sanitized();
    let d = g.arm();
    let mut fx = r.fx;
    let need = libm::fabsf(r.tz) / d;
    if libm::fabsf(fx) < need {
        fx = if fx < 0.0 { -need } else { need };
    }
    let big_f = libm::sqrtf(fx * fx + r.fz * r.fz);
    let alpha = finite_or(libm::atan2f(r.fz, fx), 0.0);
    // cos α = fx / |F| (no cosine needed).
    let c = if big_f > 0.0 { fx / big_f } else { 1.0 };
    let diff = if libm::fabsf(c) > 1e-6 && big_f > 0.0 {
        clamp_abs(r.tz / (d * c), big_f)
    } else {
        0.0
    };
    let f = [0.5 * (big_f + diff), 0.5 * (big_f - diff)];
    let (f, saturated) = saturate(f, g.f_max);
    RotorCmd {
        f,
        alpha: [alpha, alpha],
        saturated,
    }
}

/// The ESC thrust model of the original: a unit command `v ∈ [0, 1]` is `35·v` grams of
/// thrust, and the pulse width is `(F − b)/a` µs, clamped to `[us_min, us_max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustModel {
    /// Slope `a`, grams per µs.
    pub a: f32,
    /// Offset `b`, grams.
    pub b: f32,
    /// Thrust at `v = 1`, grams.
    pub grams_max: f32,
    /// Lowest pulse (motor off / minimum throttle), µs.
    pub us_min: u16,
    /// Highest pulse, µs.
    pub us_max: u16,
}

impl Default for ThrustModel {
    fn default() -> Self {
        Self {
            a: 0.042_337_045,
            b: -46.582_443,
            grams_max: 35.0,
            us_min: 1100,
            us_max: 2000,
        }
    }
}

impl ThrustModel {
    /// Pulse width for a unit command (clamped to `[0, 1]`).
    pub fn us_from_unit(&self, v: f32) -> u16 {
        let v = clamp(v, 0.0, 1.0);
        let grams = v * self.grams_max;
        let a = if self.a.abs() > 1e-9 { self.a } else { 1e-9 };
        let us = finite_or((grams - self.b) / a, f32::from(self.us_min));
        let us = clamp(us, f32::from(self.us_min), f32::from(self.us_max));
        libm::roundf(us) as u16
    }

    /// Thrust in grams that a pulse width produces (inverse model, for the twin).
    pub fn grams_from_us(&self, us: u16) -> f32 {
        let g = self.a * f32::from(us) + self.b;
        clamp(g, 0.0, self.grams_max)
    }
}

/// How a tilt angle maps onto a 0–180° hobby-servo command (the original's `servoBeta`,
/// `servoRange` and the mirrored second servo).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoMap {
    /// Offset added to the angle, degrees (`α = 0` ↦ `beta`).
    pub beta_deg: f32,
    /// Mechanical range of the tilt, degrees (the servo's 0–180° command spans it).
    pub range_deg: f32,
}

impl ServoMap {
    /// Servo command (0–180°) for tilt `alpha` (rad); `mirrored` for the second servo.
    /// The angle is first wrapped by ±360° into the reachable window when that helps, then
    /// clamped to the window.
    pub fn command_deg(&self, alpha: f32, mirrored: bool) -> f32 {
        let range = if self.range_deg.is_finite() && self.range_deg > 1.0 {
            self.range_deg
        } else {
            180.0
        };
        let mut a = finite_or(alpha, 0.0) * 180.0 / PI + finite_or(self.beta_deg, 0.0);
        if a < 0.0 && a + 360.0 <= range {
            a += 360.0;
        } else if a > range && a - 360.0 >= 0.0 {
            a -= 360.0;
        }
        let s = clamp(a, 0.0, range) * 180.0 / range;
        if mirrored { 180.0 - s } else { s }
    }

    /// Tilt angle (rad) a servo command corresponds to (inverse, for the twin).
    pub fn alpha_from_command(&self, cmd_deg: f32, mirrored: bool) -> f32 {
        let range = if self.range_deg > 1.0 {
            self.range_deg
        } else {
            180.0
        };
        let s = if mirrored { 180.0 - cmd_deg } else { cmd_deg };
        (s * range / 180.0 - self.beta_deg) * PI / 180.0
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const G: Geometry = Geometry {
        d: 0.1,
        lb: 0.05,
        f_max: 0.35,
    };

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn thrust_model_endpoints() {
        let m = ThrustModel::default();
        assert_eq!(m.us_from_unit(0.0), 1100);
        assert_eq!(m.us_from_unit(1.0), 1927);
        assert_eq!(m.us_from_unit(0.5), 1514); // (17.5 + 46.58)/0.042337 = 1513.6
        assert_eq!(m.us_from_unit(7.0), 1927);
        assert_eq!(m.us_from_unit(f32::NAN), 1100);
        assert!(close(m.grams_from_us(1514), 17.5, 0.05));
    }

    #[test]
    fn bicopter_hand_computed_cases() {
        // Pure forward force: both rotors level, half each.
        let c = bicopter(
            WrenchReq {
                fx: 0.2,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.1, 1e-6) && close(c.f[1], 0.1, 1e-6));
        assert!(close(c.alpha[0], 0.0, 1e-6) && close(c.alpha[1], 0.0, 1e-6));
        // Pure lift: both rotors point up.
        let c = bicopter(
            WrenchReq {
                fz: 0.3,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.15, 1e-6) && close(c.alpha[0], PI / 2.0, 1e-6));
        assert!(close(c.alpha[1], PI / 2.0, 1e-6));
        // Pure yaw torque 0.01 N·m at d = 0.1: f1x = +0.05, f2x = −0.05 (rotor 2 backwards).
        let c = bicopter(
            WrenchReq {
                tz: 0.01,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.05, 1e-6) && close(c.f[1], 0.05, 1e-6));
        assert!(close(c.alpha[0], 0.0, 1e-6) && close(c.alpha[1], PI, 1e-6));
        // Forward + lift 45°: f = √2·0.1 each at π/4.
        let c = bicopter(
            WrenchReq {
                fx: 0.2,
                fz: 0.2,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.141_421_36, 1e-6) && close(c.alpha[0], PI / 4.0, 1e-6));
        // Roll torque: tx = 0.01 → f1z = ½(0.2 − 0.1) = 0.05, f2z = 0.15.
        let c = bicopter(
            WrenchReq {
                fz: 0.2,
                tx: 0.01,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.05, 1e-6) && close(c.f[1], 0.15, 1e-6));
        // Zero request: zero thrust, no NaN.
        let c = bicopter(WrenchReq::default(), &G);
        assert_eq!(c.f, [0.0, 0.0]);
        assert!(c.alpha.iter().all(|a| a.is_finite()));
        // Saturation: 2 N of lift is far beyond 2·0.35; both at f_max, still straight up.
        let c = bicopter(
            WrenchReq {
                fz: 2.0,
                ..Default::default()
            },
            &G,
        );
        assert!(c.saturated && close(c.f[0], 0.35, 1e-6) && close(c.f[1], 0.35, 1e-6));
        assert!(close(c.alpha[0], PI / 2.0, 1e-6));
    }

    #[test]
    fn differential_hand_computed_cases() {
        // Forward + yaw: α = 0, f1 − f2 = τz/d = 0.1.
        let c = differential(
            WrenchReq {
                fx: 0.2,
                tz: 0.01,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.15, 1e-6) && close(c.f[1], 0.05, 1e-6));
        assert_eq!(c.alpha[0], c.alpha[1]);
        // Pure lift: shared servo up, equal thrust.
        let c = differential(
            WrenchReq {
                fz: 0.2,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.alpha[0], PI / 2.0, 1e-6) && close(c.f[0], 0.1, 1e-6));
        // Yaw with no forward force: fx is raised to |τz|/d = 0.1, all on rotor 1.
        let c = differential(
            WrenchReq {
                tz: 0.01,
                ..Default::default()
            },
            &G,
        );
        assert!(close(c.f[0], 0.1, 1e-6) && close(c.f[1], 0.0, 1e-6));
        let (f, t) = wrench_of(&c, &G);
        assert!(close(f[0], 0.1, 1e-6) && close(t[2], 0.01, 1e-6));
    }

    #[test]
    fn servo_mapping_matches_original() {
        // GS settings: beta 180, range 360 → α = 0 at mid travel.
        let m = ServoMap {
            beta_deg: 180.0,
            range_deg: 360.0,
        };
        assert!(close(m.command_deg(0.0, false), 90.0, 1e-4));
        assert!(close(m.command_deg(0.0, true), 90.0, 1e-4));
        assert!(close(m.command_deg(PI / 2.0, false), 135.0, 1e-4));
        assert!(close(m.command_deg(PI / 2.0, true), 45.0, 1e-4));
        // FW defaults: beta 90, range 260; α = −π/2 → 0°, α = 170° → 180°, beyond clamps.
        let m = ServoMap {
            beta_deg: 90.0,
            range_deg: 260.0,
        };
        assert!(close(m.command_deg(-PI / 2.0, false), 0.0, 1e-4));
        assert!(close(
            m.command_deg(170f32.to_radians(), false),
            180.0,
            1e-3
        ));
        assert!(close(m.command_deg(PI, false), 180.0, 1e-4));
        assert!(m.command_deg(f32::NAN, false).is_finite());
        // Inverse.
        let a = m.alpha_from_command(m.command_deg(0.7, true), true);
        assert!(close(a, 0.7, 1e-4));
    }

    fn feasible_bicopter() -> impl Strategy<Value = WrenchReq> {
        (-0.3f32..0.3, -0.3f32..0.3, -0.01f32..0.01, -0.01f32..0.01)
            .prop_map(|(fx, fz, tx, tz)| WrenchReq { fx, fz, tx, tz })
    }

    proptest! {
        #[test]
        fn bicopter_reproduces_feasible_requests(r in feasible_bicopter()) {
            let c = bicopter(r, &G);
            prop_assume!(!c.saturated);
            let (f, t) = wrench_of(&c, &G);
            prop_assert!((f[0] - r.fx).abs() < 1e-4);
            prop_assert!(f[1].abs() < 1e-6);
            prop_assert!((f[2] - r.fz).abs() < 1e-4);
            prop_assert!((t[0] - r.tx).abs() < 1e-4);
            prop_assert!((t[1] - G.lb * r.fx).abs() < 1e-4);
            prop_assert!((t[2] - r.tz).abs() < 1e-4);
        }

        #[test]
        fn differential_reproduces_feasible_requests(
            fx in 0.02f32..0.3, fz in -0.3f32..0.3, k in -1.0f32..1.0, back in any::<bool>()
        ) {
            let fx = if back { -fx } else { fx };
            let tz = k * G.d * fx.abs(); // |τz| ≤ d|fx|
            let r = WrenchReq { fx, fz, tx: 0.0, tz };
            let c = differential(r, &G);
            prop_assume!(!c.saturated);
            let (f, t) = wrench_of(&c, &G);
            let a = c.alpha[0];
            prop_assert!((f[0] - fx).abs() < 1e-4);
            prop_assert!((f[2] - fz).abs() < 1e-4);
            prop_assert!((t[2] - tz).abs() < 1e-4);
            prop_assert!((t[0] + libm::tanf(a) * tz).abs() < 1e-4);
        }

        #[test]
        fn saturation_keeps_signs_and_is_finite(
            fx in -100f32..100.0, fz in -100f32..100.0, tx in -10f32..10.0, tz in -10f32..10.0,
            diff in any::<bool>()
        ) {
            let r = WrenchReq { fx, fz, tx, tz };
            let c = if diff { differential(r, &G) } else { bicopter(r, &G) };
            prop_assert!(c.f.iter().chain(c.alpha.iter()).all(|x| x.is_finite()));
            prop_assert!(c.f.iter().all(|f| *f >= 0.0 && *f <= G.f_max + 1e-6));
            let (f, t) = wrench_of(&c, &G);
            let same = |got: f32, want: f32| want.abs() < 1e-3 || got * want >= 0.0;
            prop_assert!(same(f[0], fx), "fx {} vs {}", f[0], fx);
            prop_assert!(same(f[2], fz), "fz {} vs {}", f[2], fz);
            prop_assert!(same(t[2], tz), "tz {} vs {}", t[2], tz);
            if !diff {
                prop_assert!(same(t[0], tx), "tx {} vs {}", t[0], tx);
            }
        }

        #[test]
        fn garbage_in_never_nan(fx in any::<f32>(), fz in any::<f32>(), tx in any::<f32>(), tz in any::<f32>()) {
            let r = WrenchReq { fx, fz, tx, tz };
            for c in [bicopter(r, &G), differential(r, &G)] {
                prop_assert!(c.f.iter().chain(c.alpha.iter()).all(|x| x.is_finite()));
            }
            let l = MixLimits { fx_max: 0.5, fz_min: -0.1, fz_max: 0.7, tx_max: 0.03, tz_max: 0.03 };
            let a = l.apply(r);
            prop_assert!(a.fx.is_finite() && a.fz.is_finite() && a.tx.is_finite() && a.tz.is_finite());
        }
    }
}
