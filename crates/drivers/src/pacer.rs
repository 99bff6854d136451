//! Fixed-rate loop bookkeeping: deadlines and an overrun counter.
//!
//! The blimp's control task runs at 200 Hz. [`Pacer`] keeps the schedule on an absolute
//! grid (no drift from jitter) and counts *overruns*: ticks whose work ended after the
//! next deadline. After an overrun the grid is re-anchored at the current time instead of
//! running a burst of late ticks back-to-back. Time is a parameter (µs), so the policy is
//! tested on the host.

/// Fixed-period scheduler.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pacer {
    period_us: u64,
    next_us: Option<u64>,
    overruns: u32,
    ticks: u32,
    worst_us: u64,
}

impl Pacer {
    /// A pacer with `period_us` (≥ 1).
    pub fn new(period_us: u64) -> Self {
        Self {
            period_us: period_us.max(1),
            next_us: None,
            overruns: 0,
            ticks: 0,
            worst_us: 0,
        }
    }

    /// Period, µs.
    pub fn period_us(&self) -> u64 {
        self.period_us
    }

    /// Call when a tick's work is done at `now_us`; returns the deadline of the next tick
    /// (when to wake).
    pub fn finish(&mut self, started_us: u64, now_us: u64) -> u64 {
        self.ticks = self.ticks.wrapping_add(1);
        self.worst_us = self.worst_us.max(now_us.saturating_sub(started_us));
        let next = self.next_us.unwrap_or(started_us) + self.period_us;
        let next = if now_us > next {
            self.overruns = self.overruns.wrapping_add(1);
            now_us
        } else {
            next
        };
        self.next_us = Some(next);
        next
    }

    /// Ticks whose work overran the next deadline.
    pub fn overruns(&self) -> u32 {
        self.overruns
    }

    /// Ticks finished.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Longest tick so far, µs.
    pub fn worst_us(&self) -> u64 {
        self.worst_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::prelude::rust_2024::*;

    #[test]
    fn keeps_an_absolute_grid_despite_jitter() {
        let mut p = Pacer::new(5000);
        assert_eq!(p.finish(0, 1200), 5000);
        // woke late by 300 us: next deadline is still on the grid
        assert_eq!(p.finish(5300, 6000), 10_000);
        assert_eq!(p.finish(10_000, 14_900), 15_000);
        assert_eq!(p.overruns(), 0);
        assert_eq!(p.worst_us(), 4900);
    }

    #[test]
    fn counts_overruns_and_re_anchors_without_bursts() {
        let mut p = Pacer::new(5000);
        assert_eq!(p.finish(0, 1000), 5000);
        // a 12 ms tick (e.g. a flash erase): one overrun, next tick right away
        assert_eq!(p.finish(5000, 17_000), 17_000);
        assert_eq!(p.overruns(), 1);
        // then back on a grid anchored at 17 ms
        assert_eq!(p.finish(17_000, 18_000), 22_000);
        assert_eq!(p.overruns(), 1);
        assert_eq!(p.ticks(), 3);
    }
}
