//! THE parameter table: the one declaration every other part of mochi is generated from.
//!
//! Each line: `id CONST "name" Kind default [min, max] "unit" "legacy key" "doc";`
//!
//! Rules (checked at compile time by [`crate::check_table`]):
//! - ids are `u16`, stable forever, strictly ascending in this list; never reuse a retired id;
//! - names are 1–15 characters of `a-z 0-9 _`, starting with a letter, unique;
//! - `min <= default <= max`, floats finite;
//! - the legacy key (the original MochiSwarm NVS key, `""` if none) is at most 15 characters;
//! - the unit is at most 7 ASCII characters.
//!
//! An optional `flags EXPR,` before the doc sets [`crate::param_flags`] bits: `SAFE_ONLY`
//! (settable only while disarmed, landed or e-stopped) or `REBOOT` (read at boot only).
//!
//! Id blocks: 1xx controller, 2xx mixer and actuators, 3xx estimation, 4xx goal set,
//! 5xx balloon set, 6xx random walk and charge, 7xx safety, 8xx link and rates,
//! 9xx detection.
//!
//! Adding a parameter: take the next free id in its block, add its line here, read it in
//! the brain through `ids::NAME`, then regenerate the docs and default profile with
//! `MOCHI_BLESS=1 cargo test -p mochi-params --test generated`. Never give an existing id
//! another meaning. Retiring one: delete its line and add its id to [`RETIRED`] (checked at
//! compile time, so it is never reused); stored sets that still hold it drop it when the
//! blimp migrates them.
//!
//! Defaults: where the original ground station's "common" profile (`Preferences.py`,
//! key `FF:FF:FF:FF:FF:FF`) pushed a value, that is the value the swarm flew with and it is
//! mochi's default; otherwise the original firmware's default is used. Each doc says which.

use crate::param_flags::{REBOOT, SAFE_ONLY};
use crate::{Key, Kind, ParamDef, Value};

/// Ids that were used once and must never be used again.
pub const RETIRED: &[u16] = &[];

macro_rules! ty_of {
    (Bool) => {
        bool
    };
    (I32) => {
        i32
    };
    (F32) => {
        f32
    };
}

macro_rules! declare_params {
    ($( $id:literal $konst:ident $name:literal $kind:ident $def:literal [$min:literal, $max:literal] $unit:literal $legacy:literal $(flags $flags:expr,)? $doc:literal; )*) => {
        /// Number of parameters in the table.
        pub const COUNT: usize = <[u16]>::len(&[$($id),*]);

        /// Every parameter, in ascending id order (also the index order of [`crate::Params`]).
        pub static TABLE: [ParamDef; COUNT] = TABLE_CONST;

        pub(crate) const TABLE_CONST: [ParamDef; COUNT] = [
            $( ParamDef {
                id: $id,
                name: $name,
                kind: Kind::$kind,
                default: Value::$kind($def),
                min: Value::$kind($min),
                max: Value::$kind($max),
                unit: $unit,
                legacy: $legacy,
                flags: 0 $(| $flags)?,
                doc: $doc,
            }, )*
        ];

        /// Typed keys of every parameter: `ids::KPZ` is the key of parameter `kpz`.
        ///
        /// `Params::f32(ids::KPZ)` reads it without a lookup; `ids::KPZ.id()` is its wire id.
        pub mod ids {
            use super::*;
            $(
                #[doc = $doc]
                pub const $konst: Key<ty_of!($kind)> = Key::new($id);
            )*
        }
    };
}

declare_params! {
    // ---- 1xx controller: enables -------------------------------------------------------
    101 Z_EN "z_en" Bool true [false, true] "" "zEn"
        "Height PID on (original zEn; firmware default false, GS common true).";
    102 YAW_EN "yaw_en" Bool true [false, true] "" "yawEn"
        "Yaw cascade on (original yawEn; firmware default false, GS common true).";
    103 ROLL_EN "roll_en" Bool false [false, true] "" "rollEn"
        "Roll stabilisation on (original rollEn; false in firmware and GS).";
    104 PITCH_EN "pitch_en" Bool false [false, true] "" "pitchEn"
        "Pitch stabilisation on (original pitchEn; false in firmware and GS).";
    105 ROTATE_EN "rotate_en" Bool false [false, true] "" "rotateEn"
        "Rotate the force request by pitch and roll (original rotateEn; false in firmware and GS).";
    // ---- 11x height --------------------------------------------------------------------
    110 KPZ "kpz" F32 0.9 [0.0, 10.0] "1/m" "kpz"
        "Height P gain: fz = kpz*(z_d - z) - kdz*vz + I (GS common 0.9; firmware 0.5, Differential 0.7).";
    111 KDZ "kdz" F32 1.2 [0.0, 10.0] "s/m" "kdz"
        "Height D gain on vertical speed (GS common 1.2; firmware 0.5).";
    112 KIZ "kiz" F32 0.0 [0.0, 10.0] "1/(m s)" "kiz"
        "Height I gain: I += (z_d - z)*dt*kiz (0 in firmware and GS).";
    113 Z_INT_LOW "z_int_low" F32 0.0 [-2.0, 2.0] "" "z_int_low"
        "Lower clamp of the height integrator (0 in firmware and GS).";
    114 Z_INT_HIGH "z_int_high" F32 0.15 [-2.0, 2.0] "" "z_int_high"
        "Upper clamp of the height integrator (GS common 0.15; firmware 0).";
    // ---- 12x yaw cascade ---------------------------------------------------------------
    120 KPYAW "kpyaw" F32 1.7 [-20.0, 20.0] "1/s" "kpyaw"
        "Yaw outer gain: e_r = kpyaw*r_d - r (GS common 1.7; firmware 0.1).";
    121 KPPYAW "kppyaw" F32 0.03 [-10.0, 10.0] "" "kppyaw"
        "Yaw torque gain on the rate demand r_d (GS common 0.03; firmware 0.1).";
    122 KDYAW "kdyaw" F32 0.045 [-10.0, 10.0] "" "kdyaw"
        "Yaw torque gain on the rate error e_r (GS common 0.045; firmware 0.1).";
    123 KDDYAW "kddyaw" F32 0.03 [-10.0, 10.0] "s" "kddyaw"
        "Yaw torque damping on the measured yaw rate (GS common 0.03; firmware 0.1). Flip its sign if yaw is inverted.";
    124 KIYAW "kiyaw" F32 0.0 [-10.0, 10.0] "1/s" "kiyaw"
        "Yaw angle I gain (0 in firmware and GS).";
    125 KIYAWRATE "kiyawrate" F32 0.0 [-10.0, 10.0] "1/s" "kiyawrate"
        "Yaw rate I gain (0 in firmware and GS).";
    126 YAWRATE_INT "yawrate_int" F32 0.0 [0.0, 1.0] "" "yawRateIntRange"
        "Clamp (+/-) of the yaw-rate integrator (original yawRateIntRange; 0 in firmware and GS).";
    127 YAW_ERR_MAX "yaw_err_max" F32 0.62831855 [0.0, 3.1415927] "rad" ""
        "Clamp (+/-) of the wrapped yaw error (original hard-coded pi/5).";
    128 YAW_INT_MAX "yaw_int_max" F32 0.7853982 [0.0, 3.1415927] "rad" ""
        "Clamp (+/-) of the yaw angle integrator (original hard-coded pi/4).";
    129 DIFF_YAW_BOOST "diff_yaw_boost" F32 0.04 [0.0, 1.0] "" ""
        "Differential mixer only: added to kpyaw and kdyaw as |fx| -> 0 (original hard-coded 0.04).";
    // ---- 13x pitch and roll ------------------------------------------------------------
    130 KPROLL "kproll" F32 0.0 [-10.0, 10.0] "1/rad" "kproll"
        "Roll P gain (0 in firmware and GS).";
    131 KDROLL "kdroll" F32 0.0 [-10.0, 10.0] "s/rad" "kdroll"
        "Roll D gain (0 in firmware and GS).";
    132 KPPITCH "kppitch" F32 0.0 [-10.0, 10.0] "1/rad" "kppitch"
        "Pitch P gain: fx -= kppitch*pitch + kdpitch*pitch_rate (0 in firmware and GS).";
    133 KDPITCH "kdpitch" F32 -0.3 [-10.0, 10.0] "s/rad" "kdpitch"
        "Pitch D gain (GS common -0.3; firmware 0).";
    134 ROLL_TX_FRAC "roll_tx_frac" F32 0.9 [0.0, 1.0] "" ""
        "Roll torque clamp as a fraction of fz*lx (original hard-coded 0.9).";
    // ---- 2xx mixer ---------------------------------------------------------------------
    200 MIXER "mixer" I32 1 [0, 1] "" ""
        flags SAFE_ONLY,
        "Actuation mixer: 0 = bicopter (two tilt servos), 1 = differential drive (one shared tilt servo, the paper's module and the original DiffController sketch).";
    201 LX "lx" F32 0.1 [0.01, 1.0] "m" "lx"
        "Arm length: half the distance between the two rotors (GS common 0.1; firmware 0.15).";
    202 SERVO_BETA "servo_beta" F32 180.0 [0.0, 360.0] "deg" "servoBeta"
        "Servo angle offset added to the tilt angle (GS common 180; firmware 90).";
    203 SERVO_RANGE "servo_range" F32 360.0 [90.0, 360.0] "deg" "servoRange"
        "Mechanical range of the tilt servo; the dead zone is 360 - servo_range (GS common 360; firmware 260).";
    204 BOT_ZLIM "bot_zlim" F32 -1.0 [-2.0, 2.0] "" "botZlim"
        "Bicopter: lower clamp of fz (GS common -1; firmware 0.001).";
    205 PITCH_OFFSET "pitch_offset" F32 0.0 [-360.0, 360.0] "deg" "pitchOffset"
        "Bicopter: offset added to the servo angles in pitch compensation (0 in firmware and GS; +180 fixes an inverted pitch).";
    206 PITCH_INVERT "pitch_invert" F32 -1.0 [-1.0, 1.0] "" "pitchInvert"
        "Bicopter: factor on pitch in servo pitch compensation (GS common -1; firmware 1).";
    207 SERVO_MOVE_MIN "servo_move_min" F32 0.0 [0.0, 30.0] "deg" "servo_move_min"
        "Servo hysteresis: hold the output until it changes by at least this (GS common 0; firmware 2).";
    208 REEL_SPEED "reel_speed" F32 0.0 [-1.0, 1.0] "" "reelSpeed"
        "Differential: reel servo speed, servo1 = 90 + aux*reel_speed*90 (firmware 0).";
    209 FX_MAX "fx_max" F32 1.0 [0.0, 2.0] "" ""
        "Bicopter: clamp (+/-) of the forward force request (original hard-coded 1).";
    210 FZ_MAX "fz_max" F32 2.0 [0.0, 4.0] "" ""
        "Bicopter: upper clamp of fz (original hard-coded 2).";
    211 TZ_MAX "tz_max" F32 0.1 [0.0, 1.0] "" ""
        "Clamp (+/-) of the yaw torque request, both mixers (original hard-coded 0.1).";
    212 DFX_MAX "dfx_max" F32 0.6 [0.0, 2.0] "" ""
        "Differential: clamp (+/-) of fx (original hard-coded 0.6).";
    213 DFZ_MAX "dfz_max" F32 1.0 [0.0, 4.0] "" ""
        "Differential: clamp (+/-) of fz (original hard-coded 1).";
    214 DMOTOR_MIN "dmotor_min" F32 0.025 [0.0, 0.5] "" ""
        "Differential: lower clamp of each motor command while flying (original hard-coded 0.025).";
    215 DTZ_RATIO "dtz_ratio" F32 0.1 [0.0, 10.0] "" ""
        "Differential: when |tz/fx| exceeds this, fx is set to dfx_turn and tz rescaled (original hard-coded 0.1).";
    216 DFX_TURN "dfx_turn" F32 0.2 [0.0, 2.0] "" ""
        "Differential: forward force used for turns on the spot (original hard-coded 0.2).";
    217 DTILT_GAMMA "dtilt_gamma" F32 0.0 [0.0, 0.99] "" ""
        "Differential: EMA coefficient on the shared tilt angle, 0 = none (the original's EMA was broken and only scaled the angle by 0.95).";
    // ---- 25x actuator outputs ----------------------------------------------------------
    250 SERVO_MIN_US "servo_min_us" I32 550 [400, 1500] "us" ""
        flags SAFE_ONLY,
        "Servo pulse at 0 degrees (original AServo 550).";
    251 SERVO_MAX_US "servo_max_us" I32 2450 [1500, 2600] "us" ""
        flags SAFE_ONLY,
        "Servo pulse at 180 degrees (original AServo 2450).";
    252 SERVO_PARK "servo_park" F32 90.0 [0.0, 180.0] "deg" ""
        "Servo angle when stopped (the original parks at pi/2, upright).";
    253 ESC_MIN_US "esc_min_us" I32 1100 [800, 1500] "us" ""
        flags SAFE_ONLY,
        "ESC pulse for motor command 0 (original BLMotor 1100).";
    254 ESC_MAX_US "esc_max_us" I32 2000 [1500, 2200] "us" ""
        flags SAFE_ONLY,
        "Highest ESC pulse ever sent (original BLMotor 2000).";
    255 THRUST_A "thrust_a" F32 0.042337045 [0.001, 1.0] "g/us" ""
        "Thrust model slope: thrust_g = thrust_a*pulse_us + thrust_b, so pulse = (F - b)/a (original 0.042337045).";
    256 THRUST_B "thrust_b" F32 -46.58244 [-500.0, 500.0] "g" ""
        "Thrust model offset (original -46.58244237).";
    257 THRUST_MAX_G "thrust_max_g" F32 35.0 [1.0, 500.0] "g" ""
        "Thrust of motor command 1: command v maps to v*thrust_max_g grams (original 35 g).";
    // ---- 3xx estimation ----------------------------------------------------------------
    300 YAWRATE_GAMMA "yawrate_gamma" F32 0.0 [0.0, 0.999] "" "yawrate_gamma"
        "EMA coefficient on the yaw rate, 0 = raw (firmware 0; the GS common set does not push it; Robot1.py used 0.5).";
    301 ROLLRATE_GAMMA "rollrate_gamma" F32 0.0 [0.0, 0.999] "" "rollrate_gamma"
        "EMA coefficient on the roll rate (firmware 0; Robot1.py used 0.85).";
    302 PITCHRATE_GAMMA "pitchrate_gamma" F32 0.0 [0.0, 0.999] "" "pitchrate_gamma"
        "EMA coefficient on the pitch rate (firmware 0; Robot1.py used 0.7).";
    303 VZ_GAMMA "vz_gamma" F32 0.9 [0.0, 0.999] "" ""
        "EMA on the vertical speed: vz = vz_gamma*vz + (1 - vz_gamma)*new (original hard-coded 0.9).";
    304 BATT_GAMMA "batt_gamma" F32 0.999 [0.0, 0.9999] "" ""
        "EMA coefficient on the battery voltage, per control step (original 0.999).";
    305 BATT_SCALE "batt_scale" F32 0.0016617791 [0.0, 1.0] "V/count" ""
        "Battery ADC scale: volts = raw * batt_scale (original 1.7/1023).";
    306 BARO_DISCARD "baro_discard" I32 5 [0, 50] "" ""
        flags REBOOT,
        "Barometer readings discarded at boot before ground calibration (original 5).";
    307 BARO_SAMPLES "baro_samples" I32 10 [1, 100] "" ""
        flags REBOOT,
        "Barometer readings averaged into the ground level at boot (original 10).";
    308 BARO_CALIB_MS "baro_calib_ms" I32 100 [10, 1000] "ms" ""
        flags REBOOT,
        "Spacing of the boot calibration readings (original 100 ms).";
    309 BARO_PERIOD_MS "baro_period_ms" I32 20 [5, 1000] "ms" ""
        "Minimum time between barometer reads in flight (original 20 ms, 50 Hz).";
    310 EST_BARO_TC "est_baro_tc" F32 0.5 [0.01, 10.0] "s" ""
        "Time constant of the complementary height filter: barometer below, integrated accelerometer above.";
    311 EST_ACC_EN "est_acc_en" Bool true [false, true] "" ""
        "Use the accelerometer in the height and vertical-speed estimate (false = barometer only, as the original).";
    312 IMU_STALL_MS "imu_stall_ms" I32 500 [20, 10000] "ms" ""
        "No IMU sample for this long = IMU fault, reported in telemetry (the original waited 5 s to retry).";
    313 RANGE_STALL_MS "range_stall_ms" I32 1000 [20, 10000] "ms" ""
        "No valid range reading for this long = range sensor absent, reported; the wall turn is then disabled.";
    // ---- 4xx goal set (original NiclaConfig goal keys) --------------------------------
    400 NUM_CHARGES "num_charges" I32 4 [1, 100] "" "num_charges"
        "Goal set: charges through the goal before switching target (GS common 4; firmware 10).";
    401 TIME_IN_MODE "time_in_mode" I32 120 [1, 3600] "s" "time_in_mode"
        "Goal set: time in goal mode before switching target (GS common 120; firmware 600).";
    402 CHARGE_TIME "charge_time" I32 15 [1, 120] "s" "charge_time"
        "Goal set: duration of a charge (15 in firmware and GS).";
    403 TARGET_COLOR "target_color" I32 128 [64, 129] "" "target_color"
        "Goal set: camera mode byte, 0x80 = yellow goal, 0x81 = orange goal (GS common 0x80; firmware 0x81).";
    404 DEFAULT_HEIGHT "default_height" F32 9.0 [0.0, 50.0] "m" "default_height"
        "Goal set: cruise height (GS common 9; firmware 8).";
    405 HEIGHT_RANGE "height_range" F32 3.0 [0.0, 50.0] "m" "height_range"
        "Goal set: allowed band around default_height; outside it the height target resets (3 in firmware and GS).";
    406 WALL_THRESH "wall_thresh" F32 250.0 [0.0, 1000.0] "cm" "wall_thresh"
        "Goal set: range reading below which the random walk turns away (250 in firmware and GS).";
    407 Y_THRESH "y_thresh" F32 0.55 [0.0, 1.0] "" "y_thresh"
        "Goal set: vertical image position the height servo aims for (GS common 0.55; firmware 0.65).";
    408 Y_STRENGTH "y_strength" F32 2.0 [-20.0, 20.0] "m" "y_strength"
        "Goal set: height step per unit of vertical image error (GS common 2.0; firmware 1).";
    409 X_STRENGTH "x_strength" F32 1.0 [-20.0, 20.0] "rad" "x_strength"
        "Goal set: yaw step per unit of horizontal image error (1 in firmware and GS).";
    410 FX_TOGOAL "fx_togoal" F32 0.3 [-1.0, 1.0] "" "fx_togoal"
        "Goal set: forward force while approaching (GS common 0.3; firmware -0.2).";
    411 FX_CHARGE "fx_charge" F32 0.6 [-1.0, 1.0] "" "fx_charge"
        "Goal set: forward force while charging (GS common 0.6; firmware -0.4).";
    412 FX_LEVY "fx_levy" F32 0.3 [-1.0, 1.0] "" "fx_levy"
        "Goal set: forward force in the random walk (GS common 0.3; firmware -0.1).";
    413 FZ_LEVY "fz_levy" F32 0.5 [0.0, 20.0] "m" "fz_levy"
        "Goal set: amplitude of the random height target during spirals (GS common 0.5; firmware 0.1).";
    414 N_MAX_X "n_max_x" I32 240 [1, 4096] "px" "n_max_x"
        "Goal set: image width (240 in firmware and GS).";
    415 N_MAX_Y "n_max_y" I32 160 [1, 4096] "px" "n_max_y"
        "Goal set: image height (160 in firmware and GS).";
    416 H_RATIO "h_ratio" F32 0.85 [0.0, 10.0] "" "h_ratio"
        "Goal set: close to the target when max(w, h) >= h_ratio*n_max_y (GS common 0.85; firmware 0.75).";
    417 RANGE_FWD "range_fwd" F32 0.16 [0.0, 1.0] "" ""
        "Goal set: push forward only while |x/n_max_x - 0.5| < range_fwd (0.16; the original key range_for_forward was too long for NVS, so 0.16 always applied).";
    // ---- 5xx balloon set (original b-prefixed keys) -----------------------------------
    500 BNUM_CHARGES "bnum_charges" I32 3 [1, 100] "" "bnum_charges"
        "Balloon set: captures before switching to the goal (GS common 3; firmware 4).";
    501 BTIME_IN_MODE "btime_in_mode" I32 120 [1, 3600] "s" "btime_in_mode"
        "Balloon set: time in balloon mode before switching target (GS common 120; firmware 60).";
    502 BCHARGE_TIME "bcharge_time" I32 6 [1, 120] "s" "bcharge_time"
        "Balloon set: duration of a capture charge (GS common 6; firmware 15).";
    503 BTARGET_COLOR "btarget_color" I32 64 [64, 129] "" "btarget_color"
        "Balloon set: camera mode byte, 0x40 = balloon (firmware and GS).";
    504 BDEFAULT_HEIGHT "bdefault_height" F32 2.0 [0.0, 50.0] "m" "bdefault_height"
        "Balloon set: cruise height (GS common 2; firmware 5).";
    505 BHEIGHT_RANGE "bheight_range" F32 3.0 [0.0, 50.0] "m" "bheight_range"
        "Balloon set: allowed band around bdefault_height (3, as the goal set).";
    506 BWALL_THRESH "bwall_thresh" F32 250.0 [0.0, 1000.0] "cm" "bwall_thresh"
        "Balloon set: range reading below which the random walk turns away (250).";
    507 BY_THRESH "by_thresh" F32 0.49 [0.0, 1.0] "" "by_thresh"
        "Balloon set: vertical image position the height servo aims for (GS common 0.49; firmware 0.65).";
    508 BY_STRENGTH "by_strength" F32 1.4 [-20.0, 20.0] "m" "by_strength"
        "Balloon set: height step per unit of vertical image error (GS common 1.4; firmware 1).";
    509 BX_STRENGTH "bx_strength" F32 1.3 [-20.0, 20.0] "rad" "bx_strength"
        "Balloon set: yaw step per unit of horizontal image error (GS common 1.3; firmware 1).";
    510 BFX_TOGOAL "bfx_togoal" F32 0.21 [-1.0, 1.0] "" "bfx_togoal"
        "Balloon set: forward force while approaching (GS common 0.21; firmware -0.2).";
    511 BFX_CHARGE "bfx_charge" F32 0.5 [-1.0, 1.0] "" "bfx_charge"
        "Balloon set: forward force while charging (GS common 0.5; firmware -0.4).";
    512 BFX_LEVY "bfx_levy" F32 0.4 [-1.0, 1.0] "" "bfx_levy"
        "Balloon set: forward force in the random walk (GS common 0.4; firmware -0.1).";
    513 BFZ_LEVY "bfz_levy" F32 1.5 [0.0, 20.0] "m" "bfz_levy"
        "Balloon set: amplitude of the random height target during spirals (GS common 1.5; firmware 0.1).";
    514 BN_MAX_X "bn_max_x" I32 240 [1, 4096] "px" "bn_max_x"
        "Balloon set: image width (240).";
    515 BN_MAX_Y "bn_max_y" I32 160 [1, 4096] "px" "bn_max_y"
        "Balloon set: image height (160).";
    516 BH_RATIO "bh_ratio" F32 0.4 [0.0, 10.0] "" "bh_ratio"
        "Balloon set: close when max(w, h) >= bh_ratio*bn_max_y; balloon sizes are confidence masses up to about 270 (GS common 0.4; firmware 0.75).";
    517 BRANGE_FWD "brange_fwd" F32 0.08 [0.0, 1.0] "" ""
        "Balloon set: push forward only while |x/n_max_x - 0.5| < brange_fwd; charge needs < 0.6*brange_fwd (GS common 0.08, never stored by the original: its key brange_for_forward was too long).";
    // ---- 6xx random walk and charge ----------------------------------------------------
    600 START_TARGET "start_target" I32 0 [0, 1] "" ""
        "Target after boot in alternating autonomy: 0 = balloon, 1 = goal (original state_flag 0x40 = balloon).";
    601 WALK_MIN_MS "walk_min_ms" I32 5000 [100, 120000] "ms" ""
        "Random walk: shortest straight leg (original 5000).";
    602 WALK_MAX_MS "walk_max_ms" I32 10000 [100, 120000] "ms" ""
        "Random walk: longest straight leg; legs are uniform in [walk_min_ms, walk_max_ms] (original 10000).";
    603 SPIRAL_BASE "spiral_base" F32 6.2831855 [0.0, 100.0] "rad" ""
        "Random walk: fixed part of a spiral's accumulated yaw (original 2 pi).";
    604 SPIRAL_RAND "spiral_rand" F32 12.566371 [0.0, 100.0] "rad" ""
        "Random walk: random part of a spiral's yaw, uniform in [0, spiral_rand] (original 4 pi).";
    605 SPIRAL_LEAD_MIN "spiral_lead_min" F32 0.2 [0.0, 3.1415927] "rad" ""
        "Random walk: smallest yaw lead per step in a spiral (original 0.2).";
    606 SPIRAL_LEAD_MAX "spiral_lead_max" F32 0.4 [0.0, 3.1415927] "rad" ""
        "Random walk: largest yaw lead per step in a spiral (original 0.4).";
    607 WALL_TURN "wall_turn" F32 1.5707964 [0.0, 3.1415927] "rad" ""
        "Random walk: yaw turn away from a wall (original pi/2).";
    608 WALL_TOL "wall_tol" F32 0.5 [0.01, 3.1415927] "rad" ""
        "Random walk: the wall turn is done when the yaw error is below this (original 0.5).";
    609 WALL_EXPLORE_MS "wall_explore_ms" I32 5000 [0, 120000] "ms" ""
        "Random walk: straight leg after a wall turn (original 5000).";
    610 CHARGE_RISE_M "charge_rise_m" F32 2.0 [0.0, 10.0] "m" ""
        "Goal charge: climb above the start height late in the charge to pass the hoop (original 2).";
    611 CHARGE_RISE_AT "charge_rise_at" F32 0.8 [0.0, 1.0] "" ""
        "Goal charge: fraction of charge_time after which it climbs (original 0.8).";
    612 CHARGE_CENTER "charge_center" F32 0.6 [0.0, 1.0] "" ""
        "Balloon: charge only when |x - 0.5| < charge_center*brange_fwd (original hard-coded 0.6).";
    // ---- 7xx safety ------------------------------------------------------------------
    700 LEASE_MS "lease_ms" I32 500 [50, 10000] "ms" ""
        "Manual lease: a Manual command keeps control this long (the original had no link-loss failsafe).";
    701 LAPSE_HOLD_MS "lapse_hold_ms" I32 3000 [0, 600000] "ms" ""
        "After the lease lapses: hold height with zero forward thrust this long, then apply lapse_action.";
    702 LAPSE_ACTION "lapse_action" I32 0 [0, 1] "" ""
        "After lapse_hold_ms: 0 = return to the autonomous state, 1 = descend and land.";
    703 CEILING_M "ceiling_m" F32 12.0 [0.5, 100.0] "m" ""
        "Height setpoint cap in every state (goal default_height 9 + height_range 3).";
    704 BATT_LOW_V "batt_low_v" F32 3.5 [0.0, 30.0] "V" ""
        "Battery low: descend and land (the original GUI's low mark was 3.5 V).";
    705 BATT_CRIT_V "batt_crit_v" F32 3.3 [0.0, 30.0] "V" ""
        "Battery critical: motors off when landed or below 0.5 m, otherwise land at once.";
    706 BATT_HOLD_MS "batt_hold_ms" I32 2000 [0, 60000] "ms" ""
        "The filtered battery must stay below a threshold this long before acting.";
    707 LAND_VZ "land_vz" F32 0.3 [0.05, 2.0] "m/s" ""
        "Descent rate when landing.";
    708 LAND_DONE_M "land_done_m" F32 0.2 [0.0, 5.0] "m" ""
        "Landed (motors off, disarm) below this height above boot ground.";
    709 ARM_MS "arm_ms" I32 3700 [0, 20000] "ms" ""
        flags REBOOT,
        "Arming at boot: minimum throttle for this long (original about 3.7 s).";
    710 ESC_CAL_HIGH_MS "esc_cal_high_ms" I32 8000 [500, 30000] "ms" ""
        flags REBOOT,
        "ESC calibration: full throttle for this long (original 8 s).";
    711 ESC_CAL_LOW_MS "esc_cal_low_ms" I32 8000 [500, 30000] "ms" ""
        flags REBOOT,
        "ESC calibration: then minimum throttle for this long (original 8 s).";
    712 ESC_CALIBRATE "esc_calibrate" Bool false [false, true] "" "calibrate"
        flags REBOOT,
        "Run the ESC calibration at the next boot instead of arming; cleared after it ran (original calibrate).";
    713 SVC_POWER "svc_power" F32 0.1 [0.0, 0.3] "" ""
        "Service actuator test: motor command during the test.";
    714 SVC_MS "svc_ms" I32 2000 [100, 10000] "ms" ""
        "Service actuator test: duration.";
    // ---- 8xx link and rates ----------------------------------------------------------
    800 TELEM_HZ "telem_hz" I32 10 [0, 50] "Hz" ""
        "Telemetry rate, 0 = off (the original sent at most 3 Hz for one blimp).";
    801 HB_HZ "hb_hz" I32 2 [1, 10] "Hz" ""
        "Heartbeat rate.";
    802 GRID_HZ "grid_hz" I32 1 [0, 10] "Hz" ""
        "Camera grid frame rate, 0 = off.";
    803 CAM_RESEND_MS "cam_resend_ms" I32 50 [10, 1000] "ms" ""
        "Camera mode byte re-sent this often until the camera's flag confirms the mode (original 50).";
    // ---- 9xx detection ---------------------------------------------------------------
    900 DET_LOST_MS "det_lost_ms" I32 1000 [50, 10000] "ms" ""
        "No camera frame for this long = no detection (camera silent or unplugged).";
}
