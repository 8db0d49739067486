//! The type system of ports.
//!
//! Types are nominal: a port of type `Cameras` connects only to a port of type `Cameras`. The one
//! constructor is `List<T>`, which the `map` construct produces when it gathers per-object
//! results. Types are written in graphs and manifests as their names (`Frames`,
//! `List<Instance>`), so the [`std::fmt::Display`] and [`std::str::FromStr`] forms are the
//! documented syntax.

use std::fmt;
use std::str::FromStr;

/// The data that can flow along an edge of a pipeline graph.
///
/// Each variant documents what a value of that type holds; the concrete layouts are defined by
/// the node crates (`ras-nodes`), which own the conversions to and from [`crate::Value`].
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PortType {
    /// A file or folder on disk, with a digest of its contents so that edits invalidate caches.
    Path,
    /// A video as decoded frames: RGB8 images of one size, with optional timestamps.
    Frames,
    /// One RGB8 (or RGBA8 / grey) image.
    Image,
    /// Per-frame metric or normalised depth with confidence.
    DepthMaps,
    /// Per-frame pinhole intrinsics and world-to-camera extrinsics (OpenCV).
    Cameras,
    /// Per-frame world point maps with confidence.
    PointMaps,
    /// Everything a geometry model (VGGT or a swap) estimates for a video: cameras, depth,
    /// point maps, confidences and the frame indices they belong to.
    Geometry,
    /// Frame indices (for example the keyframes of space-aware sampling).
    Indices,
    /// Per-frame binary masks of one or more objects.
    Masks,
    /// 2D mask tracks: category, per-frame masks and scores, one entry per track.
    Tracks,
    /// The category registry: labels with synonyms.
    Categories,
    /// Deduplicated instances: global id, category, member tracks and lifted point cloud.
    Instances,
    /// One deduplicated instance (the element type of the per-object fan-out).
    Instance,
    /// The chosen optimal view of one instance: frame index, mask, point map crop.
    View,
    /// A generated asset: canonical mesh plus initial pose T0.
    Asset,
    /// A triangle mesh.
    Mesh,
    /// A similarity transform (s, R, t).
    Sim3,
    /// 2D correspondences between image pairs.
    Matches,
    /// One reconstructed object: id, label, asset and pose.
    Object,
    /// The scene graph: relations between objects (supported by, attached to, embedded in).
    Relations,
    /// The assembled scene: objects, poses, room frame and relations.
    Scene,
    /// Metrics and timings.
    Report,
    /// A single number.
    Scalar,
    /// Free text.
    Text,
    /// Arbitrary JSON (escape hatch for small structured values).
    Json,
    /// Named files (relative path + bytes) that `ras run` writes into the output folder:
    /// exporters produce these, so exporting stays a pure, cacheable computation.
    Files,
    /// The alignment views V of one object (paper Stage 4: frames k*-r..k*+r with geometry and
    /// a real mask of the object).
    AlignViews,
    /// Renderings of one object in every alignment view: RGB, depth, object mask.
    Renders,
    /// Corresponding 3D point pairs (rendered side, real side) for a similarity solve.
    PointPairs,
    /// An ordered list of values of one type.
    List(Box<PortType>),
}

/// The names of all nominal types, in documentation order.
pub const NOMINAL_TYPES: &[&str] = &[
    "Path",
    "Frames",
    "Image",
    "DepthMaps",
    "Cameras",
    "PointMaps",
    "Geometry",
    "Indices",
    "Masks",
    "Tracks",
    "Categories",
    "Instances",
    "Instance",
    "View",
    "Asset",
    "Mesh",
    "Sim3",
    "Matches",
    "Object",
    "Relations",
    "Scene",
    "Report",
    "Scalar",
    "Text",
    "Json",
    "Files",
    "AlignViews",
    "Renders",
    "PointPairs",
];

impl PortType {
    /// `List<inner>`.
    pub fn list_of(inner: PortType) -> PortType {
        PortType::List(Box::new(inner))
    }

    /// The element type of a list, `None` for nominal types.
    pub fn element(&self) -> Option<&PortType> {
        match self {
            PortType::List(inner) => Some(inner),
            _ => None,
        }
    }

    fn nominal_name(&self) -> &'static str {
        use PortType::*;
        match self {
            Path => "Path",
            Frames => "Frames",
            Image => "Image",
            DepthMaps => "DepthMaps",
            Cameras => "Cameras",
            PointMaps => "PointMaps",
            Geometry => "Geometry",
            Indices => "Indices",
            Masks => "Masks",
            Tracks => "Tracks",
            Categories => "Categories",
            Instances => "Instances",
            Instance => "Instance",
            View => "View",
            Asset => "Asset",
            Mesh => "Mesh",
            Sim3 => "Sim3",
            Matches => "Matches",
            Object => "Object",
            Relations => "Relations",
            Scene => "Scene",
            Report => "Report",
            Scalar => "Scalar",
            Text => "Text",
            Json => "Json",
            Files => "Files",
            AlignViews => "AlignViews",
            Renders => "Renders",
            PointPairs => "PointPairs",
            List(_) => "List",
        }
    }

    fn from_nominal(name: &str) -> Option<PortType> {
        use PortType::*;
        Some(match name {
            "Path" => Path,
            "Frames" => Frames,
            "Image" => Image,
            "DepthMaps" => DepthMaps,
            "Cameras" => Cameras,
            "PointMaps" => PointMaps,
            "Geometry" => Geometry,
            "Indices" => Indices,
            "Masks" => Masks,
            "Tracks" => Tracks,
            "Categories" => Categories,
            "Instances" => Instances,
            "Instance" => Instance,
            "View" => View,
            "Asset" => Asset,
            "Mesh" => Mesh,
            "Sim3" => Sim3,
            "Matches" => Matches,
            "Object" => Object,
            "Relations" => Relations,
            "Scene" => Scene,
            "Report" => Report,
            "Scalar" => Scalar,
            "Text" => Text,
            "Json" => Json,
            "Files" => Files,
            "AlignViews" => AlignViews,
            "Renders" => Renders,
            "PointPairs" => PointPairs,
            _ => return None,
        })
    }
}

impl fmt::Display for PortType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortType::List(inner) => write!(f, "List<{inner}>"),
            other => f.write_str(other.nominal_name()),
        }
    }
}

/// A type name that is not part of the type system.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PortTypeParseError(pub String);

impl fmt::Display for PortTypeParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown port type `{}` (known: {}, and List<T>)",
            self.0,
            NOMINAL_TYPES.join(", ")
        )
    }
}

impl std::error::Error for PortTypeParseError {}

impl FromStr for PortType {
    type Err = PortTypeParseError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        if let Some(rest) = t.strip_prefix("List<") {
            let inner = rest
                .strip_suffix('>')
                .ok_or_else(|| PortTypeParseError(s.to_string()))?;
            return Ok(PortType::list_of(inner.parse()?));
        }
        PortType::from_nominal(t).ok_or_else(|| PortTypeParseError(s.to_string()))
    }
}

impl serde::Serialize for PortType {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for PortType {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for name in NOMINAL_TYPES {
            let t: PortType = name.parse().unwrap();
            assert_eq!(&t.to_string(), name);
        }
        let t: PortType = "List<List<Object>>".parse().unwrap();
        assert_eq!(t.to_string(), "List<List<Object>>");
        assert_eq!(t.element().unwrap().element(), Some(&PortType::Object));
    }

    #[test]
    fn unknown_names_are_rejected() {
        assert!("Frame".parse::<PortType>().is_err());
        assert!("List<Frames".parse::<PortType>().is_err());
        assert!("List<Nope>".parse::<PortType>().is_err());
    }
}
