//! Rigid-body dynamics of one Mochi blimp: the paper's Newton–Euler model.
//!
//! ```text
//! m_t r̈      = R f + f_e − k |ṙ − w| (ṙ − w)        (newton; w = local wind)
//! J ω̇ + ω×Jω = τ + τ_e − D_τ ω − τ_yaw(ω_z) ẑ       (euler)
//! f = Σ f_i [cos α_i, 0, sin α_i]ᵀ                   (forceB)
//! τ = Σ f_i p_i × [cos α_i, 0, sin α_i]ᵀ             (torqueB)
//! f_e = [0, 0, f_b − m g]ᵀ,  τ_e = (R [0,0,l]ᵀ) × [0, 0, f_b]ᵀ
//! ```
//!
//! `m_t` is the moving mass plus the added mass of a sphere (½ ρ V). The paper's damping
//! `D_f`, `D_τ` is written here as the drag laws it stands for at the speeds the blimps fly
//! (0.2–0.8 m/s: envelope Reynolds numbers 1.7·10⁴–6.7·10⁴, where a sphere's drag is
//! quadratic): the sphere's pressure drag `k = ½ ρ C_d A` for translation and, for yaw,
//! `τ_yaw = c_s |ω|^½ ω + c_n |ω| ω` (laminar skin friction of the rotating envelope and the
//! net's plate drag). Every constant is derived from the paper's numbers in
//! [`BlimpParams::derive`]; `docs/sim.md` shows the arithmetic and a speed-against-thrust table.
//! Integration: semi-implicit Euler at a fixed step (200 Hz by default), inputs held over the
//! step, checked against classic RK4 in the tests.

use nalgebra::{UnitQuaternion, Vector3};

/// Physical facts the model is derived from (paper and textbook values).
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicalSpec {
    /// Air density, kg/m³ (20 °C, sea level).
    pub rho_air: f64,
    /// Helium density, kg/m³ (20 °C, 1 atm).
    pub rho_helium: f64,
    /// Kinematic viscosity of air, m²/s.
    pub nu_air: f64,
    /// Gravity, m/s².
    pub g: f64,
    /// Balloon radius, m (50-inch diameter → 0.635 m).
    pub radius: f64,
    /// Net lift of the filled balloon, kg (paper: 120 g).
    pub net_lift: f64,
    /// Frame mass, kg (paper: 18.7 g); part of the gondola mass.
    pub frame_mass: f64,
    /// How much heavier than neutral the blimp is trimmed, kg (positive sinks).
    pub trim_heavy: f64,
    /// Depth of the gondola (frame, electronics) below the balloon centre, m.
    pub gondola_depth: f64,
    /// Mass of the two motor stacks at the arm ends, kg (part of the gondola mass).
    pub motor_stack_mass: f64,
    /// Half arm length d: each rotor sits d from the body z axis, m (original `lx` 0.1).
    pub arm_half: f64,
    /// Drag coefficient of the sphere (sub-critical Reynolds number).
    pub sphere_cd: f64,
    /// Area of the capture net and gondola seen broadside, m².
    pub net_area: f64,
    /// Lever of the net about the yaw axis, m.
    pub net_lever: f64,
    /// Maximum thrust of one rotor, N (original ESC model: 35 g).
    pub max_thrust: f64,
    /// Reference rate for linearising roll and pitch drag, rad/s.
    pub omega_ref: f64,
    /// First-order time constant of a rotor's thrust, s.
    pub motor_tau: f64,
    /// Slew rate of a tilt servo, rad/s.
    pub servo_rate: f64,
}

impl Default for PhysicalSpec {
    fn default() -> Self {
        Self {
            rho_air: 1.204,
            rho_helium: 0.1664,
            nu_air: 1.516e-5,
            g: 9.81,
            radius: 0.635,
            net_lift: 0.120,
            frame_mass: 0.0187,
            trim_heavy: 0.002,
            gondola_depth: 0.685,
            motor_stack_mass: 0.016,
            arm_half: 0.10,
            sphere_cd: 0.47,
            net_area: 0.09,
            net_lever: 0.30,
            max_thrust: 0.035 * 9.81,
            omega_ref: 1.0,
            motor_tau: 0.05,
            servo_rate: 6.0,
        }
    }
}

/// Model constants of one blimp (SI units), derived from a [`PhysicalSpec`].
#[derive(Clone, Debug, PartialEq)]
pub struct BlimpParams {
    /// Balloon radius, m.
    pub radius: f64,
    /// Total mass m (helium, envelope, gondola), kg.
    pub mass: f64,
    /// Added mass of the sphere, ½ ρ V, kg.
    pub added_mass: f64,
    /// Buoyant force f_b = ρ V g, N.
    pub buoyancy: f64,
    /// Gravity, m/s².
    pub g: f64,
    /// Height of the centre of buoyancy above the centre of mass, l, m.
    pub cob_height: f64,
    /// Depth of the rotor arm below the centre of mass, l_b, m.
    pub arm_drop: f64,
    /// Half arm length d, m.
    pub arm_half: f64,
    /// Translational drag k = ½ ρ C_d A: the drag force is k |v| v, N·s²/m².
    pub drag_quad: f64,
    /// Linear rotational damping D_τ (diagonal: roll and pitch; yaw's is in `yaw_drag`),
    /// N·m·s.
    pub drag_rot: Vector3<f64>,
    /// Yaw drag: the torque is (c_s |ω_z|^½ + c_n |ω_z|) ω_z with `[c_s, c_n]` in N·m·s^1.5
    /// and N·m·s².
    pub yaw_drag: [f64; 2],
    /// Inertia J (diagonal, about the centre of mass), kg·m².
    pub inertia: Vector3<f64>,
    /// Maximum thrust per rotor, N.
    pub max_thrust: f64,
    /// Rotor time constant, s.
    pub motor_tau: f64,
    /// Servo slew rate, rad/s.
    pub servo_rate: f64,
}

impl Default for BlimpParams {
    fn default() -> Self {
        Self::derive(&PhysicalSpec::default())
    }
}

impl BlimpParams {
    /// Derives every constant from physics (see `docs/sim.md`).
    pub fn derive(s: &PhysicalSpec) -> Self {
        use core::f64::consts::PI;
        let r = s.radius;
        let volume = 4.0 / 3.0 * PI * r.powi(3);
        let m_air = s.rho_air * volume;
        let m_he = s.rho_helium * volume;
        // Net lift = (ρ_air − ρ_He) V − m_env  ⇒  the envelope mass.
        let m_env = (s.rho_air - s.rho_helium) * volume - s.net_lift;
        // Gondola (frame, electronics, battery, ballast) trims to neutral (+ trim_heavy).
        let m_g = s.net_lift + s.trim_heavy;
        let mass = m_he + m_env + m_g;
        let added_mass = 0.5 * m_air;
        let buoyancy = m_air * s.g;
        // Centre of mass below the balloon centre; buoyancy acts at the balloon centre.
        let z_c = m_g * s.gondola_depth / mass;
        let arm_drop = s.gondola_depth - z_c;
        // Inertia: thin spherical shell (envelope), helium does not co-rotate (ideal fluid),
        // gondola as a point mass, motors at the arm ends, parallel-axis terms for the shift.
        let shell = 2.0 / 3.0 * m_env * r * r;
        let shift = (m_env + m_he + added_mass) * z_c * z_c;
        let j_zz = shell + s.motor_stack_mass * s.arm_half * s.arm_half;
        let j_xx = shell + shift + m_g * arm_drop * arm_drop;
        let j_yy = j_xx;
        // Translational drag: the sphere's pressure drag ½ρC_dA v² (C_d of the sub-critical
        // range, which holds from 0.01 m/s to 3 m/s for this sphere).
        let area = PI * r * r;
        let k_quad = 0.5 * s.rho_air * s.sphere_cd * area;
        // Yaw drag: laminar boundary layer on a rotating sphere, C_M = 6.8/√Re with
        // Re = ω r²/ν, T = C_M ½ρω²r⁵ = 6.8 √ν ½ρ r⁴ ω^1.5, plus the net's plate drag
        // ½ρ·1.2·A_net·lever³ ω².
        let c_skin = 6.8 * s.nu_air.sqrt() * 0.5 * s.rho_air * r.powi(4);
        let c_net = 0.5 * s.rho_air * 1.2 * s.net_area * s.net_lever.powi(3);
        // Roll and pitch swing by a few degrees at most: the same two laws linearised at
        // ω_ref, plus the sphere's drag acting l above the centre of mass, linearised at the
        // middle of the flown speeds (k · 0.5 m/s · l²).
        let w = s.omega_ref;
        let d_tilt = c_skin * w.sqrt() + c_net * w + k_quad * 0.5 * z_c * z_c;
        Self {
            radius: r,
            mass,
            added_mass,
            buoyancy,
            g: s.g,
            cob_height: z_c,
            arm_drop,
            arm_half: s.arm_half,
            drag_quad: k_quad,
            drag_rot: Vector3::new(d_tilt, d_tilt, 0.0),
            yaw_drag: [c_skin, c_net],
            inertia: Vector3::new(j_xx, j_yy, j_zz),
            max_thrust: s.max_thrust,
            motor_tau: s.motor_tau,
            servo_rate: s.servo_rate,
        }
    }

    /// Moving mass used for translation: m + added mass.
    pub fn translational_mass(&self) -> f64 {
        self.mass + self.added_mass
    }

    /// Position of rotor i (0 or 1) in the body frame: p_1 = [0, −d, −l_b], p_2 = [0, d, −l_b].
    pub fn rotor_position(&self, i: usize) -> Vector3<f64> {
        let s = if i == 0 { -1.0 } else { 1.0 };
        Vector3::new(0.0, s * self.arm_half, -self.arm_drop)
    }
}

/// Commanded actuation of the two servo–rotor stacks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Actuation {
    /// Commanded thrust of each rotor as a fraction of full thrust, 0..=1.
    pub thrust: [f64; 2],
    /// Commanded tilt α_i of each stack, rad (0 = along x_B, +π/2 = up).
    pub tilt: [f64; 2],
}

/// Dynamic state of one blimp.
#[derive(Clone, Debug, PartialEq)]
pub struct BlimpState {
    /// Position of the centre of mass in the world frame {W} (x north, z up), m.
    pub pos: Vector3<f64>,
    /// Velocity in {W}, m/s.
    pub vel: Vector3<f64>,
    /// Attitude: rotation from {B} to {W}.
    pub att: UnitQuaternion<f64>,
    /// Body rates in {B}, rad/s.
    pub omega: Vector3<f64>,
    /// Actual thrust of each rotor (after the motor lag), N.
    pub thrust: [f64; 2],
    /// Actual tilt of each stack (after the servo slew), rad.
    pub tilt: [f64; 2],
}

impl BlimpState {
    /// A blimp at rest at `pos` heading `yaw` rad.
    pub fn at_rest(pos: Vector3<f64>, yaw: f64) -> Self {
        Self {
            pos,
            vel: Vector3::zeros(),
            att: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            omega: Vector3::zeros(),
            thrust: [0.0; 2],
            tilt: [0.0; 2],
        }
    }

    /// Roll, pitch, yaw (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        self.att.euler_angles()
    }

    /// Centre of the balloon (and of its collision sphere) in {W}.
    pub fn balloon_centre(&self, p: &BlimpParams) -> Vector3<f64> {
        self.pos + self.att * Vector3::new(0.0, 0.0, p.cob_height)
    }
}

/// Net body-frame force and torque of the rotors (eqs. forceB, torqueB).
pub fn rotor_wrench(
    p: &BlimpParams,
    thrust: [f64; 2],
    tilt: [f64; 2],
) -> (Vector3<f64>, Vector3<f64>) {
    let mut f = Vector3::zeros();
    let mut tau = Vector3::zeros();
    // The differential airframe tilts both stacks together: one sine and cosine then.
    let sc0 = tilt[0].sin_cos();
    let sc = [
        sc0,
        if tilt[1] == tilt[0] {
            sc0
        } else {
            tilt[1].sin_cos()
        },
    ];
    for (i, (sin, cos)) in sc.into_iter().enumerate() {
        let dir = Vector3::new(cos, 0.0, sin);
        let fi = dir * thrust[i];
        f += fi;
        tau += p.rotor_position(i).cross(&fi);
    }
    (f, tau)
}

#[derive(Clone, Copy)]
struct Deriv {
    dvel: Vector3<f64>,
    domega: Vector3<f64>,
}

/// Inputs and constants held over one step.
struct Held {
    f_b: Vector3<f64>,
    tau_b: Vector3<f64>,
    /// Gravity, buoyancy and the external force, {W}, N.
    f_w: Vector3<f64>,
    /// Local wind, {W}, m/s.
    wind: Vector3<f64>,
    /// l f_b: the righting torque's scale, N·m.
    lfb: f64,
    inv_mt: f64,
    drag_quad: f64,
    drag_rot: Vector3<f64>,
    yaw_drag: [f64; 2],
    inertia: Vector3<f64>,
    inv_inertia: Vector3<f64>,
}

/// The state derivative at (`vel`, `q`, `omega`); `q` need not be normalised.
fn derivative(
    vel: &Vector3<f64>,
    q: &nalgebra::Quaternion<f64>,
    omega: &Vector3<f64>,
    u: &Held,
) -> Deriv {
    // R of the normalised q, built once (cheaper than three quaternion rotations); one
    // division for the norm, multiplications after it.
    let inv_n = 1.0 / q.norm();
    let r = UnitQuaternion::new_unchecked(*q * inv_n).to_rotation_matrix();
    let r = r.matrix();
    // Newton: R f_B + f_e − k |v − w| (v − w) + f_ext, over the moving mass.
    let rel = vel - u.wind;
    let dvel = (r * u.f_b + u.f_w - rel * (u.drag_quad * rel.norm())) * u.inv_mt;
    // Righting torque τ_e = Rᵀ((R l ẑ) × f_b ẑ) = l f_b (ẑ × Rᵀẑ) in {B}: with
    // g = Rᵀẑ (the third row of R), ẑ × g = (−g_y, g_x, 0).
    let (gx, gy) = (r[(2, 0)], r[(2, 1)]);
    let tau_e = Vector3::new(-gy * u.lfb, gx * u.lfb, 0.0);
    // Euler, diagonal J: J ω̇ = τ + τ_e − D_τ ω − ω × Jω.
    let gyro = omega.cross(&u.inertia.component_mul(omega));
    let wz = omega.z.abs();
    let yaw = (u.yaw_drag[0] * wz.sqrt() + u.yaw_drag[1] * wz) * omega.z;
    let rhs =
        u.tau_b + tau_e - u.drag_rot.component_mul(omega) - Vector3::new(0.0, 0.0, yaw) - gyro;
    let domega = rhs.component_mul(&u.inv_inertia);
    Deriv { dvel, domega }
}

/// The first-order lag's step factor 1 − e^(−dt/τ), remembered for the last (dt, τ) of this
/// thread (a twin steps every body at one dt and one τ: one `exp` instead of one per body and
/// step).
fn lag_factor(dt: f64, tau: f64) -> f64 {
    use std::cell::Cell;
    thread_local! {
        static LAST: Cell<(f64, f64, f64)> = const { Cell::new((f64::NAN, f64::NAN, 0.0)) };
    }
    LAST.with(|last| {
        let (d, t, a) = last.get();
        if d == dt && t == tau {
            a
        } else {
            let a = 1.0 - (-dt / tau).exp();
            last.set((dt, tau, a));
            a
        }
    })
}

/// Rotor lag and servo slew over `dt` (exact first order; held over the step), then the
/// inputs of the rigid-body step under `forces` (local wind, external force).
fn actuate(
    p: &BlimpParams,
    s: &mut BlimpState,
    cmd: &Actuation,
    dt: f64,
    forces: [&Vector3<f64>; 2],
) -> Held {
    let [wind, f_ext] = forces;
    let a = lag_factor(dt, p.motor_tau.max(1e-6));
    for i in 0..2 {
        let target = cmd.thrust[i].clamp(0.0, 1.0) * p.max_thrust;
        s.thrust[i] += (target - s.thrust[i]) * a;
        let dmax = p.servo_rate * dt;
        let e = cmd.tilt[i] - s.tilt[i];
        s.tilt[i] += e.clamp(-dmax, dmax);
    }
    let (f_b, tau_b) = rotor_wrench(p, s.thrust, s.tilt);
    let f_e = Vector3::new(0.0, 0.0, p.buoyancy - p.mass * p.g);
    Held {
        f_b,
        tau_b,
        f_w: f_e + *f_ext,
        wind: *wind,
        lfb: p.cob_height * p.buoyancy,
        inv_mt: 1.0 / p.translational_mass(),
        drag_quad: p.drag_quad,
        drag_rot: p.drag_rot,
        yaw_drag: p.yaw_drag,
        inertia: p.inertia,
        inv_inertia: p.inertia.map(|j| 1.0 / j),
    }
}

/// Advances `s` by `dt` seconds under actuation `cmd`, local wind `wind` (m/s, {W}) and an
/// extra world-frame force `f_ext` (N; collisions, tethers): the twin's integrator.
///
/// Semi-implicit (symplectic) Euler, as MuJoCo's default: velocities and rates from the
/// forces at the start of the step, then position and attitude from the new velocities
/// (attitude by the first-order quaternion update, renormalised). At 200 Hz the fastest mode
/// of a blimp, its roll/pitch pendulum at about 1.5 rad/s, turns 0.008 rad per step: over a
/// minute and 28 m of manoeuvres in a gust the result stays within 1.5 cm, 0.2° and 2 mm/s
/// of classic RK4 (the tests keep RK4 as the reference), for a quarter of RK4's cost.
pub fn step(
    p: &BlimpParams,
    s: &mut BlimpState,
    cmd: &Actuation,
    wind: &Vector3<f64>,
    f_ext: &Vector3<f64>,
    dt: f64,
) {
    let u = actuate(p, s, cmd, dt, [wind, f_ext]);
    let q0 = *s.att.quaternion();
    let k = derivative(&s.vel, &q0, &s.omega, &u);
    s.vel += k.dvel * dt;
    s.omega += k.domega * dt;
    s.pos += s.vel * dt;
    let w = nalgebra::Quaternion::new(0.0, s.omega.x, s.omega.y, s.omega.z);
    let q = q0 + q0 * w * (0.5 * dt);
    s.att = UnitQuaternion::new_unchecked(q * (1.0 / q.norm()));
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 200.0;

    fn run(p: &BlimpParams, s: &mut BlimpState, cmd: &Actuation, wind: Vector3<f64>, secs: f64) {
        let n = (secs / DT).round() as usize;
        for _ in 0..n {
            step(p, s, cmd, &wind, &Vector3::zeros(), DT);
        }
    }

    #[test]
    fn derived_constants_match_the_paper() {
        let p = BlimpParams::default();
        // At (near) neutral buoyancy the moving mass is about ρ_air·V ≈ 1.29 kg.
        assert!((p.mass - 1.293).abs() < 0.01, "mass {}", p.mass);
        assert!((p.added_mass - 0.646).abs() < 0.01);
        // Trimmed 2 g heavy.
        let net = p.buoyancy - p.mass * p.g;
        assert!((net + 0.002 * 9.81).abs() < 1e-9, "net {net}");
        assert!(p.cob_height > 0.03 && p.cob_height < 0.1);
    }

    /// Terminal forward speed at full thrust on both rotors: band 1.0–2.5 m/s.
    #[test]
    fn terminal_speed_at_full_thrust_is_in_band() {
        let p = BlimpParams::default();
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        let cmd = Actuation {
            thrust: [1.0, 1.0],
            tilt: [0.0, 0.0],
        };
        run(&p, &mut s, &cmd, Vector3::zeros(), 40.0);
        let v = s.vel.x;
        assert!((1.0..2.5).contains(&v), "terminal speed {v}");
        // It flies forward (x) and hardly sideways.
        assert!(s.vel.y.abs() < 0.05);
    }

    /// Height time constant (open loop, step of vertical thrust): band 3–10 s.
    #[test]
    fn height_time_constant_is_in_band() {
        let p = BlimpParams::default();
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        let half_pi = core::f64::consts::FRAC_PI_2;
        let cmd = Actuation {
            thrust: [0.3, 0.3],
            tilt: [half_pi, half_pi],
        };
        let mut t63 = None;
        let mut speeds = vec![];
        for k in 0..(60.0 / DT) as usize {
            step(&p, &mut s, &cmd, &Vector3::zeros(), &Vector3::zeros(), DT);
            speeds.push((k as f64 * DT, s.vel.z));
        }
        let v_end = speeds.last().map(|x| x.1).unwrap_or(0.0);
        assert!(v_end > 0.1, "climbs: {v_end}");
        for (t, v) in &speeds {
            if *v >= 0.632 * v_end {
                t63 = Some(*t);
                break;
            }
        }
        let tau = t63.unwrap_or(f64::MAX);
        assert!((3.0..10.0).contains(&tau), "height time constant {tau}");
    }

    /// Yaw time constant J_zz / (dτ/dω) at the yaw rates the autonomy turns at (0.3–1 rad/s):
    /// lightly damped, band 20–200 s, and the spin-up under 20 % differential thrust is a few
    /// tenths of a rad/s after 5 s.
    #[test]
    fn yaw_time_constant_is_in_band() {
        let p = BlimpParams::default();
        for w in [0.3, 1.0] {
            let [c_s, c_n] = p.yaw_drag;
            // d/dω of (c_s ω^1.5 + c_n ω²).
            let slope = 1.5 * c_s * f64::sqrt(w) + 2.0 * c_n * w;
            let tau = p.inertia.z / slope;
            assert!(
                (20.0..200.0).contains(&tau),
                "yaw time constant {tau} at {w}"
            );
        }
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        let cmd = Actuation {
            thrust: [0.2, 0.0],
            tilt: [0.0, 0.0],
        };
        run(&p, &mut s, &cmd, Vector3::zeros(), 5.0);
        // Rotor 1 at y = −d pushing +x turns the nose to −y... i.e. positive yaw rate.
        let r = s.omega.z;
        assert!(r > 0.05 && r < 1.0, "yaw rate after 5 s {r}");
    }

    /// In a steady 1 m/s gust, an unpowered blimp drifts: after 10 s it moves at 0.55–1.0 m/s
    /// and has drifted 3–8 m (quadratic drag: the relative speed decays as 1/(1 + k t/m_t),
    /// 0.65 m/s and 4.3 m).
    #[test]
    fn drift_in_a_one_metre_per_second_gust() {
        let p = BlimpParams::default();
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        run(
            &p,
            &mut s,
            &Actuation::default(),
            Vector3::new(0.0, 1.0, 0.0),
            10.0,
        );
        assert!((0.55..1.0).contains(&s.vel.y), "drift speed {}", s.vel.y);
        assert!((3.0..8.0).contains(&s.pos.y), "drift {}", s.pos.y);
    }

    /// The buoyancy restoring torque rights a tilted blimp (natural roll/pitch stability).
    #[test]
    fn restoring_torque_rights_a_tilted_blimp() {
        let p = BlimpParams::default();
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        s.att = UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0);
        // Swings back: within a quarter period roll crosses zero (period ≈ 2π√(J/(f_b l))).
        let period =
            2.0 * core::f64::consts::PI * (p.inertia.x / (p.buoyancy * p.cob_height)).sqrt();
        assert!((2.0..8.0).contains(&period), "pendulum period {period}");
        let mut crossed = false;
        for _ in 0..((period / DT) as usize) {
            step(
                &p,
                &mut s,
                &Actuation::default(),
                &Vector3::zeros(),
                &Vector3::zeros(),
                DT,
            );
            if s.euler().0 < 0.0 {
                crossed = true;
                break;
            }
        }
        assert!(crossed);
    }

    /// Energy is not pumped: an unforced tilted blimp's swing amplitude never grows.
    #[test]
    fn free_swing_does_not_grow() {
        let p = BlimpParams::default();
        let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
        s.att = UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0);
        let mut max_late: f64 = 0.0;
        for k in 0..(60.0 / DT) as usize {
            step(
                &p,
                &mut s,
                &Actuation::default(),
                &Vector3::zeros(),
                &Vector3::zeros(),
                DT,
            );
            if k as f64 * DT > 50.0 {
                max_late = max_late.max(s.euler().1.abs());
            }
        }
        assert!(max_late <= 0.2, "amplitude grew to {max_late}");
    }

    /// Classic fourth-order Runge–Kutta over the same forces as [`step`]: the reference the
    /// twin's integrator is checked against (four force evaluations per step, not one).
    fn step_rk4(p: &BlimpParams, s: &mut BlimpState, cmd: &Actuation, wind: Vector3<f64>, dt: f64) {
        let u = actuate(p, s, cmd, dt, [&wind, &Vector3::zeros()]);
        // q̇ = ½ q ⊗ (0, ω) / |q|.
        let qdot = |q: &nalgebra::Quaternion<f64>, w: &Vector3<f64>| {
            (*q * nalgebra::Quaternion::new(0.0, w.x, w.y, w.z)) * (0.5 / q.norm())
        };
        let q0 = *s.att.quaternion();
        let (v0, w0) = (s.vel, s.omega);
        let h = dt / 2.0;
        let k1 = derivative(&v0, &q0, &w0, &u);
        let a1 = qdot(&q0, &w0);
        let (v1, q1, w1) = (v0 + k1.dvel * h, q0 + a1 * h, w0 + k1.domega * h);
        let k2 = derivative(&v1, &q1, &w1, &u);
        let a2 = qdot(&q1, &w1);
        let (v2, q2, w2) = (v0 + k2.dvel * h, q0 + a2 * h, w0 + k2.domega * h);
        let k3 = derivative(&v2, &q2, &w2, &u);
        let a3 = qdot(&q2, &w2);
        let (v3, q3, w3) = (v0 + k3.dvel * dt, q0 + a3 * dt, w0 + k3.domega * dt);
        let k4 = derivative(&v3, &q3, &w3, &u);
        let a4 = qdot(&q3, &w3);
        let w6 = dt / 6.0;
        // ṗ = v at each stage.
        s.pos += (v0 + v1 * 2.0 + v2 * 2.0 + v3) * w6;
        s.vel += (k1.dvel + k2.dvel * 2.0 + k3.dvel * 2.0 + k4.dvel) * w6;
        s.omega += (k1.domega + k2.domega * 2.0 + k3.domega * 2.0 + k4.domega) * w6;
        let q = q0 + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * w6;
        s.att = UnitQuaternion::new_normalize(q);
    }

    /// The twin's integrator against RK4 over a minute of manoeuvres in a gust: thrust and
    /// tilt steps, a turn, a climb. Both at 200 Hz, same inputs.
    #[test]
    fn semi_implicit_euler_tracks_rk4() {
        let p = BlimpParams::default();
        let start = BlimpState::at_rest(Vector3::new(5.0, 5.0, 3.0), 0.4);
        let (mut a, mut b) = (start.clone(), start);
        let mut worst: (f64, f64, f64) = (0.0, 0.0, 0.0);
        for k in 0..(60.0 / DT) as usize {
            let t = k as f64 * DT;
            let cmd = Actuation {
                thrust: match (t / 10.0) as u32 {
                    0 => [0.6, 0.6],
                    1 => [0.8, 0.2],
                    2 => [0.3, 0.9],
                    3 => [1.0, 1.0],
                    4 => [0.0, 0.5],
                    _ => [0.5, 0.5],
                },
                tilt: [0.8 * (0.3 * t).sin(), 0.6 * (0.2 * t).cos()],
            };
            let wind = Vector3::new(0.4 * (0.1 * t).sin(), 0.3, 0.05);
            step(&p, &mut a, &cmd, &wind, &Vector3::zeros(), DT);
            step_rk4(&p, &mut b, &cmd, wind, DT);
            worst.0 = worst.0.max((a.pos - b.pos).norm());
            worst.1 = worst.1.max(a.att.angle_to(&b.att));
            worst.2 = worst.2.max((a.vel - b.vel).norm());
        }
        // It really moved: tens of metres and several turns.
        assert!((a.pos - Vector3::new(5.0, 5.0, 3.0)).norm() > 10.0);
        assert!(worst.0 < 0.03, "position apart by {} m", worst.0);
        assert!(
            worst.1 < 0.5f64.to_radians(),
            "attitude apart by {} rad",
            worst.1
        );
        assert!(worst.2 < 0.005, "velocity apart by {} m/s", worst.2);
    }

    /// The speed-against-thrust table of `docs/sim.md` (both rotors forward at a fraction of
    /// full thrust; the speeds computed there by hand from ½ρC_dA v² = 2 u F_max with
    /// ρ = 1.204, C_d = 0.47, A = π·0.635², F_max = 35 g): the blimp's steady speed matches
    /// it within 3 % at three thrusts, climbing and pitching included.
    #[test]
    fn speeds_at_three_thrusts_match_the_table() {
        const TABLE: [(f64, f64); 3] = [(0.1, 0.438), (0.2, 0.619), (0.3, 0.758)];
        let p = BlimpParams::default();
        for (thrust, speed) in TABLE {
            let mut s = BlimpState::at_rest(Vector3::new(0.0, 0.0, 5.0), 0.0);
            let cmd = Actuation {
                thrust: [thrust; 2],
                tilt: [0.0; 2],
            };
            run(&p, &mut s, &cmd, Vector3::zeros(), 120.0);
            let v = s.vel.x;
            assert!(
                (v - speed).abs() < 0.03 * speed,
                "thrust {thrust}: {v} m/s, table {speed}"
            );
        }
    }
}
