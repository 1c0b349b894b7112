//! The frame-set assembler: free-running cameras deliver frames at their own phase; a frame set
//! takes one frame per camera, all within `tolerance_ns` of a reference time, and reports their
//! skew. Fixed-size (a few recent timestamps per camera), so it allocates nothing.
//!
//! The reference is the newest frame of the camera that is furthest behind (the set cannot be
//! newer than its slowest member); every other camera contributes its frame nearest to it. A
//! camera with no frame within the tolerance is left out of the set (and the set says so), so a
//! late or dead camera never holds the others back.

use crate::safety::MAX_CAMERAS;

/// Recent frames remembered per camera.
pub const HISTORY: usize = 4;

/// One frame's place: its timestamp and the caller's slot id (e.g. the ring index of its buffer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Member {
    /// Kernel timestamp, ns.
    pub timestamp_ns: u64,
    /// The caller's id for the frame.
    pub slot: u32,
}

/// A matched set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSet {
    /// Reference time, ns.
    pub reference_ns: u64,
    /// Per camera, its frame (or `None`: nothing within the tolerance).
    pub members: [Option<Member>; MAX_CAMERAS],
    /// Cameras in the set.
    pub count: usize,
    /// Newest minus oldest member timestamp, ns.
    pub skew_ns: u64,
}

/// The assembler.
#[derive(Debug, Clone)]
pub struct Assembler {
    cameras: usize,
    tolerance_ns: u64,
    history: [[Option<Member>; HISTORY]; MAX_CAMERAS],
    last_reference_ns: Option<u64>,
}

impl Assembler {
    /// For `cameras` cameras (at most [`MAX_CAMERAS`]).
    pub fn new(cameras: usize, tolerance_ns: u64) -> Assembler {
        assert!(cameras <= MAX_CAMERAS, "at most {MAX_CAMERAS} cameras");
        Assembler { cameras, tolerance_ns, history: [[None; HISTORY]; MAX_CAMERAS], last_reference_ns: None }
    }

    /// Records a new frame of `camera`, replacing its oldest remembered one.
    pub fn push(&mut self, camera: usize, m: Member) {
        let h = &mut self.history[camera];
        h.rotate_right(1);
        h[0] = Some(m);
    }

    /// Forgets a camera's frames (it was unplugged).
    pub fn clear(&mut self, camera: usize) {
        self.history[camera] = [None; HISTORY];
    }

    /// The next set, if a newer one than the last returned exists and it has at least `min_count`
    /// cameras.
    pub fn assemble(&mut self, min_count: usize) -> Option<FrameSet> {
        let reference_ns = self.history[..self.cameras].iter().filter_map(|h| h[0].map(|m| m.timestamp_ns)).min()?;
        if self.last_reference_ns.is_some_and(|l| reference_ns <= l) {
            return None;
        }
        let mut members = [None; MAX_CAMERAS];
        let (mut lo, mut hi, mut count) = (u64::MAX, 0, 0);
        for (c, h) in self.history[..self.cameras].iter().enumerate() {
            let best = h.iter().flatten().min_by_key(|m| m.timestamp_ns.abs_diff(reference_ns));
            if let Some(m) = best.filter(|m| m.timestamp_ns.abs_diff(reference_ns) <= self.tolerance_ns) {
                members[c] = Some(*m);
                lo = lo.min(m.timestamp_ns);
                hi = hi.max(m.timestamp_ns);
                count += 1;
            }
        }
        if count < min_count.max(1) {
            return None;
        }
        self.last_reference_ns = Some(reference_ns);
        Some(FrameSet { reference_ns, members, count, skew_ns: hi - lo })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn m(t_ms: u64, slot: u32) -> Member {
        Member { timestamp_ns: t_ms * MS, slot }
    }

    #[test]
    fn pairs_nearest_frames_and_reports_skew() {
        let mut a = Assembler::new(3, 15 * MS);
        // Camera 0 at 0/33/66, camera 1 offset by +5 ms, camera 2 by +12 ms and one frame behind.
        for (c, off) in [(0, 0), (1, 5), (2, 12)] {
            for (i, t) in [0, 33, 66].into_iter().enumerate() {
                if c == 2 && i == 2 {
                    continue;
                }
                a.push(c, m(t + off, i as u32));
            }
        }
        let s = a.assemble(3).unwrap();
        assert_eq!(s.reference_ns, 45 * MS, "the laggard's newest frame");
        assert_eq!(s.members[0], Some(m(33, 1)));
        assert_eq!(s.members[1], Some(m(38, 1)));
        assert_eq!(s.members[2], Some(m(45, 1)));
        assert_eq!(s.skew_ns, 12 * MS);
        assert_eq!(a.assemble(3), None, "no newer set yet");
        a.push(2, m(78, 2));
        let s = a.assemble(3).unwrap();
        assert_eq!((s.members[0], s.members[1], s.members[2]), (Some(m(66, 2)), Some(m(71, 2)), Some(m(78, 2))));
    }

    #[test]
    fn a_camera_out_of_tolerance_is_left_out() {
        let mut a = Assembler::new(2, 5 * MS);
        a.push(0, m(100, 0));
        a.push(1, m(140, 0));
        let s = a.assemble(1).unwrap();
        assert_eq!(s.count, 1);
        assert_eq!(s.members[1], None);
        assert_eq!(s.skew_ns, 0);
        a.push(0, m(133, 1));
        a.push(1, m(173, 1));
        assert_eq!(a.assemble(2), None, "two cameras required, only one within 5 ms");
    }

    #[test]
    fn a_dead_camera_does_not_hold_the_others_back() {
        let mut a = Assembler::new(2, 5 * MS);
        a.push(0, m(10, 0));
        a.push(1, m(10, 0));
        assert!(a.assemble(2).is_some());
        a.clear(1);
        a.push(0, m(43, 1));
        let s = a.assemble(1).unwrap();
        assert_eq!((s.count, s.reference_ns), (1, 43 * MS));
        assert_eq!(Assembler::new(2, MS).assemble(1), None, "nothing captured yet");
    }
}
