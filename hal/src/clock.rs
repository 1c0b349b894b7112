//! The monotonic clock: timestamps everywhere in hrc-guard are nanoseconds of `CLOCK_MONOTONIC`
//! (the clock V4L2 stamps its buffers with), so they never jump with wall-clock changes.

use std::sync::OnceLock;
use std::time::Instant;

/// A source of monotonic nanoseconds.
pub trait Clock {
    /// Nanoseconds since an arbitrary fixed origin; never decreases.
    fn now_ns(&self) -> u64;
}

/// The process's monotonic clock (std's `Instant`, which is `CLOCK_MONOTONIC` on Linux).
#[derive(Debug, Default, Clone, Copy)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        static ORIGIN: OnceLock<Instant> = OnceLock::new();
        let origin = *ORIGIN.get_or_init(Instant::now);
        u64::try_from(origin.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_back() {
        let c = MonotonicClock;
        let mut last = c.now_ns();
        for _ in 0..1000 {
            let now = c.now_ns();
            assert!(now >= last);
            last = now;
        }
    }
}
