//! `hrc-guard detect --max-persons N`: every person per frame (the multi-person 2D stage,
//! [`crate::pose2d::multi`]), printed per frame and optionally written as OpenPose JSON with several
//! people per file, so that `eval fusion --detections openpose:<dir> --hide-identities` tracks them
//! the way it tracks OpenPose's own raw detections.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};

use super::detect::{DetectArgs, Source, joints_json, load_config, thread_cpu_ns};
use crate::io::openpose::OpenPoseSkeleton;
use crate::pose2d::{MultiPoseEstimator, Person};

/// One file in OpenPose's format (BODY_25B layout: keypoints the 15 joints do not use are zeros,
/// i.e. "not found").
pub fn openpose_json(persons: &[Person]) -> serde_json::Value {
    let map = OpenPoseSkeleton::Body25B.map();
    let people: Vec<serde_json::Value> = persons
        .iter()
        .map(|p| {
            let mut k = [0.0f64; 75];
            for (j, &o) in map.iter().enumerate() {
                let kp = p.joints[j];
                // A zero confidence means "not found" in OpenPose; keep a found joint found.
                k[3 * o] = (kp.x_px * 1000.0).round() / 1000.0;
                k[3 * o + 1] = (kp.y_px * 1000.0).round() / 1000.0;
                k[3 * o + 2] = ((kp.confidence * 10000.0).round() / 10000.0).max(1e-4);
            }
            serde_json::json!({"person_id": [-1], "pose_keypoints_2d": k.to_vec()})
        })
        .collect();
    serde_json::json!({"version": 1.3, "people": people})
}

/// Runs `detect` in multi-person mode.
pub fn run(a: DetectArgs) -> Result<()> {
    let mut cfg = load_config(a.config.as_ref())?;
    if let Some(n) = a.max_persons {
        cfg.max_persons = n;
    }
    if let Some(n) = a.detect_every {
        cfg.detect_every_frames = n;
    }
    if let Some(n) = a.max_landmark_runs {
        cfg.max_landmark_runs = n;
    }
    cfg.validate().map_err(|e| anyhow::anyhow!("--max-persons/--detect-every/--max-landmark-runs: {e}"))?;
    let mut source = Source::open(a.video.as_ref(), a.images.as_ref())?;
    let src_path = a.video.as_ref().or(a.images.as_ref()).context("give --video or --images")?;
    let stem = src_path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "camera".into());
    let out_dir = match &a.openpose_out {
        Some(d) => {
            let dir = d.join(format!("{stem}_json"));
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            Some(dir)
        }
        None => None,
    };
    let mut est = MultiPoseEstimator::for_camera(&cfg, a.camera_index).context("starting the 2D pose stage")?;
    let mut frame = source.new_frame();
    let bar = crate::eval::progress(source.len_hint().unwrap_or(0), "2D pose (multi-person)");
    let (mut frames, mut ms, mut cpu_ms) = (Vec::new(), Vec::new(), Vec::new());
    let mut histogram = vec![0u64; cfg.max_persons + 1];
    while a.max_frames.is_none_or(|m| (frames.len() as u64) < m) && source.read_into(&mut frame)? {
        let t = Instant::now();
        let c0 = thread_cpu_ns();
        est.estimate(&frame).with_context(|| format!("{}: frame {}", src_path.display(), frame.image().sequence()))?;
        let persons = est.persons();
        ms.push(t.elapsed().as_secs_f64() * 1000.0);
        if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
            cpu_ms.push((b.saturating_sub(a)) as f64 * 1e-6);
        }
        histogram[persons.len()] += 1;
        bar.inc(1);
        if let Some(dir) = &out_dir {
            write_file(&dir.join(format!("{stem}.{:04}.json", frame.image().sequence())), persons)?;
        }
        if !a.json {
            let noses: Vec<String> =
                persons.iter().map(|p| format!("({:.0}, {:.0})", p.joints[0].x_px, p.joints[0].y_px)).collect();
            println!(
                "frame {:4}: {} person(s){} nose {}",
                frame.image().sequence(),
                persons.len(),
                if est.dropped() > 0 { format!(", {} dropped", est.dropped()) } else { String::new() },
                noses.join(" ")
            );
        }
        let people: Vec<serde_json::Value> = persons.iter().map(|p| joints_json(Some(p))).collect();
        frames.push(serde_json::json!({
            "index": frame.image().sequence(),
            "persons": people,
            "dropped": est.dropped(),
            "deferred": est.deferred(),
        }));
    }
    bar.finish_and_clear();
    let c = est.counters();
    tracing::info!(
        "{} frames, {} detector runs, {} landmark runs ({} on tracked persons), {} deferred by the cap, {} persons reported (most {} in a frame), {} dropped over the maximum; pose2d {:.1} ms per frame (mean)",
        c.frames,
        c.detector_runs,
        c.landmark_runs,
        c.tracked_runs,
        c.deferred,
        c.persons,
        c.max_persons_in_frame,
        c.dropped,
        crate::eval::mean(&ms)
    );
    if a.json {
        let doc = serde_json::json!({
            "source": src_path.display().to_string(),
            "mode": "multi_person",
            "max_persons": cfg.max_persons,
            "detect_every_frames": cfg.detect_every_frames,
            "max_landmark_runs": cfg.max_landmark_runs,
            "camera_index": a.camera_index,
            "width": frame.image().width(),
            "height": frame.image().height(),
            "joint_names": crate::skeleton::Joint::ALL.iter().map(|j| j.name()).collect::<Vec<_>>(),
            "detector_runs": c.detector_runs,
            "landmark_runs": c.landmark_runs,
            "tracked_landmark_runs": c.tracked_runs,
            "deferred": c.deferred,
            "persons_reported": c.persons,
            "max_persons_in_frame": c.max_persons_in_frame,
            "frames_by_person_count": histogram,
            "merged": c.merged,
            "lost": c.lost,
            "dropped": c.dropped,
            "openpose_out": out_dir.as_ref().map(|d| d.display().to_string()),
            "pose2d_ms_mean": crate::eval::num(crate::eval::mean(&ms)),
            "pose2d_ms_median": crate::eval::num(crate::eval::median(&ms)),
            "pose2d_thread_cpu_ms_median": crate::eval::num(crate::eval::median(&cpu_ms)),
            "frames": frames,
        });
        println!("{}", serde_json::to_string(&doc)?);
    }
    Ok(())
}

fn write_file(path: &Path, persons: &[Person]) -> Result<()> {
    let text = serde_json::to_string(&openpose_json(persons))?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
