//! The incident ring's pixel memory: every frame buffer of one ring in a single anonymous mapping,
//! advised for transparent huge pages (`MADV_HUGEPAGE`).
//!
//! Why: in level mode a killed daemon stops the robot when the kernel releases its GPIO line, and
//! the kernel does that only after it has torn down the process's address space (`do_exit` runs
//! `exit_mm` before `exit_files`). The incident ring is most of that memory (tens to hundreds of
//! MiB of RGB frames), and freeing it as 4 KiB pages took about half of the SIGKILL -> GPIO time
//! in the VM suite. As 2 MiB pages it is 512 times fewer pages to unmap and free: natively on the
//! development host 221 MiB went from 16-18 ms to about 1 ms (README, issue 6). Where the kernel
//! has no transparent huge pages (`/sys/kernel/mm/transparent_hugepage/enabled` = `never`, or not
//! built in) the advice fails or is ignored, the ring still works on 4 KiB pages, and
//! [`PixelArena::huge_bytes`] says so.

use std::io;

use memmap2::{Advice, MmapMut, MmapOptions};

/// One huge page on x86_64 and arm64 with 4 KiB base pages.
const HUGE_PAGE: usize = 2 << 20;

/// A fixed block of `slots` x `frame_lens.sum()` bytes, every page touched at start-up.
#[derive(Debug)]
pub struct PixelArena {
    map: Option<MmapMut>,
    /// Offset of each camera's frame inside a slot, and its length.
    spans: Vec<(usize, usize)>,
    slot_bytes: usize,
    slots: usize,
    advised: bool,
}

impl PixelArena {
    /// `slots` slots of one frame of each length in `frame_lens`. Commits the memory now (a box
    /// short of it fails at start-up, not at a STOP, and no first fill page-faults in the
    /// pipeline's cycle). No mapping at all when there is nothing to hold.
    pub fn new(slots: usize, frame_lens: &[usize]) -> io::Result<PixelArena> {
        let mut spans = Vec::with_capacity(frame_lens.len());
        let mut slot_bytes = 0usize;
        for &len in frame_lens {
            spans.push((slot_bytes, len));
            slot_bytes = slot_bytes
                .checked_add(len)
                .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "incident frames: size overflows"))?;
        }
        let total = slot_bytes
            .checked_mul(slots)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "incident ring: size overflows"))?;
        if total == 0 {
            return Ok(PixelArena { map: None, spans, slot_bytes, slots, advised: false });
        }
        // Rounded up to whole huge pages so that the tail is not left on small pages; the kernel
        // only backs 2 MiB-aligned ranges with huge pages, and before 6.7 does not align anonymous
        // mappings to them, so up to one huge page at each end may stay small.
        let len = total.div_ceil(HUGE_PAGE) * HUGE_PAGE;
        let mut map = MmapOptions::new().len(len).map_anon()?;
        // Before the first touch: the page faults below then take huge pages.
        let advised = match map.advise(Advice::HugePage) {
            Ok(()) => true,
            Err(e) => {
                tracing::warn!(
                    "incident ring: no transparent huge pages ({e}); its {} MiB stay on 4 KiB pages, \
                     which makes the kernel's teardown after a SIGKILL (and so the GPIO release) slower",
                    len >> 20
                );
                false
            }
        };
        // A non-zero fill cannot be skipped as "already zero": every page is faulted in now.
        map.fill(0x80);
        Ok(PixelArena { map: Some(map), spans, slot_bytes, slots, advised })
    }

    /// Bytes of frames held (the mapping may be up to a huge page longer).
    pub fn frame_bytes(&self) -> usize {
        self.slot_bytes * self.slots
    }

    /// Whether there are pixels at all.
    pub fn is_empty(&self) -> bool {
        self.map.is_none()
    }

    /// Whether `madvise(MADV_HUGEPAGE)` was accepted.
    pub fn advised(&self) -> bool {
        self.advised
    }

    /// Camera `camera`'s buffer in `slot`; `None` out of range or without pixels.
    pub fn frame(&self, slot: usize, camera: usize) -> Option<&[u8]> {
        let (start, len) = self.span(slot, camera)?;
        self.map.as_ref().map(|m| &m[start..start + len])
    }

    /// The same, to write into.
    pub fn frame_mut(&mut self, slot: usize, camera: usize) -> Option<&mut [u8]> {
        let (start, len) = self.span(slot, camera)?;
        self.map.as_mut().map(|m| &mut m[start..start + len])
    }

    fn span(&self, slot: usize, camera: usize) -> Option<(usize, usize)> {
        if slot >= self.slots {
            return None;
        }
        let &(off, len) = self.spans.get(camera)?;
        Some((slot * self.slot_bytes + off, len))
    }

    /// Bytes of the mapping the kernel backs with huge pages now; `None` without procfs or
    /// without a mapping.
    pub fn huge_bytes(&self) -> Option<u64> {
        super::memory::mapping_anon_huge(self.map.as_ref()?.as_ptr() as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::appliance::memory::thp_available;

    #[test]
    fn slots_and_cameras_address_disjoint_buffers_of_their_own_length() {
        let mut a = PixelArena::new(3, &[6, 12]).unwrap();
        assert_eq!(a.frame_bytes(), 54);
        for s in 0..3 {
            for c in 0..2 {
                let v = (s * 2 + c + 1) as u8;
                a.frame_mut(s, c).unwrap().fill(v);
            }
        }
        for s in 0..3 {
            for c in 0..2 {
                let f = a.frame(s, c).unwrap();
                assert_eq!(f.len(), [6, 12][c]);
                assert!(f.iter().all(|&b| b == (s * 2 + c + 1) as u8), "slot {s} camera {c} overwritten");
            }
        }
        assert!(a.frame(3, 0).is_none());
        assert!(a.frame(0, 2).is_none());
    }

    #[test]
    fn nothing_to_hold_maps_nothing() {
        let a = PixelArena::new(10, &[]).unwrap();
        assert!(a.is_empty());
        assert!(a.frame(0, 0).is_none());
        assert_eq!(a.huge_bytes(), None);
        let z = PixelArena::new(0, &[100]).unwrap();
        assert!(z.is_empty());
    }

    #[test]
    fn a_size_that_overflows_is_an_error_not_a_panic() {
        assert!(PixelArena::new(usize::MAX / 2, &[4]).is_err());
        assert!(PixelArena::new(1, &[usize::MAX, 2]).is_err());
    }

    /// Whether this test binary runs under a user-mode emulator of another architecture (qemu-user,
    /// as the CI runs the aarch64 unit tests): the emulator takes the advice without passing it to
    /// the kernel. The host's CPU type is in sysfs, which the emulator does not rewrite.
    fn emulated_on_another_arch() -> bool {
        let Ok(m) = std::fs::read_to_string("/sys/devices/system/cpu/modalias") else { return false };
        let host_x86 = m.starts_with("cpu:type:x86");
        cfg!(target_arch = "x86_64") != host_x86
    }

    /// On a kernel that offers transparent huge pages the ring's memory must be on them: this is
    /// what keeps the teardown after a SIGKILL short. Up to one huge page at each end may stay
    /// small (alignment), and under memory fragmentation the kernel may fall back, so the test
    /// asks for most of it, not all.
    #[test]
    fn the_ring_is_on_huge_pages_where_the_kernel_has_them() {
        let a = PixelArena::new(16, &[640 * 480 * 3; 4]).unwrap();
        if !thp_available() {
            eprintln!("this kernel offers no transparent huge pages: not checked");
            return;
        }
        if emulated_on_another_arch() {
            eprintln!("running under an emulator of another architecture (qemu-user): not checked");
            return;
        }
        assert!(a.advised());
        let huge = a.huge_bytes().expect("procfs");
        let want = a.frame_bytes() as u64 - 2 * HUGE_PAGE as u64;
        assert!(huge >= want, "{huge} bytes on huge pages of {} (want >= {want})", a.frame_bytes());
    }
}
