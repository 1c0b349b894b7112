//! `hrc-guard measure-reaction`: injects a fault (runs a shell command, or sends a signal to a
//! process itself) and times how long the outputs take to reach STOP, watched from outside the daemon the way the robot sees them: the
//! GPIO line's value (a file: gpio-sim's sysfs in the test guest, or a loopback input's value)
//! and the CAN stream (validated like can-monitor; a receiver timeout counts as STOP at the
//! moment it fires). Used by the virtual-hardware tests and for commissioning a box.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use hal::can::codec::{DEFAULT_BASE_ID, RECEIVER_TIMEOUT_MS};
use hal::can::{CanListener, Received, Receiver, WireState};
use hal::clock::kernel_monotonic_ns;
use serde::Serialize;

/// Options of `measure-reaction`.
#[derive(Debug, Args)]
pub struct MeasureArgs {
    /// Shell command that causes the fault (its own start-up, slow in an emulated guest, is part
    /// of the time measured).
    #[arg(long, required_unless_present = "signal", conflicts_with = "signal")]
    pub fault: Option<String>,
    /// The fault is this signal (KILL, STOP, TERM, ABRT, SEGV) sent to --pid by kill(2) right
    /// after the clock starts: the time is the daemon's and the kernel's alone.
    #[arg(long, requires = "pid", value_parser = parse_signal)]
    pub signal: Option<Signal>,
    /// The process --signal goes to.
    #[arg(long)]
    pub pid: Option<i32>,
    /// Time a --fault command's fault from the moment it shows, not from the command's start
    /// (which an emulated guest makes slow): `PATH` = when PATH disappears, `PATH=TEXT` = when the
    /// file reads TEXT (`/sys/class/net/can0/operstate=down`), `kmsg:TEXT` = when the kernel logs
    /// a line containing TEXT (`kmsg:vivid-000: disconnect`; needs read access to /dev/kmsg).
    #[arg(long, requires = "fault", value_parser = parse_seen)]
    pub fault_seen: Option<FaultSeen>,
    /// A file holding the STOP line's value ("0"/"1").
    #[arg(long)]
    pub gpio_value: Option<PathBuf>,
    /// The STOP line is a dynamic (square-wave) output, as an external watchdog relay sees it:
    /// STOP = no edge for longer than --hold-ms, at either level (a hung process freezes the
    /// line wherever it was; a dead one lets it fall).
    #[arg(long)]
    pub dynamic: bool,
    /// For --dynamic: how long the line must stay unchanged to count as stopped, ms.
    #[arg(long, default_value_t = 250.0)]
    pub hold_ms: f64,
    /// CAN interface carrying the safety stream.
    #[arg(long)]
    pub can: Option<String>,
    /// CAN base id.
    #[arg(long, default_value_t = DEFAULT_BASE_ID)]
    pub base_id: u16,
    /// Wait at most this long for the outputs to show "may run" before the fault, s.
    #[arg(long, default_value_t = 30.0)]
    pub ready_timeout_s: f64,
    /// Give up waiting for STOP after this, ms.
    #[arg(long, default_value_t = 3000.0)]
    pub timeout_ms: f64,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Options of `measure-wave`.
#[derive(Debug, Args)]
pub struct WaveArgs {
    /// A file holding the line's value ("0"/"1").
    #[arg(long)]
    pub gpio_value: PathBuf,
    /// How long to watch, s.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// What `measure-wave` saw.
#[derive(Debug, Serialize, PartialEq)]
pub struct WaveStats {
    /// Samples taken.
    pub samples: u64,
    /// Level changes seen.
    pub edges: u64,
    /// Square-wave frequency: edges / 2 / seconds.
    pub hz: f64,
    /// Longest time between two edges (or from the start to the first), ms.
    pub max_gap_ms: f64,
    /// Longest time between two samples, ms: an edge pair closer than this may have been missed.
    pub max_sample_gap_ms: f64,
}

/// Edge statistics over `(time_ns, level)` samples.
fn wave_stats(samples: impl IntoIterator<Item = (u64, bool)>) -> WaveStats {
    let (mut n, mut edges, mut max_gap, mut max_sample_gap) = (0u64, 0u64, 0u64, 0u64);
    let (mut first, mut prev, mut last_edge, mut level) = (None, 0u64, 0u64, None);
    for (t, v) in samples {
        if first.is_none() {
            first = Some(t);
            last_edge = t;
        } else {
            max_sample_gap = max_sample_gap.max(t - prev);
        }
        if level.is_some_and(|l| l != v) {
            edges += 1;
            max_gap = max_gap.max(t - last_edge);
            last_edge = t;
        }
        level = Some(v);
        prev = t;
        n += 1;
    }
    let span = prev.saturating_sub(first.unwrap_or(0));
    max_gap = max_gap.max(prev.saturating_sub(last_edge));
    let hz = if span > 0 { edges as f64 / 2.0 / (span as f64 * 1e-9) } else { 0.0 };
    WaveStats {
        samples: n,
        edges,
        hz,
        max_gap_ms: max_gap as f64 * 1e-6,
        max_sample_gap_ms: max_sample_gap as f64 * 1e-6,
    }
}

/// Runs `measure-wave`: samples the line's value every millisecond or so for `--seconds`.
pub fn run_wave(a: WaveArgs) -> Result<()> {
    if !(a.seconds > 0.0 && a.seconds <= 600.0) {
        bail!("--seconds {}: give 0 < s <= 600", a.seconds);
    }
    let t0 = kernel_monotonic_ns();
    let end = t0 + (a.seconds * 1e9) as u64;
    let mut samples = Vec::with_capacity((a.seconds * 2000.0) as usize);
    loop {
        let now = kernel_monotonic_ns();
        if now >= end {
            break;
        }
        samples.push((now, read_value(&a.gpio_value)?));
        std::thread::sleep(Duration::from_micros(500));
    }
    let st = wave_stats(samples);
    if a.json {
        println!("{}", serde_json::to_string(&st)?);
    } else {
        eprintln!("{st:?}");
    }
    Ok(())
}

/// A signal --signal can send: the faults a process can suffer from outside or by its own bug.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signal {
    name: &'static str,
    number: i32,
}

const SIGNALS: [Signal; 5] = [
    Signal { name: "KILL", number: libc::SIGKILL },
    Signal { name: "STOP", number: libc::SIGSTOP },
    Signal { name: "TERM", number: libc::SIGTERM },
    Signal { name: "ABRT", number: libc::SIGABRT },
    Signal { name: "SEGV", number: libc::SIGSEGV },
];

fn parse_signal(s: &str) -> Result<Signal, String> {
    let name = s.trim().to_ascii_uppercase();
    let name = name.strip_prefix("SIG").unwrap_or(&name);
    SIGNALS.iter().copied().find(|g| g.name == name).ok_or_else(|| {
        let known: Vec<&str> = SIGNALS.iter().map(|g| g.name).collect();
        format!("unknown signal '{s}' (one of {})", known.join(", "))
    })
}

/// How a fault shows itself in the file system.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FaultSeen {
    /// The path disappears.
    Gone(PathBuf),
    /// The file's trimmed content equals the text.
    Reads(PathBuf, String),
    /// The kernel log gets a line containing the text.
    Kmsg(String),
}

fn parse_seen(s: &str) -> Result<FaultSeen, String> {
    if let Some(text) = s.strip_prefix("kmsg:") {
        if text.is_empty() {
            return Err(format!("'{s}': give the text after kmsg:"));
        }
        return Ok(FaultSeen::Kmsg(text.to_string()));
    }
    let (path, text) = match s.split_once('=') {
        Some((p, t)) => (p, Some(t.trim())),
        None => (s, None),
    };
    if path.is_empty() || !path.starts_with('/') {
        return Err(format!("'{s}': give an absolute path, optionally =TEXT"));
    }
    Ok(match text {
        Some(t) => FaultSeen::Reads(PathBuf::from(path), t.to_string()),
        None => FaultSeen::Gone(PathBuf::from(path)),
    })
}

/// Watches for a [`FaultSeen`]; the kernel log is read from where it stood at [`Watch::open`].
enum Watch {
    Gone(PathBuf),
    Reads(PathBuf, String),
    Kmsg(String, std::fs::File),
}

impl Watch {
    fn open(seen: FaultSeen) -> Result<Watch> {
        Ok(match seen {
            FaultSeen::Gone(p) => Watch::Gone(p),
            FaultSeen::Reads(p, t) => Watch::Reads(p, t),
            FaultSeen::Kmsg(t) => {
                use std::io::{Seek, SeekFrom};
                use std::os::unix::fs::OpenOptionsExt;
                let mut f = std::fs::OpenOptions::new()
                    .read(true)
                    .custom_flags(libc::O_NONBLOCK)
                    .open("/dev/kmsg")
                    .context("--fault-seen kmsg: opening /dev/kmsg")?;
                // SEEK_END on /dev/kmsg: only records logged from now on.
                f.seek(SeekFrom::End(0)).context("--fault-seen kmsg: seeking /dev/kmsg")?;
                Watch::Kmsg(t, f)
            }
        })
    }

    /// Whether the fault shows now (for the kernel log: in a record logged since the last call).
    fn shows(&mut self) -> bool {
        match self {
            Watch::Gone(p) => !p.exists(),
            Watch::Reads(p, t) => std::fs::read_to_string(p).is_ok_and(|v| v.trim() == t),
            Watch::Kmsg(t, f) => {
                use std::io::Read;
                // One record per read; EAGAIN when none is left, EPIPE when records were lost
                // (the next read goes on from the oldest kept).
                let mut buf = [0u8; 8192];
                loop {
                    match f.read(&mut buf) {
                        Ok(0) => return false,
                        Ok(n) => {
                            let rec = String::from_utf8_lossy(&buf[..n]);
                            let msg = rec.split_once(';').map_or(&*rec, |(_, m)| m);
                            if msg.contains(t.as_str()) {
                                return true;
                            }
                        }
                        Err(e) if e.raw_os_error() == Some(libc::EPIPE) => continue,
                        Err(_) => return false,
                    }
                }
            }
        }
    }
}

/// The fault, started: a shell command runs beside the watch; a signal has been delivered.
enum Injected {
    Command(std::process::Child),
    Signalled,
}

fn inject(a: &MeasureArgs) -> Result<Injected> {
    if let (Some(sig), Some(pid)) = (a.signal, a.pid) {
        if pid <= 0 {
            bail!("--pid {pid}: a process id is positive (0 and negative ids name process groups)");
        }
        // SAFETY: kill(2) takes two plain integers and touches no memory of ours; pid > 0 names
        // one process.
        let rc = unsafe { libc::kill(pid, sig.number) };
        if rc != 0 {
            bail!("sending SIG{} to process {pid}: {}", sig.name, std::io::Error::last_os_error());
        }
        return Ok(Injected::Signalled);
    }
    let cmd = a.fault.as_deref().context("nothing to inject: give --fault or --signal")?;
    let child = std::process::Command::new("sh").arg("-c").arg(cmd).spawn().context("running the fault command")?;
    Ok(Injected::Command(child))
}

/// The result.
#[derive(Debug, Serialize)]
pub struct Reaction {
    /// The fault: the command, or "SIG<name> to <pid>".
    pub fault: String,
    /// With --fault-seen: the fault command's start to the fault showing, ms (not part of the
    /// reactions below, which count from the fault showing).
    pub fault_seen_ms: Option<f64>,
    /// Fault to GPIO STOP, ms (None: not watched or not reached).
    pub gpio_ms: Option<f64>,
    /// Fault to CAN STOP, ms.
    pub can_ms: Option<f64>,
    /// "stop_message" or "receiver_timeout".
    pub can_how: Option<String>,
    /// The reason the first STOP message gave (with "stop_message"): tells whether the STOP
    /// timed was the injected fault's or another one that happened to come first.
    pub can_reason: Option<String>,
}

/// A square wave watched as a watchdog relay watches it: stopped once no edge came for the hold
/// time, whatever the level.
#[derive(Debug, Clone, Copy)]
struct WaveWatch {
    hold_ns: u64,
    last: Option<bool>,
    last_edge_ns: u64,
}

impl WaveWatch {
    fn new(hold_ms: f64, now_ns: u64) -> Self {
        WaveWatch { hold_ns: (hold_ms * 1e6) as u64, last: None, last_edge_ns: now_ns }
    }

    /// One sample; `Some(t)` once the wave has stopped, `t` being its last edge.
    fn sample(&mut self, value: bool, now_ns: u64) -> Option<u64> {
        if self.last != Some(value) {
            if self.last.is_some() {
                self.last_edge_ns = now_ns;
            }
            self.last = Some(value);
        }
        (now_ns.saturating_sub(self.last_edge_ns) >= self.hold_ns).then_some(self.last_edge_ns)
    }
}

fn read_value(p: &PathBuf) -> Result<bool> {
    let s = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
    Ok(s.trim() == "1")
}

/// Runs the measurement.
pub fn run(a: MeasureArgs) -> Result<()> {
    if a.gpio_value.is_none() && a.can.is_none() {
        bail!("nothing to watch: give --gpio-value and/or --can");
    }
    let listener = a.can.as_deref().map(|i| CanListener::open(i, a.base_id)).transpose()?;
    let mut rx = Receiver::new(a.base_id, RECEIVER_TIMEOUT_MS);
    let ms = |ns: u64| ns as f64 * 1e-6;
    // Wait for "may run" on everything watched.
    let t_wait = kernel_monotonic_ns();
    let (mut gpio_run, mut can_run) = (a.gpio_value.is_none(), listener.is_none());
    let mut wave = WaveWatch::new(a.hold_ms, t_wait);
    while !(gpio_run && can_run) {
        let now = kernel_monotonic_ns();
        if ms(now - t_wait) > a.ready_timeout_s * 1000.0 {
            bail!("the outputs never showed RUN within {} s (gpio {gpio_run}, can {can_run})", a.ready_timeout_s);
        }
        if let Some(p) = &a.gpio_value {
            let high = read_value(p)?;
            wave.sample(high, now);
            if high {
                gpio_run = true;
            } else if !a.dynamic {
                gpio_run = false;
            }
        }
        if let Some(l) = &listener {
            if let Some(Received::Data { id, data, len, arrival_ns }) = l.recv(Duration::from_millis(1))?
                && let Ok(Some(m)) = rx.feed(id, &data[..len], arrival_ns)
            {
                can_run = m.state != WireState::Stop;
            }
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let mut watch = a.fault_seen.clone().map(Watch::open).transpose()?;
    if let Some(w) = &mut watch
        && w.shows()
    {
        bail!("--fault-seen {:?} already shows before the fault: it cannot time it", a.fault_seen);
    }
    let t0 = kernel_monotonic_ns();
    let injected = inject(&a)?;
    let mut seen_ns: Option<u64> = None;
    let (mut gpio_ms, mut can_ms, mut can_how, mut can_reason) = (None, None, None, None);
    let mut low_since: Option<u64> = None;
    // The wave's edges keep being followed across the fault: a stop is timed from its last edge.
    loop {
        let now = kernel_monotonic_ns();
        if ms(now - t0) > a.timeout_ms {
            break;
        }
        if let (Some(w), None) = (&mut watch, seen_ns)
            && w.shows()
        {
            seen_ns = Some(now);
        }
        if let (Some(p), None) = (&a.gpio_value, gpio_ms) {
            let high = read_value(p)?;
            if a.dynamic {
                if let Some(last_edge) = wave.sample(high, now) {
                    // The wave stopped: STOP from its last edge (the relay's own hold time comes on top).
                    gpio_ms = Some(ms(last_edge.max(t0) - t0));
                }
            } else if high {
                low_since = None;
            } else {
                let since = *low_since.get_or_insert(now);
                gpio_ms = Some(ms(since.saturating_sub(t0)));
            }
        }
        if let (Some(l), None) = (&listener, can_ms) {
            // The kernel's arrival stamp: the STOP's time on the bus, not when this loop read it.
            if let Some(Received::Data { id, data, len, arrival_ns }) = l.recv(Duration::from_millis(1))? {
                if let Ok(Some(m)) = rx.feed(id, &data[..len], arrival_ns)
                    && m.state == WireState::Stop
                {
                    can_ms = Some(ms(arrival_ns.saturating_sub(t0)));
                    can_how = Some("stop_message".to_string());
                    can_reason = Some(m.reason.name().to_string());
                }
            }
            let now = kernel_monotonic_ns();
            if can_ms.is_none() && rx.check_timeout(t0, now).is_err() {
                can_ms = Some(ms(now - t0));
                can_how = Some("receiver_timeout".to_string());
            }
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
        if (a.gpio_value.is_none() || gpio_ms.is_some())
            && (listener.is_none() || can_ms.is_some())
            && (a.fault_seen.is_none() || seen_ns.is_some())
        {
            break;
        }
    }
    let fault_seen_ms = seen_ns.map(|t| ms(t - t0));
    if a.fault_seen.is_some() {
        // From the fault showing on; a STOP that came before it (an output faster than the file
        // system's view) counts as 0. A fault that never showed leaves nothing timed.
        let rebase = |v: Option<f64>| Some((v? - fault_seen_ms?).max(0.0));
        (gpio_ms, can_ms) = (rebase(gpio_ms), rebase(can_ms));
    }
    if let Injected::Command(mut child) = injected {
        let _ = child.wait();
    }
    let fault = match (a.signal, a.pid) {
        (Some(sig), Some(pid)) => format!("SIG{} to {pid}", sig.name),
        _ => a.fault.unwrap_or_default(),
    };
    let r = Reaction { fault, fault_seen_ms, gpio_ms, can_ms, can_how, can_reason };
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        eprintln!("{r:?}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{FaultSeen, Injected, MeasureArgs, Watch, WaveWatch, inject, parse_seen, parse_signal};
    use std::os::unix::process::ExitStatusExt;

    fn args(signal: &str, pid: i32) -> MeasureArgs {
        MeasureArgs {
            fault: None,
            signal: Some(parse_signal(signal).unwrap()),
            pid: Some(pid),
            fault_seen: None,
            gpio_value: None,
            dynamic: false,
            hold_ms: 250.0,
            can: None,
            base_id: 0x1A0,
            ready_timeout_s: 1.0,
            timeout_ms: 100.0,
            json: false,
        }
    }

    #[test]
    fn wave_stats_count_edges_and_the_longest_gap() {
        // A 10 Hz wave sampled every ms for 1 s, then held high for 300 ms.
        let wave = (0..1300u64).map(|t| (t * MS, if t < 1000 { (t / 50) % 2 == 0 } else { true }));
        let st = super::wave_stats(wave);
        assert_eq!(st.samples, 1300);
        assert_eq!(st.edges, 20, "{st:?}");
        assert!((st.hz - 20.0 / 2.0 / 1.299).abs() < 1e-6, "{st:?}");
        assert!((st.max_gap_ms - 299.0).abs() < 1e-9, "from the last edge (1000 ms) to the end: {st:?}");
        assert!((st.max_sample_gap_ms - 1.0).abs() < 1e-9);
        assert_eq!(super::wave_stats([]).edges, 0);
    }

    #[test]
    fn fault_markers_are_a_path_that_goes_or_a_file_that_reads_a_text() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("operstate");
        std::fs::write(&f, "unknown\n").unwrap();
        let reads = parse_seen(&format!("{}=down", f.display())).unwrap();
        assert_eq!(reads, FaultSeen::Reads(f.clone(), "down".into()));
        let mut reads = Watch::open(reads).unwrap();
        assert!(!reads.shows());
        std::fs::write(&f, "down\n").unwrap();
        assert!(reads.shows());
        let mut gone = Watch::open(parse_seen(&f.display().to_string()).unwrap()).unwrap();
        assert!(!gone.shows());
        std::fs::remove_file(&f).unwrap();
        assert!(gone.shows());
        assert!(parse_seen("relative/path").unwrap_err().contains("absolute"));
        assert_eq!(parse_seen("kmsg:vivid-000: disconnect").unwrap(), FaultSeen::Kmsg("vivid-000: disconnect".into()));
        assert!(parse_seen("kmsg:").is_err());
    }

    #[test]
    fn a_signal_fault_is_delivered_to_the_process_itself() {
        let mut child = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        assert!(matches!(inject(&args("KILL", child.id() as i32)).unwrap(), Injected::Signalled));
        assert_eq!(child.wait().unwrap().signal(), Some(libc::SIGKILL));
    }

    #[test]
    fn a_signal_to_no_process_or_a_group_is_an_error() {
        let e = inject(&args("TERM", 0)).err().unwrap().to_string();
        assert!(e.contains("--pid 0"), "{e}");
        // Far above any pid_max: no such process.
        let e = inject(&args("TERM", 999_999_999)).err().unwrap().to_string();
        assert!(e.contains("SIGTERM to process 999999999"), "{e}");
    }

    #[test]
    fn signals_are_named_with_or_without_sig_and_unknown_ones_are_refused() {
        assert_eq!(parse_signal("KILL").unwrap().number, libc::SIGKILL);
        assert_eq!(parse_signal("sigstop").unwrap().number, libc::SIGSTOP);
        let e = parse_signal("HUP").unwrap_err();
        assert!(e.contains("'HUP'") && e.contains("KILL"), "{e}");
    }

    const MS: u64 = 1_000_000;

    /// Samples a 10 Hz wave every ms up to `until_ms`, frozen at `freeze` from `stop_ms` on.
    fn watch(stop_ms: u64, freeze: Option<bool>, until_ms: u64) -> Option<u64> {
        let mut w = WaveWatch::new(250.0, 0);
        for t in 0..until_ms {
            let running = (t / 50) % 2 == 0;
            let v = if t >= stop_ms { freeze.unwrap_or(running) } else { running };
            if let Some(edge) = w.sample(v, t * MS) {
                return Some(edge / MS);
            }
        }
        None
    }

    #[test]
    fn a_running_wave_is_not_stopped() {
        assert_eq!(watch(u64::MAX, None, 2000), None);
    }

    #[test]
    fn a_wave_frozen_high_is_stopped_from_its_last_edge() {
        // A hung process: the line stays where it was (high, the run level).
        assert_eq!(watch(1010, Some(true), 2000), Some(1000));
    }

    #[test]
    fn a_wave_frozen_low_is_stopped_from_its_last_edge() {
        assert_eq!(watch(1060, Some(false), 2000), Some(1050));
    }
}
