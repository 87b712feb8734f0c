//! The sliding-window episode statistics the paper reports: the success rate over
//! the last 50 episodes (and, alongside, the mean return over the same window).
//!
//! A fixed-capacity ring buffer, allocated once; recording an episode is O(1) and
//! never allocates. The actor role feeds one per process into
//! [`crate::ActorMetrics`], the trainer can use it directly.

/// Episodes in the paper's sliding window.
pub const PAPER_WINDOW: usize = 50;

/// Success rate and mean return over the last `capacity` episodes.
#[derive(Debug, Clone)]
pub struct SuccessWindow {
    /// Ring buffer of (success, return); `len` valid entries ending before `next`.
    entries: Vec<(bool, f64)>,
    next: usize,
    len: usize,
    successes: usize,
    return_sum: f64,
}

impl Default for SuccessWindow {
    fn default() -> Self {
        Self::new(PAPER_WINDOW)
    }
}

impl SuccessWindow {
    /// A window over the last `capacity` episodes (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self { entries: vec![(false, 0.0); capacity], next: 0, len: 0, successes: 0, return_sum: 0.0 }
    }

    pub fn capacity(&self) -> usize {
        self.entries.len()
    }

    /// Episodes currently in the window (≤ capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds one finished episode, evicting the oldest once the window is full.
    pub fn record(&mut self, success: bool, episode_return: f64) {
        if self.len == self.entries.len() {
            let (old_success, old_return) = self.entries[self.next];
            self.successes -= old_success as usize;
            self.return_sum -= old_return;
        } else {
            self.len += 1;
        }
        self.entries[self.next] = (success, episode_return);
        self.successes += success as usize;
        self.return_sum += episode_return;
        self.next = (self.next + 1) % self.entries.len();
        // The running sum drifts by rounding over millions of episodes; re-sum once per
        // lap of the ring (cheap: `capacity` additions every `capacity` episodes).
        if self.next == 0 {
            self.return_sum = self.entries[..self.len].iter().map(|e| e.1).sum();
        }
    }

    /// Fraction of successful episodes in the window, 0 when empty.
    pub fn success_rate(&self) -> f64 {
        if self.len == 0 { 0.0 } else { self.successes as f64 / self.len as f64 }
    }

    /// Mean return over the window, 0 when empty.
    pub fn mean_return(&self) -> f64 {
        if self.len == 0 { 0.0 } else { self.return_sum / self.len as f64 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_window_reports_zero() {
        let w = SuccessWindow::default();
        assert_eq!(w.capacity(), 50);
        assert!(w.is_empty());
        assert_eq!(w.success_rate(), 0.0);
        assert_eq!(w.mean_return(), 0.0);
    }

    #[test]
    fn partial_window_averages_what_it_has() {
        let mut w = SuccessWindow::new(4);
        w.record(true, 10.0);
        w.record(false, -2.0);
        assert_eq!(w.len(), 2);
        assert_eq!(w.success_rate(), 0.5);
        assert_eq!(w.mean_return(), 4.0);
    }

    #[test]
    fn full_window_evicts_the_oldest() {
        let mut w = SuccessWindow::new(3);
        for (s, r) in [(true, 1.0), (true, 2.0), (true, 3.0), (false, 4.0), (false, 5.0)] {
            w.record(s, r);
        }
        // Window holds episodes 3..5: (true,3), (false,4), (false,5).
        assert_eq!(w.len(), 3);
        assert!((w.success_rate() - 1.0 / 3.0).abs() < 1e-12);
        assert!((w.mean_return() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn matches_a_naive_recomputation_over_a_long_stream() {
        let mut w = SuccessWindow::new(PAPER_WINDOW);
        let mut all = Vec::new();
        // Deterministic pseudo-random stream (LCG), no external RNG needed.
        let mut x: u64 = 12345;
        for _ in 0..1000 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let success = (x >> 33).is_multiple_of(3);
            let ret = ((x >> 20) % 1000) as f64 / 7.0 - 50.0;
            w.record(success, ret);
            all.push((success, ret));
            let tail = &all[all.len().saturating_sub(PAPER_WINDOW)..];
            let rate = tail.iter().filter(|e| e.0).count() as f64 / tail.len() as f64;
            let mean = tail.iter().map(|e| e.1).sum::<f64>() / tail.len() as f64;
            assert!((w.success_rate() - rate).abs() < 1e-12);
            assert!((w.mean_return() - mean).abs() < 1e-9);
        }
    }
}
