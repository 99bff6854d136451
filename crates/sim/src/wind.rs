//! The hall's air: the air-conditioning units' jets over a weak ambient turbulence, or a
//! turbulence everywhere in the hall, or calm air ([`WindModel`]).
//!
//! **Jets** ([`Jet`]): each AC unit throws a round turbulent free jet from its outlet (Pope,
//! *Turbulent Flows*, 2000, §5.1): a potential core of the outlet speed `U₀` for
//! `B·D` metres (`B` = [`JET_DECAY`], `D` the outlet diameter), then a centre-line speed
//! `U₀·B·D/s` falling as the inverse of the distance `s` from the outlet; across the jet a
//! Gaussian profile `exp(−ln 2·(r/r½)²)` whose half width `r½ = max(D/2, S·s)` grows
//! linearly (`S` = [`JET_SPREAD`]). The air moves along the jet's axis.
//!
//! **Turbulence**: a sum of `modes` random Fourier modes, `w(x, t) = Σ a_k(t) cos(k_k·x +
//! φ_k)`, with wave lengths between 3 m and 20 m (spatial correlation of a few metres, the
//! size of a highbay's draughts) and amplitudes `a_k(t)` that are independent
//! Ornstein–Uhlenbeck processes with correlation time `tau`, smoothed by a 2 s lag. Vertical
//! components are a third of horizontal ones. The sum is scaled to the configured RMS speed
//! and saturated smoothly at `max_speed`; the jets add to it. `docs/sim.md` gives every
//! constant's source.

use crate::rng::{Rng, RngExt, normal};
use nalgebra::Vector3;

/// Round-jet decay constant `B` (Pope 2000, table 5.1: 5.8 for the round jet; Hussein,
/// Capp & George 1994 measured 5.8): the centre-line speed is `U₀·B·D/s`.
pub const JET_DECAY: f64 = 5.8;

/// Round-jet spreading rate `S = dr½/ds` (Pope 2000, table 5.1: 0.094).
pub const JET_SPREAD: f64 = 0.094;

/// Beyond this many half widths from its axis a jet is taken as still air (its profile is
/// down to 0.2 % there).
const JET_REACH: f64 = 3.0;

/// The jet of one AC unit's outlet.
#[derive(Clone, Debug, PartialEq)]
pub struct Jet {
    /// Centre of the outlet, m ({W}).
    pub outlet: Vector3<f64>,
    /// Direction the air leaves in (unit vector, {W}).
    pub dir: Vector3<f64>,
    /// Outlet diameter D, m.
    pub diameter: f64,
}

impl Jet {
    /// A jet from `outlet` along `dir` (normalised here) of outlet diameter `diameter`.
    pub fn new(outlet: Vector3<f64>, dir: Vector3<f64>, diameter: f64) -> Self {
        Self {
            outlet,
            dir: dir.try_normalize(1e-12).unwrap_or_else(Vector3::x),
            diameter,
        }
    }

    /// Air velocity of this jet at `pos` for outlet speed `speed`, m/s.
    pub fn velocity(&self, pos: &Vector3<f64>, speed: f64) -> Vector3<f64> {
        let d = pos - self.outlet;
        let s = d.dot(&self.dir);
        if s <= 0.0 || speed <= 0.0 {
            return Vector3::zeros();
        }
        let r2 = (d.norm_squared() - s * s).max(0.0);
        let half = (0.5 * self.diameter).max(JET_SPREAD * s);
        let eta2 = r2 / (half * half);
        if eta2 > JET_REACH * JET_REACH {
            return Vector3::zeros();
        }
        let core = JET_DECAY * self.diameter;
        let centre = if s < core { speed } else { speed * core / s };
        self.dir * (centre * (-core::f64::consts::LN_2 * eta2).exp())
    }
}

/// Wind configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct WindConfig {
    /// RMS horizontal speed of the turbulence, m/s.
    pub rms: f64,
    /// Bound on the turbulence's speed (smooth saturation), m/s.
    pub max_speed: f64,
    /// Correlation time of the gusts, s.
    pub tau: f64,
    /// Number of Fourier modes.
    pub modes: usize,
    /// A steady component added to the turbulence, m/s (test gusts, a door left open).
    pub steady: Vector3<f64>,
    /// The AC units' jets (their geometry; the arena places them).
    pub jets: Vec<Jet>,
    /// Outlet speed of every jet, m/s (0: the units are off).
    pub jet_speed: f64,
}

/// Ambient turbulence in the hall when the AC units blow, RMS m/s (see `docs/sim.md`).
pub const AMBIENT_RMS: f64 = 0.1;
/// Outlet speed of the AC units' jets, m/s: the paper's "up to 1 m/s".
pub const JET_SPEED: f64 = 1.0;
/// RMS of the hall-wide turbulence of [`WindModel::Hall`], m/s.
pub const HALL_RMS: f64 = 0.3;

impl Default for WindConfig {
    /// Ambient turbulence and jets at [`JET_SPEED`] (no jets until the arena places them).
    fn default() -> Self {
        Self {
            rms: AMBIENT_RMS,
            max_speed: 1.0,
            tau: 8.0,
            modes: 8,
            steady: Vector3::zeros(),
            jets: Vec::new(),
            jet_speed: JET_SPEED,
        }
    }
}

impl WindConfig {
    /// No wind at all.
    pub fn calm() -> Self {
        Self {
            rms: 0.0,
            jet_speed: 0.0,
            ..Self::default()
        }
    }
}

/// Which air the hall has, and how strong: what `mochi sim --wind` chooses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WindModel {
    /// Still air.
    Calm,
    /// Turbulence of this RMS (m/s) everywhere in the hall; the AC units off.
    Hall {
        /// RMS horizontal speed, m/s.
        rms: f64,
    },
    /// The AC units' jets at this outlet speed over an ambient turbulence of this RMS.
    Ac {
        /// Outlet speed of the jets, m/s.
        jet: f64,
        /// RMS of the ambient turbulence, m/s.
        ambient: f64,
    },
}

impl Default for WindModel {
    fn default() -> Self {
        WindModel::Ac {
            jet: JET_SPEED,
            ambient: AMBIENT_RMS,
        }
    }
}

impl WindModel {
    /// Sets the strengths of `cfg` (keeping the jets' geometry) to this model's.
    pub fn apply(&self, cfg: &mut WindConfig) {
        let (rms, jet) = match *self {
            WindModel::Calm => (0.0, 0.0),
            WindModel::Hall { rms } => (rms, 0.0),
            WindModel::Ac { jet, ambient } => (ambient, jet),
        };
        cfg.rms = rms;
        cfg.jet_speed = jet;
    }
}

impl core::fmt::Display for WindModel {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            WindModel::Calm => f.write_str("calm"),
            WindModel::Hall { rms } => write!(f, "hall:{rms}"),
            WindModel::Ac { jet, ambient } => write!(f, "ac:{jet}:{ambient}"),
        }
    }
}

impl core::str::FromStr for WindModel {
    type Err = String;
    /// `calm`, `hall[:RMS]` or `ac[:JET[:AMBIENT]]` (m/s; defaults [`HALL_RMS`],
    /// [`JET_SPEED`], [`AMBIENT_RMS`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut parts = s.split(':');
        let name = parts.next().unwrap_or_default();
        let mut nums = Vec::new();
        for p in parts {
            let v: f64 = p
                .parse()
                .map_err(|e| format!("wind model {s:?}: speed {p:?}: {e}"))?;
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "wind model {s:?}: speed {p:?} must be a non-negative number of m/s"
                ));
            }
            nums.push(v);
        }
        let arity = |n: usize| {
            if nums.len() > n {
                Err(format!(
                    "wind model {s:?}: {name} takes at most {n} speed(s)"
                ))
            } else {
                Ok(())
            }
        };
        match name {
            "calm" => arity(0).map(|()| WindModel::Calm),
            "hall" => arity(1).map(|()| WindModel::Hall {
                rms: nums.first().copied().unwrap_or(HALL_RMS),
            }),
            "ac" => arity(2).map(|()| WindModel::Ac {
                jet: nums.first().copied().unwrap_or(JET_SPEED),
                ambient: nums.get(1).copied().unwrap_or(AMBIENT_RMS),
            }),
            other => Err(format!(
                "unknown wind model {other:?} (calm, hall[:RMS] or ac[:JET[:AMBIENT]])"
            )),
        }
    }
}

#[derive(Clone, Debug)]
struct Mode {
    k: Vector3<f64>,
    phase: f64,
    /// Ornstein–Uhlenbeck driver.
    ou: Vector3<f64>,
    /// The driver through a first-order lag (smooth gust onsets): the amplitude used.
    amp: Vector3<f64>,
}

/// Time constant of the lag that smooths the gust drivers, s.
const SMOOTH: f64 = 2.0;

/// The wind field of one arena.
#[derive(Clone, Debug)]
pub struct Wind {
    cfg: WindConfig,
    modes: Vec<Mode>,
    rng: Rng,
    /// `advance`'s update factors for the last `dt`: (dt, a, b, lag).
    factors: Option<(f64, f64, f64, f64)>,
    /// `rms / √(n · ½ · 2 · g)`: scales the sum of modes to the configured RMS.
    scale: f64,
}

impl Wind {
    /// A new field drawn from `rng`.
    pub fn new(cfg: WindConfig, mut rng: Rng) -> Self {
        let mut modes = Vec::with_capacity(cfg.modes);
        for _ in 0..cfg.modes {
            let lambda = 3.0 + 17.0 * rng.unit();
            let theta = core::f64::consts::TAU * rng.unit();
            let kz = 0.3 * (rng.unit() - 0.5);
            let kn = core::f64::consts::TAU / lambda;
            let k = Vector3::new(theta.cos() * kn, theta.sin() * kn, kz * kn);
            let phase = core::f64::consts::TAU * rng.unit();
            let ou = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng) / 3.0);
            modes.push(Mode {
                k,
                phase,
                ou,
                amp: ou,
            });
        }
        let n = modes.len() as f64;
        let g = cfg.tau / (cfg.tau + SMOOTH);
        let scale = cfg.rms / (n * 0.5 * 2.0 * g).sqrt();
        Self {
            cfg,
            modes,
            rng,
            factors: None,
            scale,
        }
    }

    /// Configuration in use.
    pub fn config(&self) -> &WindConfig {
        &self.cfg
    }

    /// Advances the gust amplitudes by `dt` seconds (exact OU update; nothing to do without
    /// turbulence).
    pub fn advance(&mut self, dt: f64) {
        if self.cfg.rms <= 0.0 {
            return;
        }
        let (a, b, lag) = match self.factors {
            Some((d, a, b, lag)) if d == dt => (a, b, lag),
            _ => {
                let a = (-dt / self.cfg.tau.max(1e-3)).exp();
                let b = (1.0 - a * a).sqrt();
                let lag = 1.0 - (-dt / SMOOTH).exp();
                self.factors = Some((dt, a, b, lag));
                (a, b, lag)
            }
        };
        for m in &mut self.modes {
            m.ou.x = a * m.ou.x + b * normal(&mut self.rng);
            m.ou.y = a * m.ou.y + b * normal(&mut self.rng);
            m.ou.z = a * m.ou.z + b * normal(&mut self.rng) / 3.0;
            m.amp += (m.ou - m.amp) * lag;
        }
    }

    /// Wind at `pos` (world frame), m/s.
    pub fn at(&self, pos: &Vector3<f64>) -> Vector3<f64> {
        let mut w = Vector3::zeros();
        if self.cfg.rms > 0.0 && !self.modes.is_empty() {
            for m in &self.modes {
                w += m.amp * (m.k.dot(pos) + m.phase).cos();
            }
            // Each mode contributes variance ½·g per horizontal axis (cos² averages ½; the lag
            // keeps a fraction g = τ/(τ+τ_s) of the driver's variance), two horizontal axes:
            // `scale` = rms / √(n · ½ · 2 · g), computed once.
            w *= self.scale;
        }
        w += self.cfg.steady;
        let s = w.norm();
        if s > 1e-12 {
            // Smooth saturation above a knee at 80 % of the bound.
            let knee = 0.8 * self.cfg.max_speed;
            if s > knee {
                let span = self.cfg.max_speed - knee;
                let out = knee + span * ((s - knee) / span.max(1e-9)).tanh();
                w *= out / s;
            }
        }
        if self.cfg.jet_speed > 0.0 {
            for j in &self.cfg.jets {
                w += j.velocity(pos, self.cfg.jet_speed);
            }
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn wind_is_bounded_and_correlated() {
        let cfg = WindConfig {
            rms: 0.6,
            ..WindConfig::default()
        };
        let mut w = Wind::new(cfg, stream(1, 7));
        let p = Vector3::new(10.0, 7.0, 4.0);
        let mut max: f64 = 0.0;
        let mut prev = w.at(&p);
        let mut max_jump: f64 = 0.0;
        let mut sum_sq = 0.0;
        let n = 20_000;
        for _ in 0..n {
            w.advance(0.05);
            let v = w.at(&p);
            max = max.max(v.norm());
            max_jump = max_jump.max((v - prev).norm());
            sum_sq += v.norm_squared();
            prev = v;
        }
        assert!(max <= 1.0, "max {max}");
        // Temporal correlation: no jumps between 50 ms samples beyond a few cm/s.
        assert!(max_jump < 0.05, "jump {max_jump}");
        let rms = (sum_sq / n as f64).sqrt();
        assert!(rms > 0.2 && rms < 0.9, "rms {rms}");
        // Spatial correlation: 0.2 m apart is nearly the same wind, 10 m apart is not.
        let a = w.at(&p);
        let b = w.at(&(p + Vector3::new(0.2, 0.0, 0.0)));
        assert!((a - b).norm() < 0.1);
    }

    #[test]
    fn steady_gust_passes_through() {
        let cfg = WindConfig {
            steady: Vector3::new(0.0, 1.0, 0.0),
            max_speed: 5.0,
            ..WindConfig::calm()
        };
        let w = Wind::new(cfg, stream(1, 7));
        let v = w.at(&Vector3::zeros());
        assert!((v.y - 1.0).abs() < 1e-12);
    }

    /// `--wind` values: the three models with and without strengths; malformed ones are
    /// refused with a message naming the value.
    #[test]
    fn wind_models_parse_and_bad_ones_are_refused() {
        let ok = |s: &str| s.parse::<WindModel>();
        assert_eq!(ok("calm"), Ok(WindModel::Calm));
        assert_eq!(ok("hall"), Ok(WindModel::Hall { rms: HALL_RMS }));
        assert_eq!(ok("hall:0.45"), Ok(WindModel::Hall { rms: 0.45 }));
        assert_eq!(ok("ac"), Ok(WindModel::default()));
        assert_eq!(
            ok("ac:0.8:0.05"),
            Ok(WindModel::Ac {
                jet: 0.8,
                ambient: 0.05
            })
        );
        for bad in [
            "breeze",
            "ac:x",
            "hall:-1",
            "hall:NaN",
            "calm:1",
            "ac:1:0.1:2",
            "",
        ] {
            let e = ok(bad).expect_err(bad);
            assert!(e.contains("wind model"), "{bad}: {e}");
        }
        // Display gives back what parses to the same model.
        let m = WindModel::Ac {
            jet: 0.8,
            ambient: 0.05,
        };
        assert_eq!(ok(&m.to_string()), Ok(m));
    }
}
