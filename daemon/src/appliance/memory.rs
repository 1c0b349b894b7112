//! The daemon's teardown footprint: how much anonymous memory the kernel must free after a
//! SIGKILL before it closes the process's files, and so before it releases the GPIO lines (level
//! mode's STOP), and how much of it is on transparent huge pages, which free 512 times fewer
//! pages (README, issue 6: natively, one BlazePose estimator's 113 MiB took 7-14 ms to tear down
//! on an idle host, 2.1-2.5 ms with malloc on huge pages).
//!
//! Two things put it on huge pages: the incident ring asks for them itself ([`super::pixels`]),
//! and glibc's malloc does when `GLIBC_TUNABLES=glibc.malloc.hugetlb=1` is in the environment at
//! start (glibc >= 2.35; the shipped systemd unit sets it), which covers ONNX Runtime's weights and
//! arenas. Read from `/proc/self/smaps_rollup`; logged at start-up and served as metrics.

/// Resident anonymous memory, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footprint {
    /// `Anonymous` (private memory the kernel frees at exit).
    pub anonymous: u64,
    /// `AnonHugePages` (the part of it on transparent huge pages).
    pub anon_huge: u64,
}

impl Footprint {
    /// This process now; `None` without procfs.
    pub fn now() -> Option<Footprint> {
        parse_rollup(&std::fs::read_to_string("/proc/self/smaps_rollup").ok()?)
    }

    /// The share on huge pages, 0..=1.
    pub fn huge_share(&self) -> f64 {
        if self.anonymous == 0 { 0.0 } else { self.anon_huge as f64 / self.anonymous as f64 }
    }
}

/// The bytes of a smaps field `line` named `name` ("AnonHugePages:    6144 kB"); `None` for
/// another field or a value that is not "N kB".
fn kb_field(line: &str, name: &str) -> Option<u64> {
    let v = line.strip_prefix(name)?.strip_prefix(':')?;
    let kb: u64 = v.trim().strip_suffix("kB")?.trim().parse().ok()?;
    Some(kb * 1024)
}

/// `Anonymous` and `AnonHugePages` from the text of a `smaps_rollup` file.
fn parse_rollup(text: &str) -> Option<Footprint> {
    let field = |name: &str| text.lines().find_map(|l| kb_field(l, name));
    Some(Footprint { anonymous: field("Anonymous")?, anon_huge: field("AnonHugePages")? })
}

/// `AnonHugePages` of this process's mapping that contains `addr` (its entry in
/// `/proc/self/smaps`); `None` without procfs or without such a mapping.
pub fn mapping_anon_huge(addr: usize) -> Option<u64> {
    mapping_anon_huge_in(&std::fs::read_to_string("/proc/self/smaps").ok()?, addr)
}

/// The same, from the text of a `smaps` file.
fn mapping_anon_huge_in(smaps: &str, addr: usize) -> Option<u64> {
    let mut inside = false;
    for line in smaps.lines() {
        // A mapping's header: "start-end perms offset dev inode [path]"; its fields: "Name: value".
        if let Some((range, _)) = line.split_once(' ')
            && let Some((a, b)) = range.split_once('-')
            && let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16))
        {
            inside = (a..b).contains(&addr);
            continue;
        }
        if inside && let Some(v) = kb_field(line, "AnonHugePages") {
            return Some(v);
        }
    }
    None
}

/// The kernel's transparent-huge-page mode (`always`, `madvise` or `never`); `None` where the
/// kernel has none built in.
pub fn thp_mode() -> Option<String> {
    let s = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled").ok()?;
    let start = s.find('[')?;
    let end = s[start..].find(']')?;
    Some(s[start + 1..start + end].to_string())
}

/// Whether this kernel gives huge pages to memory that asks for them.
pub fn thp_available() -> bool {
    matches!(thp_mode().as_deref(), Some("always" | "madvise"))
}

/// Whether glibc's malloc was told to use huge pages (`glibc.malloc.hugetlb=1` or `=2` in
/// `tunables`, the value of `GLIBC_TUNABLES`).
pub fn malloc_hugetlb(tunables: Option<&str>) -> bool {
    tunables
        .into_iter()
        .flat_map(|t| t.split(':'))
        .any(|kv| matches!(kv.trim().strip_prefix("glibc.malloc.hugetlb="), Some("1" | "2")))
}

/// Logs the footprint once the models and rings are in memory, and warns where huge pages are on
/// offer but malloc was not told to use them.
pub fn log_start_up() {
    let Some(f) = Footprint::now() else { return };
    let mode = thp_mode();
    tracing::info!(
        anonymous_mib = f.anonymous >> 20,
        huge_page_mib = f.anon_huge >> 20,
        thp = mode.as_deref().unwrap_or("none"),
        "memory the kernel frees before it releases the outputs after a SIGKILL: {:.0} % on huge pages",
        100.0 * f.huge_share()
    );
    if thp_available() && !malloc_hugetlb(std::env::var("GLIBC_TUNABLES").ok().as_deref()) {
        tracing::warn!(
            "GLIBC_TUNABLES=glibc.malloc.hugetlb=1 is not set (the shipped unit sets it): malloc's memory, the models' \
             included, is on 4 KiB pages, which makes the kernel's teardown after a SIGKILL, and so level mode's STOP, slower"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rollup_fields_are_read_in_bytes_and_a_missing_one_is_none() {
        let text = "\
55d0c0000000-7ffd00000000 ---p 00000000 00:00 0                          [rollup]
Rss:              120000 kB
Anonymous:         90000 kB
LazyFree:              0 kB
AnonHugePages:     61440 kB
ShmemPmdMapped:        0 kB
";
        let f = parse_rollup(text).unwrap();
        assert_eq!(f, Footprint { anonymous: 90000 * 1024, anon_huge: 61440 * 1024 });
        assert!((f.huge_share() - 61440.0 / 90000.0).abs() < 1e-12);
        assert_eq!(parse_rollup("Rss: 1 kB\nAnonymous: 5 kB\n"), None);
    }

    #[test]
    fn smaps_parsing_finds_the_mapping_that_holds_the_address() {
        let smaps = "\
55d0c0000000-55d0c0021000 r--p 00000000 08:01 1 /usr/bin/x
Size:                132 kB
AnonHugePages:         0 kB
7f0000000000-7f0000800000 rw-p 00000000 00:00 0 
Size:               8192 kB
Rss:                8192 kB
AnonHugePages:      6144 kB
VmFlags: rd wr mr mw me ac hg
7f0000800000-7f0000900000 rw-p 00000000 00:00 0 
AnonHugePages:         0 kB
";
        assert_eq!(mapping_anon_huge_in(smaps, 0x7f0000001000), Some(6144 * 1024));
        assert_eq!(mapping_anon_huge_in(smaps, 0x7f0000800000), Some(0));
        assert_eq!(mapping_anon_huge_in(smaps, 0x1000), None);
    }

    #[test]
    fn this_process_has_a_footprint() {
        let f = Footprint::now().expect("procfs");
        assert!(f.anonymous > 0 && f.anon_huge <= f.anonymous, "{f:?}");
    }

    #[test]
    fn the_malloc_tunable_is_found_among_others() {
        assert!(malloc_hugetlb(Some("glibc.malloc.hugetlb=1")));
        assert!(malloc_hugetlb(Some("glibc.malloc.arena_max=2:glibc.malloc.hugetlb=2")));
        assert!(!malloc_hugetlb(Some("glibc.malloc.hugetlb=0")));
        assert!(!malloc_hugetlb(Some("glibc.malloc.arena_max=2")));
        assert!(!malloc_hugetlb(None));
    }
}
