//! Frame input: video files through an `ffmpeg` subprocess, or folders of images.
//!
//! WHY a subprocess: ffmpeg decodes every container/codec a phone or camera produces, and piping
//! `rawvideo rgb24` avoids linking libav (whose ABI changes between distributions). `ffprobe`
//! gives the frame size first, because a raw pipe has no header. Rotated phone videos (display
//! matrix of +-90 degrees) are auto-rotated by ffmpeg, so the probed size is swapped to match.
//!
//! Override the binaries with `RAS_FFMPEG` / `RAS_FFPROBE` (paths) when they are not on `PATH`.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use ras_scene::Image;

use crate::image_util;

/// How to install ffmpeg, for the error users see when it is missing.
pub const FFMPEG_HINT: &str = "install ffmpeg (Debian/Ubuntu: `apt-get install -y ffmpeg`; macOS: \
`brew install ffmpeg`) or set RAS_FFMPEG / RAS_FFPROBE to the binaries, or pass a folder of \
PNG/JPEG frames instead";

/// Why frames could not be read; messages say what to install or pass instead.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The input path does not exist.
    #[error("video input {0}: no such file or folder")]
    NotFound(PathBuf),
    /// A folder without image frames.
    #[error("frame folder {0} contains no .png/.jpg/.jpeg frames")]
    EmptyFolder(PathBuf),
    /// `ffmpeg` or `ffprobe` could not be started.
    #[error("`{tool}` was not found or could not start ({message}): {hint}", hint = FFMPEG_HINT)]
    ToolMissing {
        /// `ffmpeg` or `ffprobe`.
        tool: String,
        /// Why it did not start.
        message: String,
    },
    /// ffmpeg or ffprobe failed on the file.
    #[error("cannot decode {path}: {message} (corrupt or unsupported file?)")]
    Decode {
        /// The video file.
        path: PathBuf,
        /// The tool's error output.
        message: String,
    },
    /// An image of a frame folder could not be decoded.
    #[error("frame {path}: {message}")]
    Frame {
        /// The image file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The decoder ran but produced no frame.
    #[error("video {0} decoded to zero frames")]
    NoFrames(PathBuf),
}

/// The ffmpeg / ffprobe binaries to run.
#[derive(Clone, Debug)]
pub struct FfmpegTools {
    /// The ffmpeg binary.
    pub ffmpeg: PathBuf,
    /// The ffprobe binary (frame size and count).
    pub ffprobe: PathBuf,
}

impl Default for FfmpegTools {
    /// `RAS_FFMPEG` / `RAS_FFPROBE` if set, else `ffmpeg` / `ffprobe` from `PATH`.
    fn default() -> Self {
        let get = |var: &str, def: &str| {
            std::env::var_os(var)
                .map(PathBuf::from)
                .unwrap_or_else(|| def.into())
        };
        FfmpegTools {
            ffmpeg: get("RAS_FFMPEG", "ffmpeg"),
            ffprobe: get("RAS_FFPROBE", "ffprobe"),
        }
    }
}

/// Frames from a video file or a frame folder (dispatches on what `path` is).
pub fn read_frames(
    path: &Path,
    fps: Option<f64>,
    max_frames: Option<usize>,
) -> Result<Vec<Image>, VideoError> {
    if path.is_dir() {
        read_frame_folder(path, max_frames)
    } else {
        decode_video(path, fps, max_frames)
    }
}

/// Decodes a video with the default [`FfmpegTools`]. `fps` resamples (ffmpeg's `fps` filter);
/// `max_frames` stops after that many frames (after resampling).
pub fn decode_video(
    path: &Path,
    fps: Option<f64>,
    max_frames: Option<usize>,
) -> Result<Vec<Image>, VideoError> {
    decode_video_with(&FfmpegTools::default(), path, fps, max_frames)
}

fn spawn_err(tool: &Path, e: std::io::Error) -> VideoError {
    VideoError::ToolMissing {
        tool: tool.display().to_string(),
        message: e.to_string(),
    }
}

/// Frame size after ffmpeg's auto-rotation.
fn probe_size(tools: &FfmpegTools, path: &Path) -> Result<(u32, u32), VideoError> {
    let out = Command::new(&tools.ffprobe)
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .arg("stream=width,height:stream_side_data=rotation:stream_tags=rotate")
        .args(["-of", "json"])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| spawn_err(&tools.ffprobe, e))?;
    let decode = |message: String| VideoError::Decode {
        path: path.to_path_buf(),
        message,
    };
    if !out.status.success() {
        return Err(decode(format!(
            "ffprobe: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .map_err(|e| decode(format!("ffprobe output is not JSON: {e}")))?;
    let s = v
        .pointer("/streams/0")
        .ok_or_else(|| decode("no video stream".into()))?;
    let dim = |k: &str| {
        s.get(k)
            .and_then(serde_json::Value::as_u64)
            .filter(|&d| d > 0)
    };
    let (w, h) = match (dim("width"), dim("height")) {
        (Some(w), Some(h)) => (w as u32, h as u32),
        _ => return Err(decode("video stream has no frame size".into())),
    };
    let rot = s
        .pointer("/side_data_list/0/rotation")
        .and_then(serde_json::Value::as_f64)
        .or_else(|| {
            s.pointer("/tags/rotate")
                .and_then(|r| r.as_str()?.parse().ok())
        })
        .unwrap_or(0.0);
    let quarter = ((rot / 90.0).round() as i64).rem_euclid(2) == 1;
    Ok(if quarter { (h, w) } else { (w, h) })
}

/// How many frames the container says its video stream holds: `nb_frames` from the header,
/// else a count of the packets ffprobe can read (no decoding either way). `None` when neither
/// is known (some streams carry no count).
pub fn probe_frame_count(tools: &FfmpegTools, path: &Path) -> Option<usize> {
    let query = |extra: &[&str], entry: &str| -> Option<usize> {
        let out = Command::new(&tools.ffprobe)
            .args(["-v", "error", "-select_streams", "v:0"])
            .args(extra)
            .args(["-show_entries", entry, "-of", "csv=p=0"])
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .ok()?;
        if !out.status.success() {
            return None;
        }
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .trim_end_matches(',')
            .parse()
            .ok()
            .filter(|&n: &usize| n > 0)
    };
    query(&[], "stream=nb_frames").or_else(|| query(&["-count_packets"], "stream=nb_read_packets"))
}

/// Frames of a video checked against the count its container declares.
pub struct CheckedVideo {
    /// The decoded frames, in order.
    pub frames: Vec<Image>,
    /// What [`probe_frame_count`] said, when known.
    pub declared: Option<usize>,
}

impl CheckedVideo {
    /// `Some(message)` when fewer frames decoded than the container declares (a truncated or
    /// corrupt file: ffmpeg stops early and exits 0 more often than not).
    pub fn shortfall(&self, path: &Path) -> Option<String> {
        let declared = self.declared?;
        (self.frames.len() < declared).then(|| {
            format!(
                "{}: only {} of the {declared} frames the file declares could be decoded; the file \
                 is truncated or corrupt",
                path.display(),
                self.frames.len()
            )
        })
    }
}

/// Decodes every frame of a video and probes the count it should have (see
/// [`CheckedVideo::shortfall`]).
pub fn decode_video_checked(path: &Path) -> Result<CheckedVideo, VideoError> {
    let tools = FfmpegTools::default();
    let frames = decode_video_with(&tools, path, None, None)?;
    Ok(CheckedVideo {
        declared: probe_frame_count(&tools, path),
        frames,
    })
}

/// [`decode_video`] with explicit binaries.
pub fn decode_video_with(
    tools: &FfmpegTools,
    path: &Path,
    fps: Option<f64>,
    max_frames: Option<usize>,
) -> Result<Vec<Image>, VideoError> {
    if !path.exists() {
        return Err(VideoError::NotFound(path.to_path_buf()));
    }
    let (w, h) = probe_size(tools, path)?;
    let mut cmd = Command::new(&tools.ffmpeg);
    cmd.args(["-v", "error", "-nostdin", "-i"]).arg(path);
    if let Some(f) = fps {
        if f.is_nan() || f <= 0.0 {
            return Err(VideoError::Decode {
                path: path.to_path_buf(),
                message: format!("fps must be positive, got {f}"),
            });
        }
        cmd.arg("-vf").arg(format!("fps={f}"));
    }
    if let Some(n) = max_frames {
        cmd.arg("-frames:v").arg(n.to_string());
    }
    cmd.args(["-an", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]);
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| spawn_err(&tools.ffmpeg, e))?;
    let mut stdout = child.stdout.take().expect("piped stdout");
    // Drain stderr on a thread so a chatty ffmpeg cannot block on a full pipe.
    let mut stderr = child.stderr.take().expect("piped stderr");
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let frame_bytes = w as usize * h as usize * 3;
    let mut frames = Vec::new();
    loop {
        let mut buf = vec![0u8; frame_bytes];
        match read_full(&mut stdout, &mut buf) {
            Ok(n) if n == frame_bytes => frames.push(Image {
                width: w,
                height: h,
                channels: 3,
                data: buf,
            }),
            Ok(_) => break, // EOF (a trailing partial frame is dropped)
            Err(e) => {
                let _ = child.kill();
                return Err(VideoError::Decode {
                    path: path.to_path_buf(),
                    message: format!("reading ffmpeg output: {e}"),
                });
            }
        }
        if max_frames.is_some_and(|m| frames.len() >= m) {
            break;
        }
    }
    drop(stdout);
    let status = child.wait().map_err(|e| spawn_err(&tools.ffmpeg, e))?;
    let stderr = err_thread.join().unwrap_or_default();
    if !status.success() && frames.is_empty() {
        return Err(VideoError::Decode {
            path: path.to_path_buf(),
            message: format!("ffmpeg: {}", stderr.trim()),
        });
    }
    if frames.is_empty() {
        return Err(VideoError::NoFrames(path.to_path_buf()));
    }
    Ok(frames)
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Sort key that orders `frame2.png` before `frame10.png` (digit runs compare as numbers).
fn natural_key(name: &str) -> Vec<(u8, u64, String)> {
    let mut out = Vec::new();
    let mut chars = name.chars().peekable();
    while let Some(&c) = chars.peek() {
        let mut run = String::new();
        let digit = c.is_ascii_digit();
        while let Some(&d) = chars.peek() {
            if d.is_ascii_digit() != digit {
                break;
            }
            run.push(d);
            chars.next();
        }
        if digit {
            out.push((0, run.parse().unwrap_or(u64::MAX), run));
        } else {
            out.push((1, 0, run.to_lowercase()));
        }
    }
    out
}

/// The `.png` / `.jpg` / `.jpeg` files of `dir`, in natural order, decoded to RGB. All frames
/// must share one size (a video's frames do; mixed sizes mean a wrong folder).
pub fn read_frame_folder(dir: &Path, max_frames: Option<usize>) -> Result<Vec<Image>, VideoError> {
    if !dir.exists() {
        return Err(VideoError::NotFound(dir.to_path_buf()));
    }
    let rd = std::fs::read_dir(dir).map_err(|e| VideoError::Frame {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| matches!(e.to_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    if files.is_empty() {
        return Err(VideoError::EmptyFolder(dir.to_path_buf()));
    }
    files.sort_by_cached_key(|p| natural_key(&p.file_name().unwrap_or_default().to_string_lossy()));
    if let Some(m) = max_frames {
        files.truncate(m);
    }
    let mut frames: Vec<Image> = Vec::with_capacity(files.len());
    for f in &files {
        let dy = image::open(f).map_err(|e| VideoError::Frame {
            path: f.clone(),
            message: e.to_string(),
        })?;
        let img = image_util::from_rgb(&dy.to_rgb8());
        if let Some(first) = frames.first() {
            if (first.width, first.height) != (img.width, img.height) {
                return Err(VideoError::Frame {
                    path: f.clone(),
                    message: format!(
                        "is {}x{} but the first frame is {}x{}",
                        img.width, img.height, first.width, first.height
                    ),
                });
            }
        }
        frames.push(img);
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec!["f10.png", "f2.png", "F1.png", "f2b.png"];
        v.sort_by_key(|s| natural_key(s));
        assert_eq!(v, vec!["F1.png", "f2.png", "f2b.png", "f10.png"]);
    }
}
