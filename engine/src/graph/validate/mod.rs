//! Graph validation: from YAML text to a [`Plan`], or a list of errors that each name the file,
//! line, node and port.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use ras_plugin_api::PortType;
use serde_json::Value as Json;

use super::extends::{self, Locator};
use super::model::{GraphFile, NodeDecl};
use super::plan::{Plan, PlanOutput};
use crate::hash::KeyBuilder;
use crate::registry::Registry;
use bounds::{check_bounds, size_message, MAX_GRAPH_BYTES};
use order::hash_scope;
use scope::ScopeInfo;

mod bounds;
mod errors;
mod iterate;
mod map_node;
mod order;
mod refs;
mod scope;
mod type_node;

pub use errors::{ErrorKind, ValidationError, ValidationErrors};

/// Param overrides from `--set` and config `set:`: `name` sets a graph param, `node.param`
/// (or `map.node.param` inside maps) sets a node param.
#[derive(Clone, Debug, Default)]
pub struct Overrides(
    /// Key (`name`, `node.param`, `map.node.param`) -> value.
    pub BTreeMap<String, Json>,
);

/// Reads and validates the graph file at `path` (after a size check, so a huge file is not
/// read); every error found is returned, each with its file, line, node and port.
pub fn load_graph(
    path: &Path,
    registry: &Registry,
    overrides: &Overrides,
) -> Result<Plan, ValidationErrors> {
    let too_large = |why: String| {
        ValidationErrors(vec![ValidationError {
            file: path.into(),
            line: None,
            node: None,
            port: None,
            kind: ErrorKind::TooLarge(why),
        }])
    };
    if let Ok(meta) = std::fs::metadata(path) {
        if meta.is_file() && meta.len() > MAX_GRAPH_BYTES as u64 {
            return Err(too_large(size_message(meta.len() as usize)));
        }
    }
    let text = std::fs::read_to_string(path).map_err(|e| {
        ValidationErrors(vec![ValidationError {
            file: path.into(),
            line: None,
            node: None,
            port: None,
            kind: ErrorKind::Read(e.to_string()),
        }])
    })?;
    load_graph_str(&text, path, registry, overrides)
}

/// [`load_graph`] on text already read; `file` names it in errors and anchors `extends:`
/// paths.
pub fn load_graph_str(
    text: &str,
    file: &Path,
    registry: &Registry,
    overrides: &Overrides,
) -> Result<Plan, ValidationErrors> {
    if let Err((line, why)) = check_bounds(text) {
        return Err(ValidationErrors(vec![ValidationError {
            file: file.into(),
            line,
            node: None,
            port: None,
            kind: ErrorKind::TooLarge(why),
        }]));
    }
    let gf = parse_file(text, file)?;
    // The locator runs only on text that parsed (syntax errors carry their own line).
    let (gf, loc) = extends::resolve(gf, file, text, &parse_file)?;
    let mut v = Validator {
        file: file.to_path_buf(),
        loc,
        registry,
        errors: Vec::new(),
    };
    let plan = v.graph(&gf, overrides);
    if v.errors.is_empty() {
        Ok(plan)
    } else {
        Err(ValidationErrors(v.errors))
    }
}

/// Parses one graph file (after the bounds check), syntax errors with their line.
fn parse_file(text: &str, file: &Path) -> Result<GraphFile, ValidationErrors> {
    if let Err((line, why)) = check_bounds(text) {
        return Err(ValidationErrors(vec![ValidationError {
            file: file.into(),
            line,
            node: None,
            port: None,
            kind: ErrorKind::TooLarge(why),
        }]));
    }
    serde_yaml_ng::from_str(text).map_err(|e| {
        ValidationErrors(vec![ValidationError {
            file: file.into(),
            line: e.location().map(|l| l.line()),
            node: None,
            port: None,
            kind: ErrorKind::Syntax(e.to_string()),
        }])
    })
}

struct Validator<'a> {
    file: PathBuf,
    loc: Locator,
    registry: &'a Registry,
    errors: Vec<ValidationError>,
}

impl Validator<'_> {
    fn err(&mut self, yaml_path: &[&str], node: Option<&str>, port: Option<&str>, kind: ErrorKind) {
        let (file, line) = self.loc.locate(yaml_path);
        self.errors.push(ValidationError {
            file,
            line,
            node: node.map(String::from),
            port: port.map(String::from),
            kind,
        });
    }

    /// Reports keys written twice under `parent`, which serde would silently collapse.
    fn duplicate_keys(&mut self, parent: &[&str], node: Option<&str>) {
        for (file, key, line) in self.loc.duplicates_under(parent) {
            self.errors.push(ValidationError {
                file,
                line: Some(line),
                node: node.map(String::from),
                port: None,
                kind: ErrorKind::DuplicateKey {
                    key: format!("{}.{key}", parent.last().copied().unwrap_or_default()),
                },
            });
        }
    }

    fn graph(&mut self, gf: &GraphFile, overrides: &Overrides) -> Plan {
        for section in ["params", "inputs", "outputs"] {
            self.duplicate_keys(&[section], None);
        }
        if gf.version != 1 {
            self.err(
                &["version"],
                None,
                None,
                ErrorKind::UnsupportedVersion(gf.version),
            );
        }
        // `nodes` may be left out only by a graph that `extends` another (which the merged
        // graph here no longer says, so ask the file itself).
        if self.loc.files.len() == 1 && self.loc.files[0].1.line_exact(&["nodes"]).is_none() {
            self.err(
                &[],
                None,
                None,
                ErrorKind::Syntax("a graph needs `nodes` (or `extends: BASE.yaml`)".into()),
            );
        }
        let mut inputs = Vec::new();
        for (name, ty) in &gf.inputs {
            match ty.parse::<PortType>() {
                Ok(t) => inputs.push((name.clone(), t)),
                Err(e) => self.err(
                    &["inputs", name],
                    None,
                    Some(name),
                    ErrorKind::BadType(e.to_string()),
                ),
            }
        }
        let (gparams, node_overrides) = self.graph_params(gf, overrides);
        let input_types: HashMap<String, PortType> = inputs.iter().cloned().collect();
        let mut stack: Vec<ScopeInfo> = Vec::new();
        let ctx = Ctx {
            gparams: &gparams,
            node_overrides: &node_overrides,
            input_types: &input_types,
        };
        let root = self.scope(&gf.nodes, &[], &mut stack, Vec::new(), &ctx);
        // Graph outputs resolve in the root scope, which the stack no longer holds.
        stack.push(self.scope_info(&gf.nodes, Vec::new(), &[]));
        let mut outputs = Vec::new();
        for (name, r) in &gf.outputs {
            if let Some((source, ty)) = self.resolve(
                r,
                &stack,
                &input_types,
                &["outputs", name],
                None,
                Some(name),
            ) {
                outputs.push(PlanOutput {
                    name: name.clone(),
                    source,
                    ty,
                });
            }
        }
        let mut key = KeyBuilder::new();
        key.field("graph-version", &gf.version.to_le_bytes());
        for (n, t) in &inputs {
            key.field("input", format!("{n}:{t}").as_bytes());
        }
        hash_scope(&root, &mut key);
        for o in &outputs {
            key.field("output", format!("{}:{:?}", o.name, o.source).as_bytes());
        }
        Plan {
            file: self.file.clone(),
            description: gf.description.clone(),
            inputs,
            root,
            outputs,
            graph_hash: key.finish(),
        }
    }

    /// Graph params (defaults, then overrides without a dot) and per-node param overrides
    /// (`node.param`, `map.inner.param`), each override checked against what it names.
    #[allow(clippy::type_complexity)]
    fn graph_params(
        &mut self,
        gf: &GraphFile,
        overrides: &Overrides,
    ) -> (
        BTreeMap<String, Json>,
        BTreeMap<Vec<String>, BTreeMap<String, Json>>,
    ) {
        let mut gparams: BTreeMap<String, Json> = gf
            .params
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let mut node_overrides: BTreeMap<Vec<String>, BTreeMap<String, Json>> = BTreeMap::new();
        for (key, value) in &overrides.0 {
            let parts: Vec<String> = key.split('.').map(String::from).collect();
            if parts.len() == 1 {
                if !gparams.contains_key(key) {
                    self.err(
                        &["params"],
                        None,
                        None,
                        ErrorKind::BadOverride {
                            key: key.clone(),
                            reason: "no such graph param".into(),
                        },
                    );
                }
                gparams.insert(key.clone(), value.clone());
            } else {
                let (param, node_path) = parts.split_last().expect("at least two parts");
                if !node_exists(&gf.nodes, node_path) {
                    self.err(
                        &["nodes"],
                        None,
                        None,
                        ErrorKind::BadOverride {
                            key: key.clone(),
                            reason: format!("no node `{}`", node_path.join(".")),
                        },
                    );
                }
                node_overrides
                    .entry(node_path.to_vec())
                    .or_default()
                    .insert(param.clone(), value.clone());
            }
        }
        (gparams, node_overrides)
    }
}

struct Ctx<'a> {
    gparams: &'a BTreeMap<String, Json>,
    node_overrides: &'a BTreeMap<Vec<String>, BTreeMap<String, Json>>,
    input_types: &'a HashMap<String, PortType>,
}

fn node_exists(nodes: &IndexMap<String, NodeDecl>, path: &[String]) -> bool {
    match path.split_first() {
        None => false,
        Some((first, rest)) => match nodes.get(first) {
            None => false,
            Some(d) if rest.is_empty() => d.ty.is_some(),
            Some(d) => d
                .nodes
                .as_ref()
                .is_some_and(|inner| node_exists(inner, rest)),
        },
    }
}
