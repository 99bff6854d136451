//! Construction-time configuration of a blimp, and the mapping from the parameter table
//! (mochi-params) to the tuning structs of every module. Everything here is rebuilt whenever
//! an active parameter changes.

use crate::autonomy::{AutoParams, TargetParams};
use crate::control::{AttitudeGains, ControlGains, HeightGains, Physical, YawGains};
use crate::estimate::{EstimatorConfig, G};
use crate::mix::{Geometry, MixLimits, ServoMap, ThrustModel};
use crate::supervisor::{LapseAction, SafetyParams};
use mochi_params::{Params, ids};
use mochi_proto::auth::Key;
use mochi_proto::ibus::CameraMode;
use mochi_proto::ids::{Mac, RadioId, SwarmId};

/// Which mixer drives the actuators.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MixerKind {
    /// Two rotors, each on its own tilt servo (servo 0 = rotor 1, servo 1 = rotor 2, mirrored).
    Bicopter,
    /// The paper's differential-drive module: one shared tilt servo (servo 1); servo 0 is the
    /// reel servo (`90 + aux · reel_speed · 90`).
    Differential,
}

/// Physical model of the airframe (not in the parameter table: it belongs to the hardware
/// description, given at construction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Airframe {
    /// Total mass, kg.
    pub mass: f32,
    /// Buoyant force, N (`mass · g` = neutrally buoyant).
    pub buoyancy: f32,
    /// Inertia diagonal, kg·m².
    pub inertia: [f32; 3],
    /// Centre of mass to centre of buoyancy, m (upwards).
    pub l_buoy: f32,
    /// Rotor arm below the centre of mass, `l_b`, m.
    pub arm_below: f32,
}

impl Default for Airframe {
    fn default() -> Self {
        Self {
            mass: 0.2,
            buoyancy: 0.2 * G,
            inertia: [0.02, 0.02, 0.02],
            l_buoy: 0.1,
            arm_below: 0.05,
        }
    }
}

/// Everything a blimp is given at construction.
#[derive(Clone, Debug)]
pub struct BlimpConfig {
    /// Hardware identity.
    pub mac: Mac,
    /// Radio id (1–254) from the roster; replaced by a provisioned one from flash.
    pub radio_id: RadioId,
    /// Swarm id; replaced by a provisioned one from flash.
    pub swarm: SwarmId,
    /// Swarm key; `None` = not provisioned (every radio frame is refused and counted).
    pub key: Option<Key>,
    /// PRNG seed for the random walk.
    pub seed: u64,
    /// Mixer; `None` = the `mixer` parameter decides.
    pub mixer: Option<MixerKind>,
    /// Airframe model.
    pub airframe: Airframe,
    /// The protocol minor version this brain speaks ([`mochi_proto::PROTO_MINOR`]). For the
    /// twin's mixed-version swarms only: `0` makes the brain behave as a 1.0 blimp, which
    /// seals its frames as 1.0, skips `StationHello` as an unknown kind and sends its
    /// reports to the MAC of the last authentic station frame it accepted.
    pub proto_minor: u8,
}

impl BlimpConfig {
    /// A configuration with the given identity, no key, seed 0 and defaults otherwise.
    pub fn new(mac: Mac, radio_id: RadioId, swarm: SwarmId) -> Self {
        Self {
            mac,
            radio_id,
            swarm,
            key: None,
            seed: 0,
            mixer: None,
            airframe: Airframe::default(),
            proto_minor: mochi_proto::PROTO_MINOR,
        }
    }
}

/// Output-stage tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputConfig {
    /// Mixer.
    pub mixer: MixerKind,
    /// Geometry.
    pub geometry: Geometry,
    /// Request clamps (SI).
    pub limits: MixLimits,
    /// ESC model.
    pub thrust: ThrustModel,
    /// Servo mapping.
    pub servo: ServoMap,
    /// Parked servo angle, degrees.
    pub park_deg: f32,
    /// Servo hysteresis, degrees.
    pub move_min_deg: f32,
    /// Differential: lowest motor command while flying.
    pub motor_min: f32,
    /// Differential: reel speed.
    pub reel_speed: f32,
    /// Differential: EMA on the tilt.
    pub tilt_gamma: f32,
    /// Differential: low-speed yaw gain boost (`diff_yaw_boost`).
    pub yaw_boost: f32,
    /// Bicopter: pitch compensation factor (applied when pitch control is on).
    pub pitch_invert: f32,
    /// Bicopter: servo offset, degrees.
    pub pitch_offset_deg: f32,
}

/// Rates and link tuning.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateConfig {
    /// Telemetry, Hz (0 = off).
    pub telem_hz: u8,
    /// Heartbeat, Hz.
    pub hb_hz: u8,
    /// Camera grid, Hz (0 = off).
    pub grid_hz: u8,
    /// Camera mode byte re-send, ms.
    pub cam_resend_ms: u32,
    /// Camera silent → no detection, ms.
    pub det_lost_ms: u32,
}

/// All tuning derived from one parameter set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tuning {
    /// Estimator.
    pub estimator: EstimatorConfig,
    /// Controller.
    pub control: ControlGains,
    /// Height loop on.
    pub z_en: bool,
    /// Yaw loop on.
    pub yaw_en: bool,
    /// Output stage.
    pub output: OutputConfig,
    /// Autonomy.
    pub auto: AutoParams,
    /// Supervisor.
    pub safety: SafetyParams,
    /// Critical battery, V.
    pub batt_crit_v: f32,
    /// Rates.
    pub rates: RateConfig,
    /// Camera byte of the goal.
    pub goal_mode: CameraMode,
    /// Start target: 0 balloon, 1 goal.
    pub start_goal: bool,
}

fn ms(v: i32) -> u32 {
    u32::try_from(v).unwrap_or(0)
}

fn target(p: &Params, goal: bool) -> TargetParams {
    if goal {
        TargetParams {
            default_height: p.f32(ids::DEFAULT_HEIGHT),
            height_range: p.f32(ids::HEIGHT_RANGE),
            y_thresh: p.f32(ids::Y_THRESH),
            y_strength: p.f32(ids::Y_STRENGTH),
            x_strength: p.f32(ids::X_STRENGTH),
            fx_togoal: p.f32(ids::FX_TOGOAL),
            fx_charge: p.f32(ids::FX_CHARGE),
            fx_levy: p.f32(ids::FX_LEVY),
            fz_levy: p.f32(ids::FZ_LEVY),
            n_max_x: p.i32(ids::N_MAX_X) as f32,
            n_max_y: p.i32(ids::N_MAX_Y) as f32,
            h_ratio: p.f32(ids::H_RATIO),
            range_for_forward: p.f32(ids::RANGE_FWD),
            charge_ms: ms(p.i32(ids::CHARGE_TIME)).saturating_mul(1000),
            time_in_mode_ms: ms(p.i32(ids::TIME_IN_MODE)).saturating_mul(1000),
            num_charges: u16::try_from(p.i32(ids::NUM_CHARGES)).unwrap_or(1),
            wall_thresh_cm: p.f32(ids::WALL_THRESH),
        }
    } else {
        TargetParams {
            default_height: p.f32(ids::BDEFAULT_HEIGHT),
            height_range: p.f32(ids::BHEIGHT_RANGE),
            y_thresh: p.f32(ids::BY_THRESH),
            y_strength: p.f32(ids::BY_STRENGTH),
            x_strength: p.f32(ids::BX_STRENGTH),
            fx_togoal: p.f32(ids::BFX_TOGOAL),
            fx_charge: p.f32(ids::BFX_CHARGE),
            fx_levy: p.f32(ids::BFX_LEVY),
            fz_levy: p.f32(ids::BFZ_LEVY),
            n_max_x: p.i32(ids::BN_MAX_X) as f32,
            n_max_y: p.i32(ids::BN_MAX_Y) as f32,
            h_ratio: p.f32(ids::BH_RATIO),
            range_for_forward: p.f32(ids::BRANGE_FWD),
            charge_ms: ms(p.i32(ids::BCHARGE_TIME)).saturating_mul(1000),
            time_in_mode_ms: ms(p.i32(ids::BTIME_IN_MODE)).saturating_mul(1000),
            num_charges: u16::try_from(p.i32(ids::BNUM_CHARGES)).unwrap_or(1),
            wall_thresh_cm: p.f32(ids::BWALL_THRESH),
        }
    }
}

impl Tuning {
    /// Builds every tuning struct from a parameter set and the construction config.
    pub fn from_params(p: &Params, cfg: &BlimpConfig) -> Self {
        let thrust = ThrustModel {
            a: p.f32(ids::THRUST_A),
            b: p.f32(ids::THRUST_B),
            grams_max: p.f32(ids::THRUST_MAX_G),
            us_min: u16::try_from(p.i32(ids::ESC_MIN_US)).unwrap_or(1100),
            us_max: u16::try_from(p.i32(ids::ESC_MAX_US)).unwrap_or(2000),
        };
        let f_max = thrust.grams_max * 1e-3 * G;
        let d = p.f32(ids::LX);
        let mixer = cfg.mixer.unwrap_or(if p.i32(ids::MIXER) == 0 {
            MixerKind::Bicopter
        } else {
            MixerKind::Differential
        });
        let limits = match mixer {
            MixerKind::Bicopter => MixLimits {
                fx_max: p.f32(ids::FX_MAX) * f_max,
                fz_min: p.f32(ids::BOT_ZLIM) * f_max,
                fz_max: p.f32(ids::FZ_MAX) * f_max,
                tx_max: (d - 0.01).max(0.0) * f_max,
                tz_max: p.f32(ids::TZ_MAX) * f_max,
            },
            MixerKind::Differential => MixLimits {
                fx_max: p.f32(ids::DFX_MAX) * f_max,
                fz_min: -p.f32(ids::DFZ_MAX) * f_max,
                fz_max: p.f32(ids::DFZ_MAX) * f_max,
                tx_max: 0.0,
                tz_max: p.f32(ids::TZ_MAX) * f_max,
            },
        };
        let a = &cfg.airframe;
        let control = ControlGains {
            height: HeightGains {
                kp: p.f32(ids::KPZ),
                kd: p.f32(ids::KDZ),
                ki: p.f32(ids::KIZ),
                i_lo: p.f32(ids::Z_INT_LOW),
                i_hi: p.f32(ids::Z_INT_HIGH),
            },
            yaw: YawGains {
                kp: p.f32(ids::KPYAW),
                kpp: p.f32(ids::KPPYAW),
                kd: p.f32(ids::KDYAW),
                kdd: p.f32(ids::KDDYAW),
                ki: p.f32(ids::KIYAW),
                ki_rate: p.f32(ids::KIYAWRATE),
                e_max: p.f32(ids::YAW_ERR_MAX),
                i_max: p.f32(ids::YAW_INT_MAX),
                rate_i_max: p.f32(ids::YAWRATE_INT),
            },
            attitude: AttitudeGains {
                kp_roll: p.f32(ids::KPROLL),
                kd_roll: p.f32(ids::KDROLL),
                kp_pitch: p.f32(ids::KPPITCH),
                kd_pitch: p.f32(ids::KDPITCH),
            },
            physical: Physical {
                mass: a.mass,
                buoyancy: a.buoyancy,
                inertia: a.inertia,
                l_buoy: a.l_buoy,
                f_max,
            },
            roll_enabled: p.bool(ids::ROLL_EN),
            pitch_enabled: p.bool(ids::PITCH_EN),
            rotate_enabled: p.bool(ids::ROTATE_EN),
            roll_tx_frac: p.f32(ids::ROLL_TX_FRAC),
            arm_d: d,
        };
        let batt_gamma = p.f32(ids::BATT_GAMMA).clamp(0.0, 0.9999);
        let estimator = EstimatorConfig {
            baro_discard: u8::try_from(p.i32(ids::BARO_DISCARD)).unwrap_or(5),
            baro_average: u8::try_from(p.i32(ids::BARO_SAMPLES)).unwrap_or(10),
            calib_spacing_ms: ms(p.i32(ids::BARO_CALIB_MS)),
            use_accel: p.bool(ids::EST_ACC_EN),
            height_omega: 1.0 / p.f32(ids::EST_BARO_TC).max(0.01),
            imu_timeout_ms: ms(p.i32(ids::IMU_STALL_MS)),
            baro_timeout_ms: ms(p.i32(ids::IMU_STALL_MS)).max(ms(p.i32(ids::BARO_PERIOD_MS)) * 10),
            range_timeout_ms: ms(p.i32(ids::RANGE_STALL_MS)),
            range_invalid_cm: 999.0,
            // The original's per-step EMA at its 4 ms step, as a time constant.
            battery_tau_s: 0.004 / (1.0 - batt_gamma).max(1e-4),
            rate_gamma: [
                p.f32(ids::ROLLRATE_GAMMA),
                p.f32(ids::PITCHRATE_GAMMA),
                p.f32(ids::YAWRATE_GAMMA),
            ],
        };
        let auto = AutoParams {
            balloon: target(p, false),
            goal: target(p, true),
            wall_turn: p.f32(ids::WALL_TURN),
            wall_tol: p.f32(ids::WALL_TOL),
            explore_ms: ms(p.i32(ids::WALL_EXPLORE_MS)),
            straight_min_ms: ms(p.i32(ids::WALK_MIN_MS)),
            straight_max_ms: ms(p.i32(ids::WALK_MAX_MS)),
            spiral_base: p.f32(ids::SPIRAL_BASE),
            spiral_rand: p.f32(ids::SPIRAL_RAND),
            spiral_lead_min: p.f32(ids::SPIRAL_LEAD_MIN),
            spiral_lead_max: p.f32(ids::SPIRAL_LEAD_MAX),
            balloon_center_frac: p.f32(ids::CHARGE_CENTER),
            rise_frac: p.f32(ids::CHARGE_RISE_AT),
            rise_m: p.f32(ids::CHARGE_RISE_M),
            start_goal: p.i32(ids::START_TARGET) == 1,
        };
        let safety = SafetyParams {
            lease_ms: ms(p.i32(ids::LEASE_MS)),
            lapse_hold_ms: ms(p.i32(ids::LAPSE_HOLD_MS)),
            lapse_action: if p.i32(ids::LAPSE_ACTION) == 1 {
                LapseAction::Land
            } else {
                LapseAction::ReturnToAuto
            },
            ceiling_m: p.f32(ids::CEILING_M),
            land_rate: p.f32(ids::LAND_VZ),
            landed_height: p.f32(ids::LAND_DONE_M),
            landed_ms: 1000,
            land_timeout_ms: 120_000,
            low_batt_v: p.f32(ids::BATT_LOW_V),
            crit_batt_v: p.f32(ids::BATT_CRIT_V),
            crit_low_height: 0.5,
            low_batt_ms: ms(p.i32(ids::BATT_HOLD_MS)),
            arm_ms: ms(p.i32(ids::ARM_MS)),
            esc_high_ms: ms(p.i32(ids::ESC_CAL_HIGH_MS)),
            esc_low_ms: ms(p.i32(ids::ESC_CAL_LOW_MS)),
            service_max_level: p.f32(ids::SVC_POWER),
            service_max_ms: ms(p.i32(ids::SVC_MS)),
        };
        let clamp_u8 = |v: i32| u8::try_from(v.clamp(0, 255)).unwrap_or(0);
        Self {
            estimator,
            control,
            z_en: p.bool(ids::Z_EN),
            yaw_en: p.bool(ids::YAW_EN),
            output: OutputConfig {
                mixer,
                geometry: Geometry {
                    d,
                    lb: a.arm_below,
                    f_max,
                },
                limits,
                thrust,
                servo: ServoMap {
                    beta_deg: p.f32(ids::SERVO_BETA),
                    range_deg: p.f32(ids::SERVO_RANGE),
                },
                park_deg: p.f32(ids::SERVO_PARK),
                move_min_deg: p.f32(ids::SERVO_MOVE_MIN),
                motor_min: p.f32(ids::DMOTOR_MIN),
                reel_speed: p.f32(ids::REEL_SPEED),
                tilt_gamma: p.f32(ids::DTILT_GAMMA),
                yaw_boost: p.f32(ids::DIFF_YAW_BOOST),
                pitch_invert: p.f32(ids::PITCH_INVERT),
                pitch_offset_deg: p.f32(ids::PITCH_OFFSET),
            },
            auto,
            safety,
            batt_crit_v: p.f32(ids::BATT_CRIT_V),
            rates: RateConfig {
                telem_hz: clamp_u8(p.i32(ids::TELEM_HZ)),
                hb_hz: clamp_u8(p.i32(ids::HB_HZ)),
                grid_hz: clamp_u8(p.i32(ids::GRID_HZ)),
                cam_resend_ms: ms(p.i32(ids::CAM_RESEND_MS)),
                det_lost_ms: ms(p.i32(ids::DET_LOST_MS)),
            },
            goal_mode: if p.i32(ids::TARGET_COLOR) == 0x81 {
                CameraMode::GoalOrange
            } else {
                CameraMode::GoalYellow
            },
            start_goal: p.i32(ids::START_TARGET) == 1,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn defaults_map_to_the_original_numbers() {
        let cfg = BlimpConfig::new(Mac([1; 6]), 3, 7);
        let t = Tuning::from_params(&Params::defaults(), &cfg);
        assert_eq!(t.control.height.kp, 0.9);
        assert_eq!(t.safety.lease_ms, 500);
        assert_eq!(t.output.thrust.us_from_unit(0.0), 1100);
        assert_eq!(t.output.thrust.us_from_unit(1.0), 1927);
        assert_eq!(t.auto.balloon.charge_ms, 6000);
        assert_eq!(t.auto.goal.time_in_mode_ms, 120_000);
        assert_eq!(t.rates.cam_resend_ms, 50);
        assert_eq!(t.estimator.baro_discard, 5);
        assert_eq!(t.estimator.baro_average, 10);
        assert!((t.estimator.battery_tau_s - 4.0).abs() < 0.01);
        assert_eq!(t.output.mixer, MixerKind::Differential);
        // A changed parameter shows up.
        let mut p = Params::defaults();
        p.set_f32(ids::KPZ, 2.0).unwrap();
        p.set_i32(ids::MIXER, 0).unwrap();
        let t = Tuning::from_params(&p, &cfg);
        assert_eq!(t.control.height.kp, 2.0);
        assert_eq!(t.output.mixer, MixerKind::Bicopter);
        // The construction config wins over the parameter.
        let cfg = BlimpConfig {
            mixer: Some(MixerKind::Differential),
            ..cfg
        };
        assert_eq!(
            Tuning::from_params(&p, &cfg).output.mixer,
            MixerKind::Differential
        );
    }
}
