//! Video files as a frame source, decoded by the system `ffmpeg` (H.264, VP9 and whatever else the
//! installed build reads): `ffprobe` reads the stream's size and rate, then one `ffmpeg` child writes
//! raw frames on a pipe: packed RGB24 ([`VideoSource::open`]) or the decoder's own planar YUV 4:2:0
//! ([`VideoSource::open_as`] with [`Pixels::Yuv420`]: no colour conversion in ffmpeg, half the bytes
//! on the pipe, for a consumer that converts only the pixels it samples). A reader thread reads one frame ahead into a spare buffer, so ffmpeg
//! decodes the next frame while the caller works on this one (a pipe holds 64 KB, a 1080p frame is
//! 6 MB: without it decoding and the caller's work would take turns); the spare and the caller's
//! [`Frame`] buffer are swapped, not copied, and nothing is allocated per frame. A corrupt or
//! truncated file ends in an error that names the file and quotes ffmpeg, never in a silently short
//! recording.
//!
//! Used by pose2d (`detect --video`, `demo`) and reusable for calibration from a video
//! ([`VideoOptions::sample_every_s`] keeps one frame every N seconds).

use std::io::{ErrorKind, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdout, Command, Stdio};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::frame::{Frame, Yuv420Frame, YuvMatrix};

/// Why a video could not be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The file does not exist.
    #[error("{path}: video file not found")]
    NotFound {
        /// The file.
        path: PathBuf,
    },
    /// `ffmpeg` or `ffprobe` is not installed.
    #[error("`{tool}` not found: video input needs the system ffmpeg (Debian: apt-get install ffmpeg)")]
    ToolMissing {
        /// The program.
        tool: &'static str,
    },
    /// ffprobe found no readable video stream.
    #[error("{path}: not a readable video ({detail})")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What ffprobe said.
        detail: String,
    },
    /// Decoding stopped in the middle of a frame or ffmpeg reported an error.
    #[error("{path}: the video is corrupt or truncated after {frames_read} frames ({detail})")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Complete frames read before the fault.
        frames_read: u64,
        /// What ffmpeg said.
        detail: String,
    },
    /// The caller's frame buffer has another pixel layout than the source was opened for.
    #[error("{path}: the source delivers {opened:?} frames, the buffer is for {buffer:?}")]
    PixelLayout {
        /// The file.
        path: PathBuf,
        /// What the source was opened for.
        opened: Pixels,
        /// What the buffer holds.
        buffer: Pixels,
    },
    /// The caller's frame buffer has another size than the video.
    #[error("{path}: frame buffer is {got_w}x{got_h} but the video is {want_w}x{want_h}")]
    BufferSize {
        /// The file.
        path: PathBuf,
        /// Buffer width.
        got_w: u32,
        /// Buffer height.
        got_h: u32,
        /// Video width.
        want_w: u32,
        /// Video height.
        want_h: u32,
    },
    /// Starting or talking to the child process failed.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing.
        what: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// What ffprobe says about a video's first stream.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// Width of the decoded frames, px (after ffmpeg applies any rotation metadata).
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Frame rate, Hz.
    pub fps: f64,
    /// Codec name (`h264`, `vp9`, ...).
    pub codec: String,
    /// Frame count, when the container states it.
    pub frames: Option<u64>,
    /// The YUV -> RGB matrix ffmpeg uses for this stream (from its `color_space`; BT.601 when the
    /// stream does not say, as ffmpeg assumes).
    pub matrix: YuvMatrix,
}

/// The pixel layout a [`VideoSource`] delivers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pixels {
    /// Packed RGB24 into a [`Frame`] (ffmpeg converts every pixel).
    #[default]
    Rgb24,
    /// Planar YUV 4:2:0 into a [`Yuv420Frame`] (ffmpeg's `yuv420p`, what H.264/VP9 decode to).
    Yuv420,
}

/// A frame buffer a [`VideoSource`] decodes into: [`Frame`] or [`Yuv420Frame`].
pub trait VideoFrame {
    /// The layout this buffer holds.
    const PIXELS: Pixels;
    /// Width and height, px.
    fn size(&self) -> (u32, u32);
    /// The pixel bytes (swapped with the reader's spare buffer, never reallocated).
    fn bytes_mut(&mut self) -> &mut Vec<u8>;
    /// Sets the timestamp, the sequence number and (for YUV) the stream's matrix.
    fn stamp(&mut self, timestamp_ns: u64, sequence: u64, matrix: YuvMatrix);
}

impl VideoFrame for Frame {
    const PIXELS: Pixels = Pixels::Rgb24;
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    fn bytes_mut(&mut self) -> &mut Vec<u8> {
        &mut self.rgb
    }
    fn stamp(&mut self, timestamp_ns: u64, sequence: u64, _: YuvMatrix) {
        (self.timestamp_ns, self.sequence) = (timestamp_ns, sequence);
    }
}

impl VideoFrame for Yuv420Frame {
    const PIXELS: Pixels = Pixels::Yuv420;
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    fn bytes_mut(&mut self) -> &mut Vec<u8> {
        &mut self.data
    }
    fn stamp(&mut self, timestamp_ns: u64, sequence: u64, matrix: YuvMatrix) {
        (self.timestamp_ns, self.sequence, self.matrix) = (timestamp_ns, sequence, matrix);
    }
}

impl Pixels {
    fn frame_bytes(self, width: u32, height: u32) -> usize {
        match self {
            Pixels::Rgb24 => width as usize * height as usize * 3,
            Pixels::Yuv420 => Yuv420Frame::byte_len(width, height),
        }
    }

    fn ffmpeg_name(self) -> &'static str {
        match self {
            Pixels::Rgb24 => "rgb24",
            Pixels::Yuv420 => "yuv420p",
        }
    }
}

/// Options of [`VideoSource::open_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VideoOptions {
    /// Keep one frame every this many seconds (ffmpeg's `fps` filter); `None`: every frame.
    pub sample_every_s: Option<f64>,
}

/// A video file being decoded, frame by frame.
pub struct VideoSource {
    path: PathBuf,
    info: VideoInfo,
    pixels: Pixels,
    frame_bytes: usize,
    child: Child,
    ahead: ReadAhead,
    stderr: Option<JoinHandle<String>>,
    frames_read: u64,
    frame_period_ns: u64,
    done: bool,
}

impl std::fmt::Debug for VideoSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoSource").field("path", &self.path).field("info", &self.info).finish_non_exhaustive()
    }
}

/// Reads a video's size, rate and codec with `ffprobe`.
pub fn probe(path: &Path) -> Result<VideoInfo, VideoError> {
    if !path.is_file() {
        return Err(VideoError::NotFound { path: path.to_owned() });
    }
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .arg("stream=width,height,r_frame_rate,codec_name,nb_frames,color_space:stream_side_data=rotation")
        .args(["-of", "default=noprint_wrappers=1"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_error(path, "ffprobe", e))?;
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |k: &str| text.lines().find_map(|l| l.strip_prefix(k).and_then(|v| v.strip_prefix('='))).map(str::trim);
    let unreadable = |detail: String| VideoError::Unreadable { path: path.to_owned(), detail };
    let stderr = String::from_utf8_lossy(&out.stderr).trim().to_owned();
    let (Some(w), Some(h)) = (field("width"), field("height")) else {
        return Err(unreadable(if stderr.is_empty() { "no video stream".into() } else { last_line(&stderr) }));
    };
    let (mut width, mut height): (u32, u32) = match (w.parse(), h.parse()) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => return Err(unreadable(format!("ffprobe reports size {w}x{h}"))),
    };
    // ffmpeg rotates by the display matrix when decoding, so a quarter turn swaps the sides.
    if let Some(r) = field("rotation").and_then(|r| r.parse::<f64>().ok())
        && (r.abs() - 90.0).abs() < 1.0
    {
        std::mem::swap(&mut width, &mut height);
    }
    let fps = field("r_frame_rate")
        .and_then(|r| {
            let (n, d) = r.split_once('/').unwrap_or((r, "1"));
            Some(n.parse::<f64>().ok()? / d.parse::<f64>().ok()?)
        })
        .filter(|f| f.is_finite() && *f > 0.0)
        .ok_or_else(|| unreadable(format!("no frame rate ({:?})", field("r_frame_rate"))))?;
    Ok(VideoInfo {
        width,
        height,
        fps,
        codec: field("codec_name").unwrap_or("unknown").to_owned(),
        frames: field("nb_frames").and_then(|n| n.parse().ok()),
        matrix: YuvMatrix::from_ffprobe(field("color_space")),
    })
}

impl VideoSource {
    /// Opens a video, every frame.
    pub fn open(path: &Path) -> Result<VideoSource, VideoError> {
        Self::open_with(path, VideoOptions::default())
    }

    /// Opens a video with options (frame sampling), RGB frames.
    pub fn open_with(path: &Path, options: VideoOptions) -> Result<VideoSource, VideoError> {
        Self::open_as(path, options, Pixels::Rgb24)
    }

    /// Opens a video with options, delivering frames in the given layout (read them with
    /// [`VideoSource::read_into`] into [`VideoSource::new_frame`]'s buffer, or
    /// [`VideoSource::read_yuv420_into`] into [`VideoSource::new_yuv420_frame`]'s).
    pub fn open_as(path: &Path, options: VideoOptions, pixels: Pixels) -> Result<VideoSource, VideoError> {
        let mut info = probe(path)?;
        let mut cmd = Command::new("ffmpeg");
        // -xerror: stop at the first decoding error instead of concealing it.
        cmd.args(["-nostdin", "-hide_banner", "-v", "error", "-xerror", "-i"]).arg(path);
        if let Some(every) = options.sample_every_s.filter(|s| *s > 0.0) {
            cmd.args(["-vf", &format!("fps=1/{every}")]);
            info.fps = 1.0 / every;
            info.frames = None;
        }
        cmd.args(["-an", "-f", "rawvideo", "-pix_fmt", pixels.ffmpeg_name(), "pipe:1"]);
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| spawn_error(path, "ffmpeg", e))?;
        let stdout = child.stdout.take().expect("stdout was piped");
        let stderr = child.stderr.take().expect("stderr was piped");
        let frame_bytes = pixels.frame_bytes(info.width, info.height);
        let ahead = match ReadAhead::spawn(stdout, frame_bytes) {
            Ok(a) => a,
            Err(source) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(VideoError::Io { path: path.to_owned(), what: "starting the frame reader thread", source });
            }
        };
        Ok(VideoSource {
            path: path.to_owned(),
            frame_period_ns: (1e9 / info.fps).round() as u64,
            info,
            pixels,
            frame_bytes,
            child,
            ahead,
            stderr: Some(spawn_stderr_reader(stderr)),
            frames_read: 0,
            done: false,
        })
    }

    /// The stream's properties.
    pub fn info(&self) -> &VideoInfo {
        &self.info
    }

    /// The layout this source delivers.
    pub fn pixels(&self) -> Pixels {
        self.pixels
    }

    /// An RGB frame buffer of this video's size, to pass to [`VideoSource::read_into`].
    pub fn new_frame(&self) -> Frame {
        Frame::new(self.info.width, self.info.height)
    }

    /// A YUV 4:2:0 frame buffer of this video's size and matrix, for a source opened with
    /// [`Pixels::Yuv420`].
    pub fn new_yuv420_frame(&self) -> Yuv420Frame {
        Yuv420Frame::new(self.info.width, self.info.height, self.info.matrix)
    }

    /// Decodes the next frame into `frame` (whose size must be the video's; the source opened for
    /// RGB). `Ok(false)` at the clean end of the video. The timestamp is frame index / fps, the
    /// sequence the frame index.
    pub fn read_into(&mut self, frame: &mut Frame) -> Result<bool, VideoError> {
        self.read_any_into(frame)
    }

    /// [`VideoSource::read_into`] for a source opened with [`Pixels::Yuv420`].
    pub fn read_yuv420_into(&mut self, frame: &mut Yuv420Frame) -> Result<bool, VideoError> {
        self.read_any_into(frame)
    }

    /// Either layout, as the buffer's type says (it must be the layout the source was opened for).
    pub fn read_any_into<F: VideoFrame>(&mut self, frame: &mut F) -> Result<bool, VideoError> {
        if F::PIXELS != self.pixels {
            return Err(VideoError::PixelLayout { path: self.path.clone(), opened: self.pixels, buffer: F::PIXELS });
        }
        let (got_w, got_h) = frame.size();
        if (got_w, got_h) != (self.info.width, self.info.height) || frame.bytes_mut().len() != self.frame_bytes {
            return Err(VideoError::BufferSize {
                path: self.path.clone(),
                got_w,
                got_h,
                want_w: self.info.width,
                want_h: self.info.height,
            });
        }
        if self.done {
            return Ok(false);
        }
        let filled = match self.ahead.full.recv() {
            Ok(Chunk::Frame(mut buf)) => {
                std::mem::swap(frame.bytes_mut(), &mut buf);
                // The caller's old buffer becomes the reader's next spare.
                let _ = self.ahead.spare.send(buf);
                self.frame_bytes
            }
            Ok(Chunk::End { filled }) => filled,
            Ok(Chunk::Failed(source)) => {
                self.done = true;
                return Err(VideoError::Io { path: self.path.clone(), what: "reading ffmpeg's output", source });
            }
            Err(_) => 0,
        };
        if filled == self.frame_bytes {
            frame.stamp(self.frames_read * self.frame_period_ns, self.frames_read, self.info.matrix);
            self.frames_read += 1;
            return Ok(true);
        }
        self.done = true;
        let status = self.child.wait().map_err(|source| VideoError::Io {
            path: self.path.clone(),
            what: "waiting for ffmpeg",
            source,
        })?;
        let stderr = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        let corrupt =
            |detail: String| VideoError::Corrupt { path: self.path.clone(), frames_read: self.frames_read, detail };
        if filled > 0 {
            return Err(corrupt(format!("the last frame stops after {filled} of {} bytes", self.frame_bytes)));
        }
        if !status.success() || !stderr.trim().is_empty() {
            let said =
                if stderr.trim().is_empty() { format!("ffmpeg exited with {status}") } else { last_line(&stderr) };
            return Err(corrupt(said));
        }
        if self.frames_read == 0 {
            return Err(corrupt("no frame could be decoded".into()));
        }
        if let Some(n) = self.info.frames
            && self.frames_read + 1 < n
        {
            return Err(corrupt(format!("the container promises {n} frames")));
        }
        Ok(false)
    }

    /// Frames decoded so far.
    pub fn frames_read(&self) -> u64 {
        self.frames_read
    }
}

/// What the reader thread hands over: a whole frame, the end of the stream (with the bytes of a
/// last, partial frame), or a read error.
enum Chunk {
    Frame(Vec<u8>),
    End { filled: usize },
    Failed(std::io::Error),
}

/// The reader thread's two channels: full frames in, spare buffers out (one spare: one frame
/// ahead).
struct ReadAhead {
    full: Receiver<Chunk>,
    spare: SyncSender<Vec<u8>>,
}

impl ReadAhead {
    fn spawn(mut stdout: ChildStdout, frame_bytes: usize) -> std::io::Result<ReadAhead> {
        let (full_tx, full) = sync_channel::<Chunk>(1);
        let (spare, spare_rx) = sync_channel::<Vec<u8>>(1);
        spare.send(vec![0u8; frame_bytes]).expect("the receiver is alive");
        std::thread::Builder::new().name("video-read-ahead".into()).spawn(move || {
            // Ends when the source is dropped (no spare comes back) or the stream ends.
            while let Ok(mut buf) = spare_rx.recv() {
                let mut filled = 0;
                while filled < buf.len() {
                    match stdout.read(&mut buf[filled..]) {
                        Ok(0) => break,
                        Ok(n) => filled += n,
                        Err(e) if e.kind() == ErrorKind::Interrupted => {}
                        Err(e) => {
                            let _ = full_tx.send(Chunk::Failed(e));
                            return;
                        }
                    }
                }
                if filled < buf.len() {
                    let _ = full_tx.send(Chunk::End { filled });
                    return;
                }
                if full_tx.send(Chunk::Frame(buf)).is_err() {
                    return;
                }
            }
        })?;
        Ok(ReadAhead { full, spare })
    }
}

impl Drop for VideoSource {
    fn drop(&mut self) {
        if !self.done {
            // Stopped early on purpose: the child would block on a full pipe forever.
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn spawn_stderr_reader(mut stderr: ChildStderr) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    })
}

fn spawn_error(path: &Path, tool: &'static str, e: std::io::Error) -> VideoError {
    if e.kind() == ErrorKind::NotFound {
        VideoError::ToolMissing { tool }
    } else {
        VideoError::Io { path: path.to_owned(), what: "starting ffmpeg", source: e }
    }
}

fn last_line(s: &str) -> String {
    s.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_owned()
}
