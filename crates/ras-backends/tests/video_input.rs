//! Video and frame-folder input. Needs `ffmpeg` and `ffprobe` (apt-get install -y ffmpeg).

use std::path::Path;
use std::process::Command;

use ras_backends::image_util::encode_png;
use ras_backends::video::{
    decode_video, decode_video_with, read_frame_folder, read_frames, FfmpegTools, VideoError,
};
use ras_scene::Image;

const COLORS: [[u8; 3]; 4] = [[220, 30, 30], [30, 200, 40], [40, 40, 210], [200, 200, 60]];

fn require_ffmpeg() {
    let ok = Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
        && Command::new("ffprobe")
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "these tests need ffmpeg and ffprobe on PATH: apt-get install -y ffmpeg"
    );
}

fn solid(w: u32, h: u32, c: [u8; 3]) -> Image {
    let mut img = Image::new(w, h, 3);
    for px in img.data.chunks_mut(3) {
        px.copy_from_slice(&c);
    }
    img
}

/// Writes `n` 64x48 frames cycling through COLORS as f0.png..f{n-1}.png.
fn write_frames(dir: &Path, n: usize) {
    for i in 0..n {
        let png = encode_png(&solid(64, 48, COLORS[i % COLORS.len()])).unwrap();
        std::fs::write(dir.join(format!("f{i}.png")), png).unwrap();
    }
}

/// Encodes the frames as a 10 fps MPEG-4 Part 2 file (the encoder built into every ffmpeg).
fn make_mp4(dir: &Path, n: usize) -> std::path::PathBuf {
    write_frames(dir, n);
    let out = dir.join("clip.mp4");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-framerate", "10", "-i"])
        .arg(dir.join("f%d.png"))
        .args(["-c:v", "mpeg4", "-q:v", "2", "-pix_fmt", "yuv420p"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    out
}

fn close(a: &[u8], b: &[u8; 3], tol: i32) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (*x as i32 - *y as i32).abs() <= tol)
}

#[test]
fn mp4_round_trip_count_size_colours() {
    require_ffmpeg();
    let dir = tempfile::tempdir().unwrap();
    let mp4 = make_mp4(dir.path(), 8);
    let frames = decode_video(&mp4, None, None).unwrap();
    assert_eq!(frames.len(), 8);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!((f.width, f.height, f.channels), (64, 48, 3));
        let c = f.pixel(32, 24);
        assert!(
            close(c, &COLORS[i % 4], 25),
            "frame {i}: {c:?} vs {:?}",
            COLORS[i % 4]
        );
    }
    assert_eq!(decode_video(&mp4, None, Some(3)).unwrap().len(), 3);
    let half = decode_video(&mp4, Some(5.0), None).unwrap();
    assert!(
        (4..=5).contains(&half.len()),
        "{} frames at 5 fps",
        half.len()
    );
    assert_eq!(read_frames(&mp4, None, Some(2)).unwrap().len(), 2);
}

#[test]
fn frame_folder_in_natural_order() {
    let dir = tempfile::tempdir().unwrap();
    write_frames(dir.path(), 11); // f0..f10: lexical order would put f10 after f1
    std::fs::write(dir.path().join("notes.txt"), "ignored").unwrap();
    let frames = read_frame_folder(dir.path(), None).unwrap();
    assert_eq!(frames.len(), 11);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.pixel(1, 1), &COLORS[i % 4], "frame {i}");
    }
    assert_eq!(read_frames(dir.path(), None, Some(4)).unwrap().len(), 4);
}

#[test]
fn errors_are_specific() {
    let dir = tempfile::tempdir().unwrap();
    let e = read_frame_folder(dir.path(), None).unwrap_err();
    assert!(matches!(e, VideoError::EmptyFolder(_)), "{e}");

    let e = read_frames(&dir.path().join("missing.mp4"), None, None).unwrap_err();
    assert!(matches!(e, VideoError::NotFound(_)), "{e}");

    std::fs::write(
        dir.path().join("a.png"),
        encode_png(&solid(8, 8, [1, 2, 3])).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("b.png"),
        encode_png(&solid(9, 8, [1, 2, 3])).unwrap(),
    )
    .unwrap();
    let e = read_frame_folder(dir.path(), None).unwrap_err().to_string();
    assert!(e.contains("b.png") && e.contains("9x8"), "{e}");

    let tools = FfmpegTools {
        ffmpeg: "/nonexistent/ffmpeg".into(),
        ffprobe: "/nonexistent/ffprobe".into(),
    };
    let fake = dir.path().join("x.mp4");
    std::fs::write(&fake, b"not a video").unwrap();
    let e = decode_video_with(&tools, &fake, None, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent/ffprobe") && e.contains("apt-get install -y ffmpeg"),
        "{e}"
    );
}

#[test]
fn corrupt_video_is_a_decode_error() {
    require_ffmpeg();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.mp4");
    std::fs::write(&bad, vec![0x42u8; 4096]).unwrap();
    let e = decode_video(&bad, None, None).unwrap_err();
    assert!(matches!(e, VideoError::Decode { .. }), "{e}");
    assert!(e.to_string().contains("broken.mp4"), "{e}");
}

#[test]
fn a_truncated_video_is_noticed_not_silently_shortened() {
    require_ffmpeg();
    let dir = tempfile::tempdir().unwrap();
    let mp4 = make_mp4(dir.path(), 40);
    let whole = ras_backends::video::decode_video_checked(&mp4).unwrap();
    assert_eq!((whole.frames.len(), whole.declared), (40, Some(40)));
    assert!(whole.shortfall(&mp4).is_none());
    // The same file with its index first (as phones and editors write it), then cut in half:
    // the header still declares 40 frames, ffmpeg decodes fewer and exits 0.
    let fast = dir.path().join("fast.mp4");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&mp4)
        .args(["-c", "copy", "-movflags", "+faststart"])
        .arg(&fast)
        .status()
        .unwrap();
    assert!(st.success());
    let bytes = std::fs::read(&fast).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let partial = ras_backends::video::decode_video_checked(&cut).unwrap();
    assert_eq!(partial.declared, Some(40));
    assert!(
        partial.frames.len() < 40 && !partial.frames.is_empty(),
        "{} frames",
        partial.frames.len()
    );
    let msg = partial.shortfall(&cut).expect("the shortfall is reported");
    assert!(
        msg.contains("of the 40 frames") && msg.contains("cut.mp4"),
        "{msg}"
    );
}
