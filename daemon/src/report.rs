//! The demo's HTML report: a top-down view of the fused 3D skeleton with the cameras, and per
//! camera the detections beside the fused skeleton reprojected, as inline SVG so the page is one
//! self-contained file a technician can open anywhere.

use std::fmt::Write as _;

use calibration::Rig;
use nalgebra::Point3;

use crate::eval::real::{Recording, Track};
use crate::skeleton::{BONES, NUM_JOINTS};

/// Figures shown in the report's table: (label, value).
pub type Figures = Vec<(String, String)>;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Top-down (X right, Y up) view of every `step`-th pose of `track` and the camera centres.
pub fn top_down_svg(rig: &Rig, track: &Track, step: usize) -> String {
    let mut pts: Vec<[f64; 2]> = rig.cameras.iter().map(|c| [c.centre_world().x, c.centre_world().y]).collect();
    pts.extend(track.iter().flatten().flatten().map(|p| [p[0], p[1]]));
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &pts {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.5) * 1.1;
    let (size, pad) = (480.0, 20.0);
    let map = |x: f64, y: f64| (pad + (x - lo[0]) / span * size, pad + size - (y - lo[1]) / span * size);
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{w}" viewBox="0 0 {w} {w}"><rect width="100%" height="100%" fill="#fafafa"/>"##,
        w = size + 2.0 * pad
    );
    let n = track.len().max(1);
    for (f, pose) in track.iter().enumerate().step_by(step.max(1)) {
        let shade = 40 + (180 * f / n);
        for (a, b) in BONES {
            if let (Some(p), Some(q)) = (pose[a.index()], pose[b.index()]) {
                let (x1, y1) = map(p[0], p[1]);
                let (x2, y2) = map(q[0], q[1]);
                let _ = write!(
                    s,
                    r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="rgb({shade},{shade},230)" stroke-width="1.5"/>"#
                );
            }
        }
    }
    for c in &rig.cameras {
        let o = c.centre_world();
        let (x, y) = map(o.x, o.y);
        let _ = write!(
            s,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="5" fill="crimson"/><text x="{:.1}" y="{:.1}" font-size="12" font-family="sans-serif">{}</text>"#,
            x + 7.0,
            y - 7.0,
            esc(&c.name)
        );
    }
    let (x0, y0) = map(lo[0], lo[1]);
    let (x1, _) = map(lo[0] + 1.0, lo[1]);
    let _ = write!(
        s,
        r#"<line x1="{x0:.1}" y1="{y0:.1}" x2="{x1:.1}" y2="{y0:.1}" stroke="black" stroke-width="2"/><text x="{x0:.1}" y="{:.1}" font-size="11" font-family="sans-serif">1 m</text></svg>"#,
        y0 - 4.0
    );
    s
}

/// One camera's image plane at one frame: detections (dots, larger for more confident) and the
/// fused skeleton reprojected (lines).
pub fn camera_svg(rig: &Rig, rec: &Recording, k: usize, frame: usize, track: &Track) -> String {
    let (cam_idx, _) = &rec.cameras[k];
    let cam = &rig.cameras[*cam_idx];
    let scale = 320.0 / cam.width_px as f64;
    let (w, h) = (cam.width_px as f64 * scale, cam.height_px as f64 * scale);
    let mut s = String::new();
    let _ = write!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}"><rect width="100%" height="100%" fill="#222"/>"##
    );
    let proj: [Option<(f64, f64)>; NUM_JOINTS] = track
        .get(frame)
        .map(|p| p.map(|j| j.and_then(|q| cam.project(&Point3::from(q))).map(|q| (q.x * scale, q.y * scale))))
        .unwrap_or([None; NUM_JOINTS]);
    for (a, b) in BONES {
        if let (Some(p), Some(q)) = (proj[a.index()], proj[b.index()]) {
            let _ = write!(
                s,
                r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#4fc3f7" stroke-width="2"/>"##,
                p.0, p.1, q.0, q.1
            );
        }
    }
    if let Some(pose) = rec.poses.get(frame).map(|f| &f[k]) {
        for kp in pose.iter().flatten() {
            let _ = write!(
                s,
                r##"<circle cx="{:.1}" cy="{:.1}" r="{:.1}" fill="#ffb300"/>"##,
                kp.x_px * scale,
                kp.y_px * scale,
                1.5 + 2.5 * kp.confidence
            );
        }
    }
    let _ = write!(
        s,
        r#"<text x="6" y="16" fill="white" font-size="13" font-family="sans-serif">{} frame {}</text></svg>"#,
        esc(&cam.name),
        rec.frame_numbers.get(frame).copied().unwrap_or(0)
    );
    s
}

/// The whole page.
pub fn html(title: &str, figures: &Figures, top_down: &str, cameras: &[String]) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t}</title><style>body{{font-family:sans-serif;margin:2em;max-width:1400px}}td,th{{padding:2px 10px;text-align:left}}svg{{margin:4px}}</style></head><body><h1>{t}</h1>",
        t = esc(title)
    );
    s.push_str(
        "<p>hrc-guard is an additional protective layer, not a certified safety device.</p><h2>Figures</h2><table>",
    );
    for (k, v) in figures {
        let _ = write!(s, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(v));
    }
    s.push_str("</table><h2>Fused 3D pose, top-down (every 10th frame, darker = earlier; red = cameras)</h2>");
    s.push_str(top_down);
    s.push_str(
        "<h2>Per camera: detections (amber, size = confidence) and the fused skeleton reprojected (blue)</h2><div>",
    );
    for c in cameras {
        s.push_str(c);
    }
    s.push_str("</div></body></html>\n");
    s
}
