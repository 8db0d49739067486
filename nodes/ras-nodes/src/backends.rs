//! The configured backend of a node, from the backend registry.
//!
//! Nodes never name a backend: they ask the registry for the backend of their role, built from
//! their `backends.<section>` config. Which backends exist (the binary decides what it
//! registers) is the registry's business, and so is which files each one reads
//! ([`Catalog`] tells the engine, which puts their digests into the node's cache key).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ras_backends::{
    AssetGenerator, BackendRegistry, Built, GeometryBackend, Matcher, Role, Segmenter, Vlm,
};
use ras_engine::config::BackendCatalog;
use ras_engine::{NodeContext, NodeError};

fn build(reg: &BackendRegistry, role: Role, ctx: &NodeContext<'_>) -> Result<Built, NodeError> {
    let section = role.section();
    let cfg = ctx.backend.ok_or_else(|| {
        NodeError::backend(
            section,
            None,
            format!("the config has no `backends.{section}` section (there is no default backend)"),
        )
    })?;
    reg.build(role, cfg, ctx.base_dir)
        .map_err(|e| NodeError::backend(section, None, e.to_string()))
}

fn wrong(role: Role) -> NodeError {
    NodeError::backend(
        role.section(),
        None,
        "the registry built a backend of another role",
    )
}

/// The `backends.geometry` backend of the node's run, built by the registry.
pub fn geometry(
    reg: &BackendRegistry,
    ctx: &NodeContext<'_>,
) -> Result<Arc<dyn GeometryBackend>, NodeError> {
    match build(reg, Role::Geometry, ctx)? {
        Built::Geometry(b) => Ok(b),
        _ => Err(wrong(Role::Geometry)),
    }
}

/// The `backends.segment` backend of the node's run, built by the registry.
pub fn segmenter(
    reg: &BackendRegistry,
    ctx: &NodeContext<'_>,
) -> Result<Arc<dyn Segmenter>, NodeError> {
    match build(reg, Role::Segment, ctx)? {
        Built::Segment(b) => Ok(b),
        _ => Err(wrong(Role::Segment)),
    }
}

/// The `backends.match` backend of the node's run, built by the registry.
pub fn matcher(
    reg: &BackendRegistry,
    ctx: &NodeContext<'_>,
) -> Result<Arc<dyn Matcher>, NodeError> {
    match build(reg, Role::Match, ctx)? {
        Built::Match(b) => Ok(b),
        _ => Err(wrong(Role::Match)),
    }
}

/// The `backends.asset` backend of the node's run, built by the registry.
pub fn asset_generator(
    reg: &BackendRegistry,
    ctx: &NodeContext<'_>,
) -> Result<Arc<dyn AssetGenerator>, NodeError> {
    match build(reg, Role::Asset, ctx)? {
        Built::Asset(b) => Ok(b),
        _ => Err(wrong(Role::Asset)),
    }
}

/// The `backends.vlm` backend of the node's run, built by the registry.
pub fn vlm(reg: &BackendRegistry, ctx: &NodeContext<'_>) -> Result<Arc<dyn Vlm>, NodeError> {
    match build(reg, Role::Vlm, ctx)? {
        Built::Vlm(b) => Ok(b),
        _ => Err(wrong(Role::Vlm)),
    }
}

/// The backend registry as the engine sees it: config checks and files for cache keys.
pub struct Catalog(pub Arc<BackendRegistry>);

impl BackendCatalog for Catalog {
    fn files(
        &self,
        section: &str,
        config: &serde_json::Value,
        base: &Path,
    ) -> Vec<(String, PathBuf)> {
        match Role::from_section(section) {
            Some(role) => self.0.files(role, config, base),
            None => Vec::new(),
        }
    }

    fn check(
        &self,
        section: &str,
        config: &serde_json::Value,
    ) -> Option<Result<(), (Option<String>, String)>> {
        let role = Role::from_section(section)?;
        Some(self.0.check(role, config).map_err(|e| (e.field, e.message)))
    }
}
