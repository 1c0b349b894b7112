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

/// `CLOCK_MONOTONIC` in nanoseconds since boot: the clock the kernel stamps V4L2 buffers with, so a
/// frame's timestamp and "now" can be compared directly (std's `Instant` hides its origin).
pub fn kernel_monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The [`Clock`] reading [`kernel_monotonic_ns`].
#[derive(Debug, Default, Clone, Copy)]
pub struct KernelMonotonicClock;

impl Clock for KernelMonotonicClock {
    fn now_ns(&self) -> u64 {
        kernel_monotonic_ns()
    }
}
