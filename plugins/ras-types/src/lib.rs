//! Typed port data that external plugins may depend on: the Rust type of a port type and its
//! codec to and from the wire [`Value`], with a versioned layout.
//!
//! The built-in nodes (`ras-nodes`) use these same definitions (they re-export them), so a
//! plugin that decodes a `PointPairs` with this crate reads exactly what `geometry.lift` wrote,
//! and a `Sim3` it writes is what `render.views` reads.
//!
//! **Layout version.** [`LAYOUT_VERSION`] names the byte layout of every type here (field order
//! and types inside the bincode payloads, the order of raw blobs, the `meta` keys that carry
//! data). A plugin node declares the version it was built with
//! (`NodeManifest::layout_version(ras_types::LAYOUT_VERSION)`); the host refuses a node whose
//! version differs from its own at load, naming the plugin file, the node and both versions.
//! Bump it on any change to a layout here or to the `ras-scene` types they embed.
//!
//! What this crate depends on: `ras-plugin-api` (`Value`, `PortType`), `serde` + `bincode`
//! (the payload codec) and `ras-scene`, the plain data (`Sim3`, `Camera`, `Image`, `FloatMap`,
//! `Mask`) the layouts are made of, so that there is one definition of a camera or a pose.

pub mod align;
pub mod scene;

use std::collections::BTreeMap;

pub use ras_plugin_api::{PortError, PortType, Value};
use serde::de::DeserializeOwned;
use serde::Serialize;

pub use align::{
    AlignViewData, AlignViews, Parts, PixelPair, PointPairs, Pose, RenderedView, Renders,
    ViewMatches,
};

/// The version of the byte layouts of the types in this crate (see the crate docs).
pub const LAYOUT_VERSION: u32 = 1;

/// A Rust type carried on ports of one [`PortType`].
///
/// By default a value stores its payload as one bincode blob (fast, compact, deterministic for
/// equal data, so cache keys are stable) and a small JSON `meta` summary that humans and
/// `ras run` outputs can read; types with bulk arrays override the codec.
pub trait PortData: Serialize + DeserializeOwned {
    /// The port type this Rust type travels on; decoding checks the value's type against it.
    const TYPE: PortType;

    /// Small JSON summary stored beside the payload.
    fn summary(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    /// Encodes as a value of [`PortData::TYPE`]: the summary as meta, the payload as one blob.
    fn to_value(&self) -> Value {
        let mut v = Value::json(Self::TYPE, self.summary());
        v.push_blob(bincode::serialize(self).expect("port data serialises"));
        v
    }

    /// Decodes a value from input `port`; a wrong type or malformed payload is a [`PortError`]
    /// naming the port.
    fn from_value(v: &Value, port: &str) -> Result<Self, PortError> {
        check_type(v, &Self::TYPE, port)?;
        let blob = v
            .blobs
            .first()
            .ok_or_else(|| PortError::new(port, "value has no payload"))?;
        bincode::deserialize(blob)
            .map_err(|e| PortError::new(port, format!("cannot decode {}: {e}", Self::TYPE)))
    }
}

/// An error unless `v` is of type `ty`.
pub fn check_type(v: &Value, ty: &PortType, port: &str) -> Result<(), PortError> {
    if v.ty != *ty {
        return Err(PortError::new(port, format!("expected {ty}, got {}", v.ty)));
    }
    Ok(())
}

/// Reads input `port` of a plugin's run request as `T`.
pub fn input<T: PortData>(inputs: &BTreeMap<String, Value>, port: &str) -> Result<T, PortError> {
    T::from_value(input_value(inputs, port)?, port)
}

/// Input `port` of a plugin's run request.
pub fn input_value<'a>(
    inputs: &'a BTreeMap<String, Value>,
    port: &str,
) -> Result<&'a Value, PortError> {
    inputs
        .get(port)
        .ok_or_else(|| PortError::new(port, "missing input"))
}
