//! Stage 5: semantic-aware refinement (room frame, relations from the VLM, relation rules, and
//! the scene-graph-only placement ablation `scene_graph`).
pub mod apply_rules;
pub mod contact;
pub mod infer_relations;
pub mod materials;
pub mod room_frame;
pub mod scene_graph;
