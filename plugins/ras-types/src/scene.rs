//! Port data made of `ras-scene`'s scene vocabulary.

use ras_plugin_api::PortType;
use ras_scene::Room;

use crate::PortData;

/// The room frame is a `Json` port: small, and a user may supply their own
/// (schema: [`ras_scene::Room`]).
impl PortData for Room {
    const TYPE: PortType = PortType::Json;
    fn summary(&self) -> serde_json::Value {
        serde_json::json!({ "metric_scale": self.metric_scale, "walls": self.walls.len(), "floor_inliers": self.floor_inliers })
    }
}
