//! What the 2D stage hands the tracker: per camera per frame, a bounded list of unlabelled 2D
//! persons, each 15 joints with confidence ([`crate::skeleton::Pose2D`]), in no particular order.
//! The list is fixed-capacity so that a frame set allocates nothing; persons the 2D stage found
//! but could not fit are counted in `dropped`, so the tracker knows someone is unaccounted for.

use crate::skeleton::Pose2D;

/// Most persons one camera reports per frame (the 2D stage runs its landmark model on at most this
/// many regions; more found are counted, not reported).
pub const MAX_PERSONS_PER_CAMERA: usize = 8;

/// One camera's persons at one frame.
#[derive(Debug, Clone, Default)]
pub struct CameraPersons {
    /// When the frame was taken, monotonic ns.
    pub timestamp_ns: u64,
    /// The persons found, unlabelled, any order.
    pub persons: heapless::Vec<Pose2D, MAX_PERSONS_PER_CAMERA>,
    /// Persons the 2D stage detected but did not report (over its own maximum).
    pub dropped: u8,
}

impl CameraPersons {
    /// An empty frame at `timestamp_ns`.
    pub fn empty(timestamp_ns: u64) -> Self {
        CameraPersons { timestamp_ns, persons: heapless::Vec::new(), dropped: 0 }
    }

    /// Clears the frame for reuse at `timestamp_ns` (no allocation).
    pub fn reset(&mut self, timestamp_ns: u64) {
        self.timestamp_ns = timestamp_ns;
        self.persons.clear();
        self.dropped = 0;
    }

    /// Adds a person; when the list is full the person is counted in `dropped` instead.
    pub fn push(&mut self, pose: Pose2D) {
        if self.persons.push(pose).is_err() {
            self.dropped = self.dropped.saturating_add(1);
        }
    }
}
