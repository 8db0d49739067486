//! The one backend registry: `(role, name)` → how to check a config, which files it reads, and
//! how to build the backend.
//!
//! A config's `backends.<section>` picks a backend by `backend: NAME`; the section is the role
//! (`geometry`, `segment`, `match`, `asset`, `vlm`). Built-in real backends are registered by
//! [`BackendRegistry::builtin`]; the simulation crate (`ras-sim`) and Rust plugins add theirs
//! with [`BackendRegistry::register`]. Nothing else chooses backends, so:
//! - a config is checked against the entry's typed config before any node runs (unknown
//!   fields, out-of-range knobs), with the field named;
//! - every file a backend reads (model weights, a model folder, a simulator's ground truth) is
//!   declared by its entry ([`Entry::path_fields`]), and the engine puts those files' content
//!   digests into the cache key of every node that uses the section. A node cannot forget one.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::DeserializeOwned;

use crate::{AssetGenerator, BackendError, GeometryBackend, Matcher, Segmenter, Vlm};

/// What a backend does: one trait per role, one config section per role.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Role {
    /// Stage 1 geometry ([`crate::GeometryBackend`]).
    Geometry,
    /// Text-prompted segmentation ([`crate::Segmenter`]).
    Segment,
    /// Image matching for alignment ([`crate::Matcher`]).
    Match,
    /// Single-view asset generation ([`crate::AssetGenerator`]).
    Asset,
    /// The vision-language model ([`crate::Vlm`]).
    Vlm,
}

impl Role {
    /// Every role, in pipeline order.
    pub const ALL: [Role; 5] = [
        Role::Geometry,
        Role::Segment,
        Role::Match,
        Role::Asset,
        Role::Vlm,
    ];

    /// The config section (`backends.<section>`) of this role.
    pub fn section(self) -> &'static str {
        match self {
            Role::Geometry => "geometry",
            Role::Segment => "segment",
            Role::Match => "match",
            Role::Asset => "asset",
            Role::Vlm => "vlm",
        }
    }

    /// The role of config section `s` (`geometry`, `segment`, ...); `None` for another name.
    pub fn from_section(s: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.section() == s)
    }
}

/// A constructed backend.
#[derive(Clone)]
pub enum Built {
    /// A geometry backend.
    Geometry(Arc<dyn GeometryBackend>),
    /// A segmenter.
    Segment(Arc<dyn Segmenter>),
    /// A matcher.
    Match(Arc<dyn Matcher>),
    /// An asset generator.
    Asset(Arc<dyn AssetGenerator>),
    /// A VLM.
    Vlm(Arc<dyn Vlm>),
}

/// A config problem, naming the field when there is one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldError {
    /// The offending field, when one is to blame.
    pub field: Option<String>,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl FieldError {
    /// An error about `field`.
    pub fn field(field: &str, message: impl Into<String>) -> FieldError {
        FieldError {
            field: Some(field.to_string()),
            message: message.into(),
        }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.field {
            Some(k) => write!(f, "`{k}`: {}", self.message),
            None => f.write_str(&self.message),
        }
    }
}

/// Range checks of a backend's knobs, beyond what its types say.
pub trait Knobs {
    /// `Ok` when every knob is in range; the default accepts everything.
    fn check(&self) -> Result<(), FieldError> {
        Ok(())
    }
}

/// `value` in `[0, 1]` (a probability or a fraction).
pub fn unit(field: &str, value: f64) -> Result<(), FieldError> {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(FieldError::field(
            field,
            format!("{value} is out of range: a rate or fraction, from 0 to 1"),
        ))
    }
}

/// `value` finite and `>= 0`.
pub fn non_negative(field: &str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::field(
            field,
            format!("{value} is out of range: must be a finite number >= 0"),
        ))
    }
}

/// `value >= 1`.
pub fn positive(field: &str, value: u64) -> Result<(), FieldError> {
    if value >= 1 {
        Ok(())
    } else {
        Err(FieldError::field(
            field,
            format!("{value} is out of range: must be at least 1"),
        ))
    }
}

type CheckFn = dyn Fn(&serde_json::Value) -> Result<(), FieldError> + Send + Sync;
type ResolveFn = dyn Fn(&serde_json::Value) -> Option<serde_json::Value> + Send + Sync;
type BuildFn = dyn Fn(&serde_json::Value) -> Result<Built, BackendError> + Send + Sync;
type ProbeFn = dyn Fn(&serde_json::Value) -> Result<String, BackendError> + Send + Sync;

/// One registered backend.
#[derive(Clone)]
pub struct Entry {
    /// The role (config section) it serves.
    pub role: Role,
    /// The name a config's `backend:` picks it by.
    pub name: String,
    /// One line for listings and `ras models check`.
    pub about: String,
    /// A simulated backend reads the ground truth of a synthetic scene (its `ground_truth`
    /// field); provenance and run summaries say so.
    pub simulated: bool,
    /// Config fields that name files or folders. Relative values resolve against the config
    /// file's folder; their contents (not their paths) enter cache keys.
    pub path_fields: Vec<String>,
    /// Every knob with its default value (the one place defaults live: the config type's
    /// `Default`), for `ras config show`.
    pub defaults: serde_json::Value,
    /// Every knob's value for a given section (its named fields, the rest from what the config
    /// type fills in: its `Default`, or a preset the section names), for `ras config show`.
    resolve: Arc<ResolveFn>,
    check: Arc<CheckFn>,
    build: Arc<BuildFn>,
    probe: Option<Arc<ProbeFn>>,
}

impl Entry {
    /// An entry whose config is `C` (serde, `deny_unknown_fields`, every field defaulted),
    /// checked by [`Knobs::check`] and built by `build`. `build` gets the config with
    /// [`Entry::path_fields`] already resolved.
    pub fn new<C, F>(role: Role, name: &str, about: &str, path_fields: &[&str], build: F) -> Entry
    where
        C: DeserializeOwned + serde::Serialize + Default + Knobs + 'static,
        F: Fn(C) -> Result<Built, BackendError> + Send + Sync + 'static,
    {
        let backend = name.to_string();
        let defaults = serde_json::to_value(C::default()).unwrap_or_default();
        let check = move |v: &serde_json::Value| parse::<C>(v).and_then(|c| c.check());
        let resolve = move |v: &serde_json::Value| {
            parse::<C>(v)
                .ok()
                .and_then(|c| serde_json::to_value(c).ok())
        };
        let build = move |v: &serde_json::Value| {
            let c = parse::<C>(v).map_err(|e| BackendError::Failed {
                backend: backend.clone(),
                message: format!("bad config: {e}"),
            })?;
            build(c)
        };
        Entry {
            role,
            name: name.to_string(),
            about: about.to_string(),
            simulated: false,
            path_fields: path_fields.iter().map(|s| s.to_string()).collect(),
            defaults,
            resolve: Arc::new(resolve),
            check: Arc::new(check),
            build: Arc::new(build),
            probe: None,
        }
    }

    /// The values every knob takes for `section` (its `backend` field is ignored), or `None`
    /// if it does not parse. Unlike [`Entry::defaults`] it follows what the section chooses
    /// (a preset).
    pub fn resolved(&self, section: &serde_json::Value) -> Option<serde_json::Value> {
        (self.resolve)(&strip(section))
    }

    /// Marks the entry as a simulation of the role's model.
    pub fn simulated(mut self) -> Entry {
        self.simulated = true;
        self
    }

    /// A self-test for `ras models check` (load the model, contact the server); without one
    /// the check builds the backend.
    pub fn probe<C, F>(mut self, probe: F) -> Entry
    where
        C: DeserializeOwned + Knobs + 'static,
        F: Fn(C) -> Result<String, BackendError> + Send + Sync + 'static,
    {
        let backend = self.name.clone();
        self.probe = Some(Arc::new(move |v: &serde_json::Value| {
            let c = parse::<C>(v).map_err(|e| BackendError::Failed {
                backend: backend.clone(),
                message: format!("bad config: {e}"),
            })?;
            probe(c)
        }));
        self
    }
}

/// Deserialises a section (without `backend`) into `C`, naming the offending field.
fn parse<C: DeserializeOwned>(v: &serde_json::Value) -> Result<C, FieldError> {
    match serde_json::from_value::<C>(v.clone()) {
        Ok(c) => Ok(c),
        Err(e) => {
            let msg = e.to_string();
            // serde names unknown fields itself; for a bad value, find the field by parsing each
            // one alone (every field of a backend config has a default).
            let field = unknown_field(&msg).or_else(|| {
                v.as_object()?.iter().find_map(|(k, x)| {
                    let one = serde_json::json!({ k.clone(): x.clone() });
                    serde_json::from_value::<C>(one).is_err().then(|| k.clone())
                })
            });
            Err(FieldError {
                field,
                message: msg,
            })
        }
    }
}

fn unknown_field(msg: &str) -> Option<String> {
    let rest = msg.strip_prefix("unknown field `")?;
    Some(rest[..rest.find('`')?].to_string())
}

/// The registry. Cheap to clone (entries are shared).
#[derive(Clone, Default)]
pub struct BackendRegistry {
    entries: BTreeMap<(Role, String), Entry>,
}

impl BackendRegistry {
    /// An empty registry (see [`BackendRegistry::builtin`] for the real backends).
    pub fn new() -> Self {
        Self::default()
    }

    /// The real backends built into `ras-backends`.
    pub fn builtin() -> Self {
        let mut r = BackendRegistry::new();
        crate::builtin_entries(&mut r);
        r
    }

    /// Adds (or replaces) an entry.
    pub fn register(&mut self, entry: Entry) {
        self.entries.insert((entry.role, entry.name.clone()), entry);
    }

    /// The entry `name` of `role`, if registered.
    pub fn get(&self, role: Role, name: &str) -> Option<&Entry> {
        self.entries.get(&(role, name.to_string()))
    }

    /// Names registered for `role`, sorted.
    pub fn names(&self, role: Role) -> Vec<String> {
        self.entries
            .keys()
            .filter(|(r, _)| *r == role)
            .map(|(_, n)| n.clone())
            .collect()
    }

    /// Every entry, by role then name.
    pub fn entries(&self) -> impl Iterator<Item = &Entry> {
        self.entries.values()
    }

    /// The entry a section selects. Errors name the field (`backend`).
    pub fn entry_for(&self, role: Role, section: &serde_json::Value) -> Result<&Entry, FieldError> {
        let Some(obj) = section.as_object() else {
            return Err(FieldError {
                field: None,
                message: "must be a mapping such as `{ backend: NAME, ... }`".into(),
            });
        };
        let Some(name) = obj.get("backend") else {
            return Err(FieldError {
                field: Some("backend".into()),
                message: format!(
                    "missing: say which backend to use (available: {})",
                    self.names(role).join(", ")
                ),
            });
        };
        let Some(name) = name.as_str() else {
            return Err(FieldError::field("backend", "must be a name"));
        };
        self.get(role, name).ok_or_else(|| {
            FieldError::field(
                "backend",
                format!(
                    "unknown {} backend `{name}` (available: {})",
                    role.section(),
                    self.names(role).join(", ")
                ),
            )
        })
    }

    /// Checks a section completely: known backend, known fields, knobs in range.
    pub fn check(&self, role: Role, section: &serde_json::Value) -> Result<(), FieldError> {
        let entry = self.entry_for(role, section)?;
        (entry.check)(&strip(section))
    }

    /// Files the section's backend reads, by field, resolved against `base`.
    pub fn files(
        &self,
        role: Role,
        section: &serde_json::Value,
        base: &Path,
    ) -> Vec<(String, PathBuf)> {
        let Ok(entry) = self.entry_for(role, section) else {
            return Vec::new();
        };
        entry
            .path_fields
            .iter()
            .filter_map(|f| {
                let p = section.get(f)?.as_str()?;
                Some((f.clone(), resolve(base, p)))
            })
            .collect()
    }

    /// [`BackendRegistry::entry_for`] as a backend failure, for callers that build or probe.
    fn entry_or_fail(
        &self,
        role: Role,
        section: &serde_json::Value,
    ) -> Result<&Entry, BackendError> {
        self.entry_for(role, section)
            .map_err(|e| BackendError::Failed {
                backend: role.section().into(),
                message: e.to_string(),
            })
    }

    /// Builds the section's backend (paths resolved against `base`).
    pub fn build(
        &self,
        role: Role,
        section: &serde_json::Value,
        base: &Path,
    ) -> Result<Built, BackendError> {
        let entry = self.entry_or_fail(role, section)?;
        (entry.build)(&resolved(entry, section, base))
    }

    /// `ras models check`: the entry's probe, else a build. Returns a one-line summary.
    pub fn probe(
        &self,
        role: Role,
        section: &serde_json::Value,
        base: &Path,
    ) -> Result<String, BackendError> {
        let entry = self.entry_or_fail(role, section)?;
        let v = resolved(entry, section, base);
        match &entry.probe {
            Some(p) => p(&v),
            None => (entry.build)(&v).map(|_| format!("{}: ready", entry.about)),
        }
    }
}

fn resolve(base: &Path, p: &str) -> PathBuf {
    let path = Path::new(p);
    if path.is_relative() {
        base.join(path)
    } else {
        path.to_path_buf()
    }
}

/// The section without `backend`.
fn strip(section: &serde_json::Value) -> serde_json::Value {
    let mut c = section.clone();
    if let Some(m) = c.as_object_mut() {
        m.remove("backend");
    }
    c
}

fn resolved(entry: &Entry, section: &serde_json::Value, base: &Path) -> serde_json::Value {
    let mut c = strip(section);
    if let Some(m) = c.as_object_mut() {
        for f in &entry.path_fields {
            if let Some(serde_json::Value::String(p)) = m.get(f) {
                let abs = resolve(base, p).display().to_string();
                m.insert(f.clone(), serde_json::Value::String(abs));
            }
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, serde::Serialize, Default)]
    #[serde(default, deny_unknown_fields)]
    struct Cfg {
        rate: f64,
        #[allow(dead_code)]
        model: String,
    }
    impl Knobs for Cfg {
        fn check(&self) -> Result<(), FieldError> {
            unit("rate", self.rate)
        }
    }

    fn reg() -> BackendRegistry {
        let mut r = BackendRegistry::new();
        r.register(Entry::new::<Cfg, _>(
            Role::Match,
            "t",
            "test",
            &["model"],
            |_| {
                Err(BackendError::Failed {
                    backend: "t".into(),
                    message: "not built in tests".into(),
                })
            },
        ));
        r
    }

    #[test]
    fn sections_are_checked_field_by_field() {
        let r = reg();
        let ok = serde_json::json!({ "backend": "t", "rate": 0.5 });
        assert_eq!(r.check(Role::Match, &ok), Ok(()));
        let e = r
            .check(Role::Match, &serde_json::json!({ "backend": "x" }))
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("backend"));
        assert!(e.message.contains("available: t"), "{e}");
        let e = r
            .check(
                Role::Match,
                &serde_json::json!({ "backend": "t", "rat": 1 }),
            )
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("rat"));
        let e = r
            .check(
                Role::Match,
                &serde_json::json!({ "backend": "t", "rate": 7.5 }),
            )
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("rate"));
        let e = r
            .check(
                Role::Match,
                &serde_json::json!({ "backend": "t", "rate": 0.1, "model": 3 }),
            )
            .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("model"));
        let e = r.check(Role::Match, &serde_json::json!({})).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("backend"));
    }

    #[test]
    fn path_fields_resolve_against_the_config_folder() {
        let r = reg();
        let s = serde_json::json!({ "backend": "t", "model": "m.onnx" });
        assert_eq!(
            r.files(Role::Match, &s, Path::new("/cfg")),
            vec![("model".to_string(), PathBuf::from("/cfg/m.onnx"))]
        );
    }
}
