//! A task's cache key, as a pure function of what determines the task's outputs.
//!
//! Gathering the parts is not pure: the backend section is read from the config and the files
//! it names (model weights, a simulator's scene) are read and digested, once per run
//! (`Inner::model_digest`). Computing the key from the gathered parts is pure, so the key's
//! invariants are unit-tested here, with no cache, registry or file: it changes with every part,
//! never with a path (files enter by content only) and never with the order the inputs arrived.
//!
//! The bytes and their order are the cache's on-disk contract: changing them silently orphans
//! every user's cache, so a change here must come with a [`CACHE_SCHEMA_VERSION`] bump (the
//! golden test below fails otherwise).

use std::collections::BTreeMap;

use crate::hash::{Digest, KeyBuilder};
use crate::CACHE_SCHEMA_VERSION;

/// What of a task determines its outputs besides its inputs: the key's static part.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StaticParts {
    /// The node type name (`geometry.estimate`).
    pub type_name: String,
    /// The node type's declared version (bumped by its author when its behaviour changes).
    pub version: String,
    /// The build that registered the node type (a plugin's library digest, or the binary's).
    pub build_id: String,
    /// The node's parameters as canonical JSON (sorted keys), so spelling order does not count.
    pub params_json: String,
    /// The backend section with its path-valued fields taken out (they enter as digests below).
    pub backend_json: String,
    /// Path-valued backend fields by name, each with the digest of the file it names.
    pub backend_files: Vec<(String, Digest)>,
    /// Digests of the model files the node itself declares.
    pub models: Vec<Digest>,
}

impl StaticParts {
    /// Appends the static part to `key`. The iteration scope's key (`iterate.rs`) embeds the
    /// static part of every task in its body through this, so that the two never drift apart.
    pub(crate) fn write(&self, key: &mut KeyBuilder) {
        key.field("type", self.type_name.as_bytes())
            .field("version", self.version.as_bytes())
            .field("build", self.build_id.as_bytes())
            .field("params", self.params_json.as_bytes())
            .field("backend", self.backend_json.as_bytes());
        for (field, digest) in &self.backend_files {
            key.field("backend_file", field.as_bytes())
                .field("digest", digest.to_hex().as_bytes());
        }
        for digest in &self.models {
            key.field("model", digest.to_hex().as_bytes());
        }
    }
}

/// The key of one task: the schema version, the static part, then each input port's value
/// hash in port order (a `BTreeMap`, so arrival order cannot enter).
pub fn cache_key(parts: &StaticParts, inputs: &BTreeMap<String, Digest>) -> Digest {
    let mut key = KeyBuilder::new();
    key.field("schema", &CACHE_SCHEMA_VERSION.to_le_bytes());
    parts.write(&mut key);
    for (port, hash) in inputs {
        key.field("input", port.as_bytes()).field("hash", &hash.0);
    }
    key.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hash::hash_bytes;

    fn parts() -> StaticParts {
        StaticParts {
            type_name: "asset.generate".into(),
            version: "3".into(),
            build_id: "builtin-0.1.0".into(),
            params_json: r#"{"steps":25}"#.into(),
            backend_json: r#"{"kind":"onnx"}"#.into(),
            backend_files: vec![("model".into(), hash_bytes(b"weights"))],
            models: vec![hash_bytes(b"decoder")],
        }
    }

    fn inputs() -> BTreeMap<String, Digest> {
        [
            ("image".to_string(), hash_bytes(b"frame 12")),
            ("mask".to_string(), hash_bytes(b"mask 12")),
        ]
        .into_iter()
        .collect()
    }

    #[test]
    fn the_key_is_deterministic_and_pinned() {
        let k = cache_key(&parts(), &inputs());
        assert_eq!(k, cache_key(&parts(), &inputs()));
        // The on-disk contract: if this changes, bump CACHE_SCHEMA_VERSION (see the module doc).
        assert_eq!(
            k.to_hex(),
            "f47afc44fd2c5ecb2d5c7e367139f27ced1fbabcea8f125179e944bca032699c"
        );
    }

    #[test]
    fn every_part_changes_the_key() {
        let base = cache_key(&parts(), &inputs());
        type Edit = Box<dyn Fn(&mut StaticParts)>;
        let edits: Vec<Edit> = vec![
            Box::new(|p| p.type_name.push('x')),
            Box::new(|p| p.version = "4".into()),
            Box::new(|p| p.build_id.push('x')),
            Box::new(|p| p.params_json = r#"{"steps":26}"#.into()),
            Box::new(|p| p.backend_json = r#"{"kind":"http"}"#.into()),
            Box::new(|p| p.backend_files[0].1 = hash_bytes(b"other weights")),
            Box::new(|p| p.backend_files[0].0 = "decoder".into()),
            Box::new(|p| p.models.clear()),
        ];
        let mut seen = vec![base];
        for edit in edits {
            let mut p = parts();
            edit(&mut p);
            let k = cache_key(&p, &inputs());
            assert!(!seen.contains(&k), "an edit left the key unchanged: {p:?}");
            seen.push(k);
        }
        let mut other = inputs();
        other.insert("mask".into(), hash_bytes(b"mask 13"));
        assert_ne!(cache_key(&parts(), &other), base);
        let mut renamed = inputs();
        let h = renamed.remove("mask").unwrap();
        renamed.insert("mask2".into(), h);
        assert_ne!(cache_key(&parts(), &renamed), base);
    }

    #[test]
    fn input_order_and_field_boundaries_do_not_collide() {
        // Arrival order cannot enter: the map is ordered by port.
        let reversed: BTreeMap<String, Digest> = inputs().into_iter().rev().collect();
        assert_eq!(
            cache_key(&parts(), &reversed),
            cache_key(&parts(), &inputs())
        );
        // Length-prefixed fields: moving bytes across a boundary is a different key.
        let mut a = parts();
        a.type_name = "asset.gen".into();
        a.version = "erate3".into();
        assert_ne!(cache_key(&a, &inputs()), cache_key(&parts(), &inputs()));
    }
}
