//! Indoor wind: turbulence correlated in space and time, bounded by a maximum speed.
//!
//! The field is a sum of `modes` random Fourier modes, `w(x, t) = Σ a_k(t) cos(k_k·x + φ_k)`,
//! with wave lengths between 3 m and 20 m (spatial correlation of a few metres, the size of
//! the draughts of a highbay's air handling) and amplitudes `a_k(t)` that are independent
//! Ornstein–Uhlenbeck processes with correlation time `tau` (temporal correlation). Vertical
//! components are a third of horizontal ones. The sum is scaled to the configured RMS speed
//! and saturated smoothly at `max_speed` (1 m/s in the paper's arena).

use crate::rng::{Rng, RngExt, normal};
use nalgebra::Vector3;

/// Wind configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct WindConfig {
    /// RMS horizontal speed, m/s.
    pub rms: f64,
    /// Hard bound on the speed, m/s.
    pub max_speed: f64,
    /// Correlation time of the gusts, s.
    pub tau: f64,
    /// Number of Fourier modes.
    pub modes: usize,
    /// A steady component added to the turbulence, m/s (test gusts, a door left open).
    pub steady: Vector3<f64>,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self {
            rms: 0.3,
            max_speed: 1.0,
            tau: 8.0,
            modes: 8,
            steady: Vector3::zeros(),
        }
    }
}

impl WindConfig {
    /// No wind at all.
    pub fn calm() -> Self {
        Self {
            rms: 0.0,
            ..Self::default()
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

    /// Advances the gust amplitudes by `dt` seconds (exact OU update).
    pub fn advance(&mut self, dt: f64) {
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
}
