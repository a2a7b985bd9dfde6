//! Time between drawn frames, to check the UI keeps drawing (and so handling keys) at
//! least every 100 ms while a run goes.

use std::time::{Duration, Instant};

/// Histogram bucket upper bounds, ms (the last bucket is open).
pub const BUCKETS_MS: [f64; 6] = [20.0, 35.0, 50.0, 75.0, 100.0, 200.0];

/// Frame intervals measured while a run was active.
#[derive(Debug, Clone, Default)]
pub struct FrameStats {
    last_draw: Option<Instant>,
    /// Intervals during runs, ms (capped in count).
    intervals: Vec<f32>,
    pub max_ms: f64,
    /// Histogram over [`BUCKETS_MS`] plus one overflow bucket.
    pub histogram: [u64; 7],
    pub frames: u64,
    /// Longest single `terminal.draw`, ms.
    pub draw_max_ms: f64,
}

impl FrameStats {
    /// Record a draw at `now`; the interval counts only if a run was active.
    pub fn record(&mut self, now: Instant, during_run: bool) {
        if let Some(prev) = self.last_draw {
            if during_run {
                let ms = now.duration_since(prev).as_secs_f64() * 1e3;
                self.max_ms = self.max_ms.max(ms);
                let k = BUCKETS_MS
                    .iter()
                    .position(|b| ms <= *b)
                    .unwrap_or(BUCKETS_MS.len());
                self.histogram[k] += 1;
                if self.intervals.len() < 1_000_000 {
                    self.intervals.push(ms as f32);
                }
            }
        }
        self.frames += 1;
        self.last_draw = Some(now);
    }

    /// Record how long one draw took.
    pub fn record_draw_cost(&mut self, d: Duration) {
        self.draw_max_ms = self.draw_max_ms.max(d.as_secs_f64() * 1e3);
    }

    /// Time since the last draw.
    pub fn since_last(&self, now: Instant) -> Duration {
        self.last_draw
            .map_or(Duration::MAX, |t| now.duration_since(t))
    }

    /// Percentile of the run intervals, ms.
    pub fn percentile(&self, p: f64) -> Option<f64> {
        if self.intervals.is_empty() {
            return None;
        }
        let mut v = self.intervals.clone();
        v.sort_by(f32::total_cmp);
        let k = ((v.len() - 1) as f64 * p).round() as usize;
        Some(f64::from(v[k.min(v.len() - 1)]))
    }

    /// A JSON report (for `SPT_VCC_UI_STATS`).
    pub fn report(&self) -> serde_json::Value {
        let mean = if self.intervals.is_empty() {
            None
        } else {
            Some(
                self.intervals.iter().map(|x| f64::from(*x)).sum::<f64>()
                    / self.intervals.len() as f64,
            )
        };
        serde_json::json!({
            "frames_drawn": self.frames,
            "run_intervals": self.intervals.len(),
            "max_ms": self.max_ms,
            "draw_max_ms": self.draw_max_ms,
            "mean_ms": mean,
            "p50_ms": self.percentile(0.5),
            "p99_ms": self.percentile(0.99),
            "histogram_upper_ms": BUCKETS_MS,
            "histogram": self.histogram,
        })
    }
}
