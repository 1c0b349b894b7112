//! 2D pose per camera: MediaPipe BlazePose (0.10.14's pose_detection and pose_landmark_full models,
//! converted to ONNX by scripts/provision-models) on ONNX Runtime, with MediaPipe's CPU graph
//! around them re-implemented here: letterboxed detector input, anchor decoding and weighted NMS
//! ([`detector`]), detection -> rotated ROI ([`roi`]), the warped crop ([`warp`]), the landmark model
//! with heatmap refinement and projection back to the image ([`landmarks`]), and the 33 -> 15 joint
//! mapping ([`joints`]). In tracking mode the next frame's ROI comes from this frame's auxiliary
//! landmarks and the detector runs only when tracking is lost.
//!
//! One [`PoseEstimator`] per camera: it owns its two sessions and every buffer, allocated at
//! start-up. A frame's result is 15 joints with confidences, or no person.

pub mod anchors;
pub mod detector;
pub mod frame_check;
pub mod joints;
pub mod landmarks;
pub mod multi;
pub mod roi;
pub mod runtime;
pub mod videos;
pub mod warp;

use std::path::PathBuf;

use hal::frame::Image;
use ort::session::Session;
use ort::value::TensorRef;

pub use multi::{MultiCounters, MultiPoseEstimator};
pub use runtime::{Pose2dConfig, Pose2dError};

use crate::skeleton::{Keypoint2D, NUM_JOINTS};
use anchors::{DETECTOR_INPUT_PX, NUM_ANCHORS};
use detector::{BOX_VALUES, Detection, DetectionDecoder, DetectorParams};
use landmarks::{HEATMAP_PX, LANDMARK_INPUT_PX, LANDMARK_VALUES, Landmark, MODEL_LANDMARKS, RefineParams};
use roi::Roi;
use warp::{Border, RectPx};

/// How the estimator finds the person's ROI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// From the previous frame's landmarks; the detector only when tracking is lost.
    Tracking,
    /// The detector on every frame (MediaPipe's static_image_mode).
    Static,
}

/// One person found in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Person {
    /// The 15 joints (DESIGN.md order), image pixels, confidence = landmark visibility.
    pub joints: [Keypoint2D; NUM_JOINTS],
    /// The landmark model's presence score for the person in the crop, [0, 1].
    pub presence: f32,
    /// The ROI the landmarks came from.
    pub roi: Roi,
    /// The detection score when the detector gave the ROI; `None` when it was tracked.
    pub detection_score: Option<f32>,
}

impl Person {
    /// The joints as the fusion's 2D pose type.
    pub fn pose2d(&self) -> crate::skeleton::Pose2D {
        self.joints.map(Some)
    }
}

/// Counters of what the estimator did, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frames processed.
    pub frames: u64,
    /// Detector runs.
    pub detector_runs: u64,
    /// Landmark model runs.
    pub landmark_runs: u64,
    /// Frames with no person.
    pub no_person: u64,
}

/// BlazePose on one camera's frames.
pub struct PoseEstimator {
    detector: Session,
    landmark: Session,
    detector_path: PathBuf,
    landmark_path: PathBuf,
    anchors: Vec<[f32; 2]>,
    decoder: DetectionDecoder,
    detections: Vec<Detection>,
    detector_input: Vec<f32>,
    landmark_input: Vec<f32>,
    landmarks: [Landmark; MODEL_LANDMARKS],
    tracked: Option<Roi>,
    min_tracking_score: f32,
    refine: RefineParams,
    counters: Counters,
}

impl std::fmt::Debug for PoseEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseEstimator")
            .field("detector", &self.detector_path)
            .field("landmark", &self.landmark_path)
            .field("tracked", &self.tracked)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

/// Finds the output whose element count is `n` (the models' outputs differ in size).
fn output_by_len<'a>(
    outputs: &'a ort::session::SessionOutputs<'_>,
    n: usize,
    model: &'static str,
) -> Result<&'a [f32], Pose2dError> {
    for i in 0..outputs.len() {
        if let Ok((_, data)) = outputs[i].try_extract_tensor::<f32>()
            && data.len() == n
        {
            return Ok(data);
        }
    }
    Err(Pose2dError::Inference { model, detail: format!("no output with {n} values") })
}

fn inference(model: &'static str) -> impl Fn(ort::Error) -> Pose2dError {
    move |e| Pose2dError::Inference { model, detail: e.to_string() }
}

impl PoseEstimator {
    /// Loads ONNX Runtime (once per process) and both models as configured, and checks the models
    /// on a blank input so that a wrong file fails here, not on the first camera frame.
    pub fn new(cfg: &Pose2dConfig) -> Result<PoseEstimator, Pose2dError> {
        cfg.validate().map_err(|detail| Pose2dError::Config { path: PathBuf::from("<pose2d config>"), detail })?;
        // Models first: a missing file is the likelier fault and needs no library to report.
        let (dir, origin) = cfg.models_dir();
        for f in [runtime::DETECTOR_FILE, runtime::LANDMARK_FILE] {
            if !dir.join(f).is_file() {
                return Err(Pose2dError::ModelMissing { path: dir.join(f), origin });
            }
        }
        let env = runtime::environment(cfg)?;
        let (detector, detector_path) = runtime::open_session(&env, cfg, runtime::DETECTOR_FILE)?;
        let (landmark, landmark_path) = runtime::open_session(&env, cfg, runtime::LANDMARK_FILE)?;
        if landmark.outputs().len() > 3 {
            // ONNX Runtime runs every output's layers; the segmentation mask is half the model's time.
            tracing::warn!(
                "{}: the landmark model still has its {} outputs (segmentation mask included, about twice the time a frame); run scripts/provision-models to drop the unused ones",
                landmark_path.display(),
                landmark.outputs().len()
            );
        }
        let mut est = PoseEstimator {
            detector,
            landmark,
            detector_path,
            landmark_path,
            anchors: anchors::ssd_anchors(),
            decoder: DetectionDecoder::new(DetectorParams { min_score: cfg.min_detection_score, ..Default::default() }),
            detections: Vec::with_capacity(16),
            detector_input: vec![0.0; DETECTOR_INPUT_PX * DETECTOR_INPUT_PX * 3],
            landmark_input: vec![0.0; LANDMARK_INPUT_PX * LANDMARK_INPUT_PX * 3],
            landmarks: [Landmark::default(); MODEL_LANDMARKS],
            tracked: None,
            min_tracking_score: cfg.min_tracking_score,
            refine: RefineParams { kernel: cfg.refine_kernel, ..Default::default() },
            counters: Counters::default(),
        };
        est.self_check()?;
        Ok(est)
    }

    fn self_check(&mut self) -> Result<(), Pose2dError> {
        let wrong =
            |path: &PathBuf, e: Pose2dError| Pose2dError::ModelLoad { path: path.clone(), detail: e.to_string() };
        self.run_detector().map_err(|e| wrong(&self.detector_path, e))?;
        self.run_landmarks(&Roi { x_centre: 0.5, y_centre: 0.5, width: 1.0, height: 1.0, rotation: 0.0 })
            .map_err(|e| wrong(&self.landmark_path, e))?;
        self.detections.clear();
        self.counters = Counters::default();
        Ok(())
    }

    /// Forgets the tracked ROI (the next frame runs the detector).
    pub fn reset(&mut self) {
        self.tracked = None;
    }

    /// What the estimator did so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The last frame's 33 body landmarks (normalised image coordinates).
    pub fn landmarks(&self) -> &[Landmark] {
        &self.landmarks[..landmarks::BODY_LANDMARKS]
    }

    /// The detections of the last detector run, best first, normalised to the letterboxed input.
    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    /// The person in `frame` (an RGB [`hal::frame::Frame`] or a YUV [`hal::frame::Yuv420Frame`]),
    /// or `None`.
    pub fn estimate<'a>(&mut self, frame: impl Into<Image<'a>>, mode: Mode) -> Result<Option<Person>, Pose2dError> {
        let frame = frame.into();
        self.counters.frames += 1;
        if mode == Mode::Tracking
            && let Some(roi) = self.tracked
        {
            if let Some(person) = self.landmarks_at(frame, roi, None)? {
                return Ok(Some(person));
            }
            // Tracking lost: look for the person on this same frame rather than lose a frame.
        }
        self.tracked = None;
        let result = self.detect_then_landmarks(frame)?;
        if result.is_none() {
            self.counters.no_person += 1;
        }
        Ok(result)
    }

    fn detect_then_landmarks(&mut self, frame: Image<'_>) -> Result<Option<Person>, Pose2dError> {
        let (w, h) = (frame.width() as f32, frame.height() as f32);
        let side = w.max(h);
        warp::warp_rect(
            frame,
            RectPx { cx: 0.5 * w, cy: 0.5 * h, w: side, h: side, rotation: 0.0 },
            &mut self.detector_input,
            DETECTOR_INPUT_PX,
            DETECTOR_INPUT_PX,
            Border::Zero,
            1.0 / 127.5,
            -1.0,
        );
        self.run_detector()?;
        let Some(best) = self.detections.first().copied() else { return Ok(None) };
        let pad = [(side - w) / side / 2.0, (side - h) / side / 2.0];
        let centre = detector::remove_letterbox(best.keypoints[0], pad);
        let scale = detector::remove_letterbox(best.keypoints[1], pad);
        let roi = Roi::from_alignment_points(centre, scale, frame.width(), frame.height());
        if !roi.is_usable() {
            return Ok(None);
        }
        self.landmarks_at(frame, roi, Some(best.score))
    }

    fn run_detector(&mut self) -> Result<(), Pose2dError> {
        self.counters.detector_runs += 1;
        let input =
            TensorRef::from_array_view(([1usize, DETECTOR_INPUT_PX, DETECTOR_INPUT_PX, 3], &self.detector_input[..]))
                .map_err(inference("pose_detection"))?;
        let outputs = self.detector.run(ort::inputs![input]).map_err(inference("pose_detection"))?;
        let boxes = output_by_len(&outputs, NUM_ANCHORS * BOX_VALUES, "pose_detection")?;
        let scores = output_by_len(&outputs, NUM_ANCHORS, "pose_detection")?;
        self.decoder.decode(boxes, scores, &self.anchors, &mut self.detections);
        Ok(())
    }

    /// Runs the landmark model on `roi`; returns the presence score (the landmarks are in
    /// `self.landmarks`).
    fn run_landmarks(&mut self, roi: &Roi) -> Result<f32, Pose2dError> {
        self.counters.landmark_runs += 1;
        let input =
            TensorRef::from_array_view(([1usize, LANDMARK_INPUT_PX, LANDMARK_INPUT_PX, 3], &self.landmark_input[..]))
                .map_err(inference("pose_landmark_full"))?;
        let outputs = self.landmark.run(ort::inputs![input]).map_err(inference("pose_landmark_full"))?;
        let raw = output_by_len(&outputs, MODEL_LANDMARKS * LANDMARK_VALUES, "pose_landmark_full")?;
        let heatmap = output_by_len(&outputs, HEATMAP_PX * HEATMAP_PX * MODEL_LANDMARKS, "pose_landmark_full")?;
        let flag = output_by_len(&outputs, 1, "pose_landmark_full")?[0];
        landmarks::decode(raw, Some(heatmap), roi, self.refine, &mut self.landmarks);
        Ok(flag)
    }

    fn landmarks_at(
        &mut self,
        frame: Image<'_>,
        roi: Roi,
        detection_score: Option<f32>,
    ) -> Result<Option<Person>, Pose2dError> {
        let [cx, cy, w, h] = roi.to_pixels(frame.width(), frame.height());
        warp::warp_rect(
            frame,
            RectPx { cx, cy, w, h, rotation: roi.rotation },
            &mut self.landmark_input,
            LANDMARK_INPUT_PX,
            LANDMARK_INPUT_PX,
            Border::Replicate,
            1.0 / 255.0,
            0.0,
        );
        let presence = self.run_landmarks(&roi)?;
        // A NaN presence (a broken model) counts as lost, too.
        if presence.is_nan() || presence < self.min_tracking_score {
            self.tracked = None;
            return Ok(None);
        }
        let next = Roi::from_alignment_points(
            [self.landmarks[landmarks::AUX_CENTRE].x, self.landmarks[landmarks::AUX_CENTRE].y],
            [self.landmarks[landmarks::AUX_SCALE].x, self.landmarks[landmarks::AUX_SCALE].y],
            frame.width(),
            frame.height(),
        );
        self.tracked = next.is_usable().then_some(next);
        Ok(Some(Person {
            joints: joints::to_joints(&self.landmarks, frame.width(), frame.height()),
            presence,
            roi,
            detection_score,
        }))
    }
}
