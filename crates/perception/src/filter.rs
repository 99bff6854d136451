//! Per-cell log-odds Bayes filter (an occupancy-grid filter over the detector's cells).
//!
//! Each cell holds ℓ = log(P/(1−P)) that the object covers it. Every frame:
//! ℓ ← clamp(decay·ℓ + (hit ? ℓ_hit : ℓ_miss), −clamp, +clamp), with
//! ℓ_hit = ln(p_det / p_false_alarm) and ℓ_miss = ln((1 − p_det)/(1 − p_false_alarm)).
//! A cell is on when P > p_on. With the defaults a cell at the floor needs two hits in a row
//! to turn on (single-frame noise never does) and one that is on turns off after two misses.

/// Parameters of [`LogOddsFilter`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogOddsParams {
    /// P(cell measured as hit | object there).
    pub p_det: f32,
    /// P(cell measured as hit | no object): the measurement's false-alarm rate.
    pub p_false_alarm: f32,
    /// Multiplier applied to ℓ before each update (1 = no forgetting, 0 = no memory); pulls
    /// stale beliefs back toward 0 (P = 0.5).
    pub decay: f32,
    /// |ℓ| is clamped to this, so a cell can always change its mind (original: 4).
    pub clamp: f32,
    /// A cell is on when its probability exceeds this.
    pub p_on: f32,
    /// Probability every cell starts with (and returns to on reset).
    pub prior: f32,
}

impl Default for LogOddsParams {
    fn default() -> Self {
        LogOddsParams {
            p_det: 0.9,
            p_false_alarm: 0.2,
            decay: 0.8,
            clamp: 4.0,
            p_on: 0.5,
            prior: 0.5,
        }
    }
}

/// Invalid filter parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterParamError {
    /// A probability is not strictly inside (0, 1).
    ProbabilityOutOfRange,
    /// p_det must exceed p_false_alarm, or a hit would not be evidence.
    DetectionNotInformative,
    /// decay outside [0, 1] or clamp not positive.
    BadDecayOrClamp,
}

impl core::fmt::Display for FilterParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FilterParamError::ProbabilityOutOfRange => "a probability is not inside (0, 1)",
            FilterParamError::DetectionNotInformative => "p_det must exceed p_false_alarm",
            FilterParamError::BadDecayOrClamp => "decay must be in [0, 1] and clamp positive",
        })
    }
}

fn logit(p: f32) -> f32 {
    libm::logf(p / (1.0 - p))
}

/// Maximum number of cells a filter (and the balloon grid) can hold.
pub const MAX_CELLS: usize = 1024;

/// A grid of log-odds cells, fixed capacity [`MAX_CELLS`], no allocation.
#[derive(Clone, Debug)]
pub struct LogOddsFilter {
    l: [f32; MAX_CELLS],
    n: usize,
    l_hit: f32,
    l_miss: f32,
    l_on: f32,
    l0: f32,
    decay: f32,
    clamp: f32,
}

impl LogOddsFilter {
    /// A filter over `n` cells (at most [`MAX_CELLS`]; more are ignored).
    pub fn new(n: usize, p: &LogOddsParams) -> Result<Self, FilterParamError> {
        let inside = |x: f32| x > 0.0 && x < 1.0;
        if !(inside(p.p_det) && inside(p.p_false_alarm) && inside(p.p_on) && inside(p.prior)) {
            return Err(FilterParamError::ProbabilityOutOfRange);
        }
        if p.p_det <= p.p_false_alarm {
            return Err(FilterParamError::DetectionNotInformative);
        }
        if !(0.0..=1.0).contains(&p.decay) || p.clamp.is_nan() || p.clamp <= 0.0 {
            return Err(FilterParamError::BadDecayOrClamp);
        }
        let l0 = logit(p.prior).clamp(-p.clamp, p.clamp);
        Ok(LogOddsFilter {
            l: [l0; MAX_CELLS],
            n: n.min(MAX_CELLS),
            l_hit: libm::logf(p.p_det / p.p_false_alarm),
            l_miss: libm::logf((1.0 - p.p_det) / (1.0 - p.p_false_alarm)),
            l_on: logit(p.p_on),
            l0,
            decay: p.decay,
            clamp: p.clamp,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when the filter has no cells.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Back to the prior everywhere.
    pub fn reset(&mut self) {
        self.l[..self.n].fill(self.l0);
    }

    /// Folds one measurement into cell `i`; returns whether the cell is now on.
    #[inline]
    pub fn update(&mut self, i: usize, hit: bool) -> bool {
        match self.l.get_mut(i) {
            Some(l) => {
                let z = if hit { self.l_hit } else { self.l_miss };
                *l = (self.decay * *l + z).clamp(-self.clamp, self.clamp);
                *l > self.l_on
            }
            None => false,
        }
    }

    /// Log-odds of cell `i` (0 outside).
    pub fn log_odds(&self, i: usize) -> f32 {
        if i < self.n { self.l[i] } else { 0.0 }
    }

    /// Probability of cell `i`.
    pub fn probability(&self, i: usize) -> f32 {
        1.0 / (1.0 + libm::expf(-self.log_odds(i)))
    }

    /// Whether cell `i` is on.
    pub fn is_on(&self, i: usize) -> bool {
        i < self.n && self.l[i] > self.l_on
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn single_hit_from_floor_stays_off_two_turn_on() {
        let mut f = LogOddsFilter::new(1, &LogOddsParams::default()).unwrap();
        for _ in 0..10 {
            f.update(0, false);
        }
        assert!(!f.update(0, true), "one noisy hit must not activate");
        assert!(f.update(0, true), "two consecutive hits activate");
        for _ in 0..10 {
            f.update(0, true);
        }
        assert!((f.log_odds(0) - 4.0).abs() < 1e-6, "clamped at +4");
        assert!(f.update(0, false), "one miss keeps an established cell on");
        assert!(!f.update(0, false), "two misses turn it off");
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let p = LogOddsParams {
            p_det: 0.1,
            ..Default::default()
        };
        assert_eq!(
            LogOddsFilter::new(1, &p).err(),
            Some(FilterParamError::DetectionNotInformative)
        );
        let p = LogOddsParams {
            prior: 1.0,
            ..Default::default()
        };
        assert!(LogOddsFilter::new(1, &p).is_err());
    }
}
