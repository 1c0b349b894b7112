//! Prometheus text metrics on localhost: one plain HTTP/1.0 response per connection, whatever
//! the request path. Served from its own thread; it only reads the shared atomics.

use std::fmt::Write as _;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::Duration;

use super::shared::Shared;

/// The metrics text now.
pub fn render(shared: &Shared, start_ns: u64) -> String {
    let mut s = String::with_capacity(2048);
    let now = hal::clock::kernel_monotonic_ns();
    let secs = (now.saturating_sub(start_ns) as f64 * 1e-9).max(1e-9);
    let out = shared.output.load();
    let _ = writeln!(s, "# TYPE hrc_output_state gauge\nhrc_output_state {}", out.state as u8);
    let _ = writeln!(s, "# TYPE hrc_output_reason gauge\nhrc_output_reason {}", out.reason as u8);
    let _ = writeln!(
        s,
        "# TYPE hrc_output_changes_total counter\nhrc_output_changes_total {}",
        shared.output_changes.load(Relaxed)
    );
    let _ = writeln!(
        s,
        "# TYPE hrc_output_errors_total counter\nhrc_output_errors_total {}",
        shared.output_errors.load(Relaxed)
    );
    let _ = writeln!(
        s,
        "# TYPE hrc_supervisor_faults_total counter\nhrc_supervisor_faults_total {}",
        shared.supervisor_faults.load(Relaxed)
    );
    for (name, v) in [
        ("hrc_incidents_written_total", &shared.incidents_written),
        ("hrc_incident_errors_total", &shared.incident_errors),
        ("hrc_incidents_skipped_total", &shared.incidents_skipped),
    ] {
        let _ = writeln!(s, "# TYPE {name} counter\n{name} {}", v.load(Relaxed));
    }
    let _ = writeln!(s, "# TYPE hrc_frame_sets_total counter\nhrc_frame_sets_total {}", shared.sets.load(Relaxed));
    let _ = writeln!(
        s,
        "# TYPE hrc_frame_set_skew_seconds gauge\nhrc_frame_set_skew_seconds {}",
        shared.last_skew_us.load(Relaxed) as f64 * 1e-6
    );
    let _ = writeln!(s, "# TYPE hrc_persons_tracked gauge\nhrc_persons_tracked {}", shared.persons.load(Relaxed));
    let _ = writeln!(s, "# TYPE hrc_person_doubts gauge\nhrc_person_doubts {}", shared.doubts.load(Relaxed));
    let _ = writeln!(s, "# TYPE hrc_stage_seconds gauge");
    for (stage, v) in [("pose2d", &shared.pose2d_us), ("fusion", &shared.fusion_us), ("engine", &shared.engine_us)] {
        let _ = writeln!(s, "hrc_stage_seconds{{stage=\"{stage}\"}} {}", v.load(Relaxed) as f64 * 1e-6);
    }
    let _ = writeln!(
        s,
        "# TYPE hrc_frame_to_output_seconds gauge\nhrc_frame_to_output_seconds {}",
        shared.last_change_latency_us.load(Relaxed) as f64 * 1e-6
    );
    let _ = writeln!(s, "# TYPE hrc_camera_frames_total counter");
    for c in &shared.cameras {
        let _ = writeln!(s, "hrc_camera_frames_total{{camera=\"{}\"}} {}", c.name, c.frames.load(Relaxed));
    }
    let _ = writeln!(s, "# TYPE hrc_camera_fps gauge");
    for c in &shared.cameras {
        let _ = writeln!(s, "hrc_camera_fps{{camera=\"{}\"}} {:.2}", c.name, c.frames.load(Relaxed) as f64 / secs);
    }
    let _ = writeln!(s, "# TYPE hrc_camera_dropped_total counter");
    for c in &shared.cameras {
        let _ = writeln!(s, "hrc_camera_dropped_total{{camera=\"{}\"}} {}", c.name, c.dropped.load(Relaxed));
    }
    let _ = writeln!(s, "# TYPE hrc_camera_future_stamps_total counter");
    for c in &shared.cameras {
        let _ =
            writeln!(s, "hrc_camera_future_stamps_total{{camera=\"{}\"}} {}", c.name, c.future_stamps.load(Relaxed));
    }
    let _ = writeln!(s, "# TYPE hrc_camera_connected gauge");
    for c in &shared.cameras {
        let _ = writeln!(s, "hrc_camera_connected{{camera=\"{}\"}} {}", c.name, u8::from(c.connected.load(Relaxed)));
    }
    let _ = writeln!(s, "# TYPE hrc_camera_opens_total counter");
    for c in &shared.cameras {
        let _ = writeln!(s, "hrc_camera_opens_total{{camera=\"{}\"}} {}", c.name, c.opens.load(Relaxed));
    }
    // What the kernel frees after a SIGKILL before it releases the GPIO lines (appliance::memory).
    if let Some(m) = super::memory::Footprint::now() {
        let _ = writeln!(s, "# TYPE hrc_memory_anonymous_bytes gauge\nhrc_memory_anonymous_bytes {}", m.anonymous);
        let _ = writeln!(s, "# TYPE hrc_memory_anon_huge_bytes gauge\nhrc_memory_anon_huge_bytes {}", m.anon_huge);
    }
    s
}

/// Serves metrics on `listener` until the process ends.
pub fn serve(listener: TcpListener, shared: Arc<Shared>, start_ns: u64) {
    for stream in listener.incoming() {
        let Ok(mut stream) = stream else { continue };
        let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
        let mut req = [0u8; 1024];
        let _ = stream.read(&mut req);
        let body = render(&shared, start_ns);
        let _ = write!(
            stream,
            "HTTP/1.0 200 OK\r\nContent-Type: text/plain; version=0.0.4\r\nContent-Length: {}\r\n\r\n{body}",
            body.len()
        );
    }
}
