//! Presets and options of the generator.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Scene difficulty presets.
///
/// `Small` is the project's default benchmark scene and the one tests use, so it is kept
/// cheap (about 8 objects, 120 frames). `Hard` stresses discovery and deduplication: 30+
/// objects, heavy occlusion and many re-entries of objects into the view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// About 8 objects, 120 frames: the default benchmark scene and the tests' scene.
    Small,
    /// About 15 objects, 240 frames.
    Medium,
    /// 30+ objects, 360 frames, heavy occlusion and re-entries.
    Hard,
}

impl Preset {
    /// Default number of video frames.
    pub fn default_frames(self) -> usize {
        match self {
            Preset::Small => 120,
            Preset::Medium => 240,
            Preset::Hard => 360,
        }
    }

    /// Target object counts: (doors + windows, furniture, small objects, wall items).
    pub fn quotas(self) -> (usize, usize, usize, usize) {
        match self {
            Preset::Small => (2, 3, 2, 1),
            Preset::Medium => (3, 6, 4, 2),
            Preset::Hard => (4, 11, 13, 4),
        }
    }

    /// Target total object count.
    pub fn target_objects(self) -> usize {
        let (a, b, c, d) = self.quotas();
        a + b + c + d
    }

    /// Room side length range in metres.
    pub fn room_sides(self) -> (f64, f64) {
        match self {
            Preset::Small => (4.0, 5.5),
            Preset::Medium => (4.5, 6.5),
            Preset::Hard => (5.5, 7.0),
        }
    }

    /// Lower-case name, as the CLI and `gt/scene.json` spell it.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Small => "small",
            Preset::Medium => "medium",
            Preset::Hard => "hard",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Error for an unknown preset name.
#[derive(Debug, thiserror::Error)]
#[error("unknown preset '{0}' (expected small, medium or hard)")]
pub struct UnknownPreset(pub String);

impl FromStr for Preset {
    type Err = UnknownPreset;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "small" => Ok(Preset::Small),
            "medium" => Ok(Preset::Medium),
            "hard" => Ok(Preset::Hard),
            _ => Err(UnknownPreset(s.to_string())),
        }
    }
}

/// Rendering and camera options (everything that is not the scene content itself).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthOptions {
    /// Number of frames; `None` = the preset's default.
    pub frames: Option<usize>,
    /// Frame width (pixels).
    pub width: u32,
    /// Frame height (pixels).
    pub height: u32,
    /// Horizontal field of view in degrees.
    pub hfov_deg: f64,
    /// Vertex spacing of object meshes in metres (texture resolution of vertex colours).
    pub vertex_spacing: f32,
    /// Frame rate of `video.mp4` (and the time base of the camera jitter).
    pub fps: u32,
    /// Encode `video.mp4` when `ffmpeg` is on PATH.
    pub video: bool,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            frames: None,
            width: 640,
            height: 480,
            hfov_deg: 65.0,
            vertex_spacing: 0.025,
            fps: 30,
            video: true,
        }
    }
}

impl SynthOptions {
    /// Frames to render for `preset`: `frames` or the preset's default, at least 1.
    pub fn frame_count(&self, preset: Preset) -> usize {
        self.frames.unwrap_or(preset.default_frames()).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_print() {
        for p in [Preset::Small, Preset::Medium, Preset::Hard] {
            assert_eq!(p.to_string().parse::<Preset>().unwrap(), p);
        }
        assert_eq!("HARD".parse::<Preset>().unwrap(), Preset::Hard);
        assert!("huge".parse::<Preset>().is_err());
        assert_eq!(Preset::Small.target_objects(), 8);
        assert!(Preset::Hard.target_objects() >= 30);
    }
}
