//! Graph validation: from YAML text to a [`Plan`], or a list of errors that each name the file,
//! line, node and port.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use petgraph::graph::DiGraph;
use ras_plugin_api::abi::NodeManifest;
use ras_plugin_api::PortType;
use serde_json::Value as Json;

use super::extends::{self, Locator};
use super::model::{GraphFile, IterateDecl, NodeDecl};
use super::plan::{Keep, Plan, PlanKind, PlanNode, PlanOutput, Ref, Scope};
use crate::hash::KeyBuilder;
use crate::params::{self, ParamError, Params};
use crate::registry::Registry;

/// What went wrong, without the location (see [`ValidationError`]).
#[derive(Clone, Debug, PartialEq)]
pub enum ErrorKind {
    Read(String),
    Syntax(String),
    UnsupportedVersion(u32),
    UnknownNodeType {
        type_name: String,
        suggestions: Vec<String>,
    },
    UnknownPort {
        port: String,
        known: Vec<String>,
    },
    MissingInput {
        port: String,
        ty: PortType,
    },
    TypeMismatch {
        expected: PortType,
        found: PortType,
        source: String,
    },
    Cycle {
        nodes: Vec<String>,
    },
    DuplicateNode,
    Param(ParamError),
    UnknownGraphParam {
        name: String,
    },
    BadReference {
        reference: String,
        reason: String,
    },
    BadType(String),
    BadMap(String),
    BadIterate(String),
    BadExtends(String),
    BadNodeId,
    BadOverride {
        key: String,
        reason: String,
    },
    /// A key written twice in one mapping (YAML parsers silently keep the last one).
    DuplicateKey {
        key: String,
    },
    /// The file is larger, or nested deeper, than any pipeline needs; refused before parsing
    /// so that hostile input costs milliseconds, not minutes.
    TooLarge(String),
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ErrorKind::Read(e) => write!(f, "cannot read graph: {e}"),
            ErrorKind::Syntax(e) => write!(f, "invalid graph YAML: {e}"),
            ErrorKind::UnsupportedVersion(v) => write!(
                f,
                "graph format version {v} is not supported (this build reads version 1)"
            ),
            ErrorKind::UnknownNodeType {
                type_name,
                suggestions,
            } => {
                write!(f, "unknown node type `{type_name}`")?;
                if !suggestions.is_empty() {
                    write!(
                        f,
                        " (did you mean {}?)",
                        suggestions
                            .iter()
                            .map(|s| format!("`{s}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )?;
                }
                write!(f, "; `ras plugins list` shows every registered type")
            }
            ErrorKind::UnknownPort { port, known } => {
                write!(
                    f,
                    "unknown port `{port}` (this node has: {})",
                    if known.is_empty() {
                        "none".into()
                    } else {
                        known.join(", ")
                    }
                )
            }
            ErrorKind::MissingInput { port, ty } => {
                write!(f, "required input `{port}` ({ty}) is not connected")
            }
            ErrorKind::TypeMismatch {
                expected,
                found,
                source,
            } => {
                write!(
                    f,
                    "type mismatch: expects {expected}, but `{source}` is {found}"
                )
            }
            ErrorKind::Cycle { nodes } => write!(f, "cycle: {}", nodes.join(" -> ")),
            ErrorKind::DuplicateNode => write!(f, "duplicate node id"),
            ErrorKind::Param(e) => write!(f, "{e}"),
            ErrorKind::UnknownGraphParam { name } => write!(
                f,
                "`${name}` names no graph param (declare it under `params:`)"
            ),
            ErrorKind::BadReference { reference, reason } => {
                write!(f, "bad reference `{reference}`: {reason}")
            }
            ErrorKind::BadType(e) => write!(f, "{e}"),
            ErrorKind::BadMap(e) => write!(f, "bad map: {e}"),
            ErrorKind::BadIterate(e) => write!(f, "bad iterate: {e}"),
            ErrorKind::BadExtends(e) => write!(f, "bad extends: {e}"),
            ErrorKind::BadNodeId => write!(
                f,
                "node ids are letters, digits, `_` and `-`, starting with a letter or `_`"
            ),
            ErrorKind::BadOverride { key, reason } => write!(f, "override `{key}`: {reason}"),
            ErrorKind::DuplicateKey { key } => write!(
                f,
                "`{key}` is given twice (YAML would silently keep the last one)"
            ),
            ErrorKind::TooLarge(why) => write!(f, "graph file refused: {why}"),
        }
    }
}

/// One validation error with everything a user needs to find it.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationError {
    pub file: PathBuf,
    pub line: Option<usize>,
    /// Node path (`objects/pose`).
    pub node: Option<String>,
    pub port: Option<String>,
    pub kind: ErrorKind,
}

impl fmt::Display for ValidationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        write!(f, ":")?;
        if let Some(n) = &self.node {
            write!(f, " node `{n}`")?;
            if let Some(p) = &self.port {
                write!(f, ", port `{p}`")?;
            }
            write!(f, ":")?;
        } else if let Some(p) = &self.port {
            write!(f, " `{p}`:")?;
        }
        write!(f, " {}", self.kind)
    }
}

/// Every error found in one graph (validation continues past the first one).
#[derive(Clone, Debug)]
pub struct ValidationErrors(pub Vec<ValidationError>);

impl fmt::Display for ValidationErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

impl std::error::Error for ValidationErrors {}

impl ValidationErrors {
    pub fn kinds(&self) -> Vec<&ErrorKind> {
        self.0.iter().map(|e| &e.kind).collect()
    }
}

/// Param overrides from `--set` and config `set:`: `name` sets a graph param, `node.param`
/// (or `map.node.param` inside maps) sets a node param.
#[derive(Clone, Debug, Default)]
pub struct Overrides(pub BTreeMap<String, Json>);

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

/// Largest graph file accepted. The shipped pipelines are a few KiB; 4 MiB leaves room for
/// generated graphs while keeping parsing well under a second.
pub const MAX_GRAPH_BYTES: usize = 4 << 20;

/// Deepest nesting accepted (block indentation levels plus flow brackets). The shipped graphs
/// nest about 8 deep; recursive-descent parsers and the line locator cost grows with depth.
pub const MAX_GRAPH_DEPTH: usize = 64;

/// Most iterations an `iterate` scope may ask for (the paper's K is 5); a typo such as
/// `times: 50000` is an error rather than an hour of rendering.
pub const MAX_ITERATIONS: u64 = 10_000;

fn size_message(len: usize) -> String {
    format!(
        "it is {len} bytes; graph files are limited to {} MiB",
        MAX_GRAPH_BYTES >> 20
    )
}

/// One linear pass over the text that refuses oversized or too deeply nested input before any
/// parser sees it. Returns the offending line where there is one.
fn check_bounds(text: &str) -> Result<(), (Option<usize>, String)> {
    if text.len() > MAX_GRAPH_BYTES {
        return Err((None, size_message(text.len())));
    }
    let mut indents: Vec<usize> = Vec::new();
    let mut flow = 0usize;
    for (i, line) in text.lines().enumerate() {
        let body = line.trim_start();
        if body.is_empty() || body.starts_with('#') {
            continue;
        }
        if flow == 0 {
            let indent = line.len() - body.len();
            while indents.last().is_some_and(|&d| d >= indent) {
                indents.pop();
            }
            indents.push(indent);
            // `- - - x` nests sequences on one line.
            let dashes = body
                .split(' ')
                .take_while(|t| *t == "-")
                .count()
                .saturating_sub(1);
            if indents.len() + dashes > MAX_GRAPH_DEPTH {
                return Err((
                    Some(i + 1),
                    format!("nested deeper than {MAX_GRAPH_DEPTH} levels"),
                ));
            }
        }
        // A quote opens a quoted scalar only at the start of a token, as in YAML (the `'` of a
        // plain `it's` does not), so quotes cannot hide brackets the parser will see.
        let mut quote: Option<char> = None;
        let mut prev = ' ';
        for c in body.chars() {
            match (quote, c) {
                (Some(q), c) if c == q => quote = None,
                (Some(_), _) => {}
                (None, '\'' | '"') if " \t{[,:".contains(prev) => quote = Some(c),
                (None, '#') if prev == ' ' || prev == '\t' => break,
                (None, '{' | '[') => {
                    flow += 1;
                    if indents.len() + flow > MAX_GRAPH_DEPTH {
                        return Err((
                            Some(i + 1),
                            format!("nested deeper than {MAX_GRAPH_DEPTH} levels"),
                        ));
                    }
                }
                (None, '}' | ']') => flow = flow.saturating_sub(1),
                _ => {}
            }
            prev = c;
        }
    }
    Ok(())
}

struct Validator<'a> {
    file: PathBuf,
    loc: Locator,
    registry: &'a Registry,
    errors: Vec<ValidationError>,
}

/// What validation knows of a scope while checking references into it.
struct ScopeInfo {
    /// Node id -> output port -> type.
    outputs: HashMap<String, BTreeMap<String, PortType>>,
    /// Names a `$name` reference finds here: a map's element, an iterate scope's state and
    /// index.
    elements: Vec<(String, PortType)>,
}

fn valid_id(id: &str) -> bool {
    let mut chars = id.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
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

    /// Output types of the nodes of one scope (structural: a map's outputs depend only on its
    /// own body, so no ordering is needed).
    fn scope_info(
        &self,
        nodes: &IndexMap<String, NodeDecl>,
        elements: Vec<(String, PortType)>,
        yaml_prefix: &[String],
    ) -> ScopeInfo {
        let mut outputs = HashMap::new();
        for (id, decl) in nodes {
            outputs.insert(id.clone(), self.decl_outputs(decl, yaml_prefix, id));
        }
        ScopeInfo { outputs, elements }
    }

    fn decl_outputs(
        &self,
        decl: &NodeDecl,
        yaml_prefix: &[String],
        id: &str,
    ) -> BTreeMap<String, PortType> {
        if let (Some(inner), Some(_)) = (&decl.nodes, &decl.iterate) {
            // An iterate scope's state is typed by the body outputs that feed it back.
            let mut prefix = yaml_prefix.to_vec();
            prefix.extend(["nodes".to_string(), id.to_string()]);
            let mut out = BTreeMap::new();
            for (state, r) in &decl.next {
                if let Some((node, p)) = r.split_once('.') {
                    if let Some(d) = inner.get(node) {
                        if let Some(t) = self.decl_outputs(d, &prefix, node).get(p) {
                            out.insert(format!("{state}_history"), PortType::list_of(t.clone()));
                            out.insert(state.clone(), t.clone());
                        }
                    }
                }
            }
            out
        } else if let Some(inner) = &decl.nodes {
            let mut prefix = yaml_prefix.to_vec();
            prefix.extend(["nodes".to_string(), id.to_string()]);
            let mut out = BTreeMap::new();
            for (port, r) in &decl.outputs {
                if let Some((node, p)) = r.split_once('.') {
                    if let Some(d) = inner.get(node) {
                        if let Some(t) = self.decl_outputs(d, &prefix, node).get(p) {
                            out.insert(port.clone(), PortType::list_of(t.clone()));
                        }
                    }
                }
            }
            out
        } else if let Some(reg) = decl.ty.as_ref().and_then(|t| self.registry.get(t)) {
            reg.manifest()
                .outputs
                .iter()
                .map(|p| (p.name.clone(), p.ty.clone()))
                .collect()
        } else {
            BTreeMap::new()
        }
    }

    fn resolve(
        &mut self,
        r: &str,
        stack: &[ScopeInfo],
        inputs: &HashMap<String, PortType>,
        yaml: &[&str],
        node: Option<&str>,
        port: Option<&str>,
    ) -> Option<(Ref, PortType)> {
        let bad = |reason: &str| ErrorKind::BadReference {
            reference: r.to_string(),
            reason: reason.to_string(),
        };
        if let Some(name) = r.strip_prefix('$') {
            for (up, info) in stack.iter().rev().enumerate() {
                for (n, t) in &info.elements {
                    if n == name {
                        return Some((
                            Ref::Element {
                                up,
                                name: name.to_string(),
                            },
                            t.clone(),
                        ));
                    }
                }
            }
            if let Some(t) = inputs.get(name) {
                return Some((Ref::GraphInput(name.to_string()), t.clone()));
            }
            let known: Vec<String> = inputs.keys().map(|k| format!("${k}")).collect();
            self.err(
                yaml,
                node,
                port,
                bad(&format!(
                    "no graph input, map element or iterate state named `{name}` (graph inputs: {})",
                    if known.is_empty() {
                        "none".into()
                    } else {
                        known.join(", ")
                    }
                )),
            );
            return None;
        }
        let Some((target, out_port)) = r.split_once('.') else {
            self.err(yaml, node, port, bad("expected `node.port` or `$input`"));
            return None;
        };
        for (up, info) in stack.iter().rev().enumerate() {
            if let Some(outs) = info.outputs.get(target) {
                return match outs.get(out_port) {
                    Some(t) => Some((
                        Ref::Node {
                            up,
                            node: target.to_string(),
                            port: out_port.to_string(),
                        },
                        t.clone(),
                    )),
                    None => {
                        let known: Vec<String> = outs.keys().cloned().collect();
                        self.err(
                            yaml,
                            node,
                            port,
                            bad(&format!(
                                "node `{target}` has no output `{out_port}` (outputs: {})",
                                if known.is_empty() {
                                    "none".into()
                                } else {
                                    known.join(", ")
                                }
                            )),
                        );
                        None
                    }
                };
            }
        }
        self.err(
            yaml,
            node,
            port,
            bad(&format!("no node `{target}` in scope")),
        );
        None
    }

    fn scope(
        &mut self,
        nodes: &IndexMap<String, NodeDecl>,
        yaml_prefix: &[String],
        stack: &mut Vec<ScopeInfo>,
        elements: Vec<(String, PortType)>,
        ctx: &Ctx<'_>,
    ) -> Scope {
        let prefix_refs: Vec<&str> = yaml_prefix.iter().map(String::as_str).collect();
        let mut nodes_path = prefix_refs.clone();
        nodes_path.push("nodes");
        for (file, dup, line) in self.loc.duplicates_under(&nodes_path) {
            self.errors.push(ValidationError {
                file,
                line: Some(line),
                node: Some(node_path(yaml_prefix, &dup)),
                port: None,
                kind: ErrorKind::DuplicateNode,
            });
        }
        stack.push(self.scope_info(nodes, elements, yaml_prefix));
        let mut planned: Vec<PlanNode> = Vec::new();
        for (id, decl) in nodes {
            let mut yaml: Vec<String> = yaml_prefix.to_vec();
            yaml.extend(["nodes".to_string(), id.clone()]);
            let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
            let path = node_path(yaml_prefix, id);
            if !valid_id(id) {
                self.err(&yref, Some(&path), None, ErrorKind::BadNodeId);
            }
            if let Some(n) = self.node(id, decl, &yaml, &path, stack, ctx) {
                planned.push(n);
            }
        }
        stack.pop();
        let depth = stack.len();
        self.toposort(planned, yaml_prefix, depth)
    }

    fn node(
        &mut self,
        id: &str,
        decl: &NodeDecl,
        yaml: &[String],
        path: &str,
        stack: &mut Vec<ScopeInfo>,
        ctx: &Ctx<'_>,
    ) -> Option<PlanNode> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        for section in ["params", "inputs", "outputs"] {
            let mut p = yref.clone();
            p.push(section);
            self.duplicate_keys(&p, Some(path));
        }
        let line = self.loc.locate(&yref).1;
        let kinds = [
            decl.ty.is_some(),
            decl.map.is_some(),
            decl.iterate.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() > 1 {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap(
                    "a node has one of `type`, `map` or `iterate`, not several".into(),
                ),
            );
            return None;
        }
        if decl.iterate.is_some() {
            return self.iterate(id, decl, yaml, path, line, stack, ctx);
        }
        if !decl.state.is_empty() || !decl.next.is_empty() {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadIterate("`state` and `next` belong to `iterate` scopes".into()),
            );
        }
        match (&decl.ty, &decl.map) {
            (Some(_), Some(_)) => unreachable!("checked above"),
            (None, None) => {
                self.err(
                    &yref,
                    Some(path),
                    None,
                    ErrorKind::BadMap(
                        "a node needs `type` (or `map` / `iterate` with `nodes`)".into(),
                    ),
                );
                None
            }
            (Some(type_name), None) => {
                self.type_node(id, type_name, decl, yaml, path, line, stack, ctx)
            }
            (None, Some(over)) => self.map_node(id, over, decl, yaml, path, line, stack, ctx),
        }
    }

    /// A `type:` node: a task of a registered node type.
    #[allow(clippy::too_many_arguments)]
    fn type_node(
        &mut self,
        id: &str,
        type_name: &str,
        decl: &NodeDecl,
        yaml: &[String],
        path: &str,
        line: Option<usize>,
        stack: &[ScopeInfo],
        ctx: &Ctx<'_>,
    ) -> Option<PlanNode> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        if decl.nodes.is_some()
            || decl.as_name.is_some()
            || !decl.outputs.is_empty()
            || decl.concurrency.is_some()
        {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap(
                    "`nodes`, `as`, `outputs` and `concurrency` belong to `map` scopes".into(),
                ),
            );
        }
        let Some(reg) = self.registry.get(type_name).cloned() else {
            let mut y = yref.clone();
            y.push("type");
            self.err(
                &y,
                Some(path),
                None,
                ErrorKind::UnknownNodeType {
                    type_name: type_name.to_string(),
                    suggestions: self.registry.suggest(type_name),
                },
            );
            return None;
        };
        let manifest = reg.manifest().clone();
        let inputs = self.task_inputs(decl, &manifest, yaml, path, stack, ctx);
        let params = self.task_params(decl, &manifest, yaml, path, ctx)?;
        let cache = decl.cache.unwrap_or(true) && manifest.cacheable;
        let outputs = manifest
            .outputs
            .iter()
            .map(|p| (p.name.clone(), p.ty.clone()))
            .collect();
        Some(PlanNode {
            id: id.to_string(),
            path: path.to_string(),
            line,
            kind: PlanKind::Task {
                type_name: type_name.to_string(),
                reg,
                params,
                cache,
            },
            inputs,
            outputs,
        })
    }

    /// A task's inputs: unknown ports, references, types, then missing required ports.
    fn task_inputs(
        &mut self,
        decl: &NodeDecl,
        manifest: &NodeManifest,
        yaml: &[String],
        path: &str,
        stack: &[ScopeInfo],
        ctx: &Ctx<'_>,
    ) -> Vec<(String, Ref)> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        let mut inputs = Vec::new();
        for (port, r) in &decl.inputs {
            let mut y = yref.clone();
            y.extend(["inputs", port.as_str()]);
            let Some(spec) = manifest.inputs.iter().find(|p| &p.name == port) else {
                self.err(
                    &y,
                    Some(path),
                    Some(port),
                    ErrorKind::UnknownPort {
                        port: port.clone(),
                        known: manifest
                            .inputs
                            .iter()
                            .map(|p| format!("{}: {}", p.name, p.ty))
                            .collect(),
                    },
                );
                continue;
            };
            if let Some((src, ty)) =
                self.resolve(r, stack, ctx.input_types, &y, Some(path), Some(port))
            {
                if ty != spec.ty {
                    self.err(
                        &y,
                        Some(path),
                        Some(port),
                        ErrorKind::TypeMismatch {
                            expected: spec.ty.clone(),
                            found: ty,
                            source: r.clone(),
                        },
                    );
                }
                inputs.push((port.clone(), src));
            }
        }
        for spec in &manifest.inputs {
            if spec.required && !decl.inputs.contains_key(&spec.name) {
                let mut y = yref.clone();
                y.push("inputs");
                self.err(
                    &y,
                    Some(path),
                    Some(&spec.name),
                    ErrorKind::MissingInput {
                        port: spec.name.clone(),
                        ty: spec.ty.clone(),
                    },
                );
            }
        }
        inputs
    }

    /// A task's params: `$graph_param` substituted, `--set` overrides applied, then checked
    /// against the manifest's specs.
    fn task_params(
        &mut self,
        decl: &NodeDecl,
        manifest: &NodeManifest,
        yaml: &[String],
        path: &str,
        ctx: &Ctx<'_>,
    ) -> Option<Params> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        let mut given = serde_json::Map::new();
        for (k, v) in &decl.params {
            let v = match v.as_str().and_then(|s| s.strip_prefix('$')) {
                Some(name) => match ctx.gparams.get(name) {
                    Some(g) => g.clone(),
                    None => {
                        let mut y = yref.clone();
                        y.extend(["params", k.as_str()]);
                        self.err(
                            &y,
                            Some(path),
                            None,
                            ErrorKind::UnknownGraphParam {
                                name: name.to_string(),
                            },
                        );
                        continue;
                    }
                },
                None => v.clone(),
            };
            given.insert(k.clone(), v);
        }
        let key: Vec<String> = path.split('/').map(String::from).collect();
        if let Some(ov) = ctx.node_overrides.get(&key) {
            for (k, v) in ov {
                given.insert(k.clone(), v.clone());
            }
        }
        match params::validate(&manifest.params, &given) {
            Ok(p) => Some(p),
            Err(e) => {
                let mut y: Vec<String> = yaml.to_vec();
                y.push("params".into());
                if let ParamError::Unknown { name, .. } | ParamError::Invalid { name, .. } = &e {
                    y.push(name.clone());
                }
                let y: Vec<&str> = y.iter().map(String::as_str).collect();
                self.err(&y, Some(path), None, ErrorKind::Param(e));
                None
            }
        }
    }

    /// A `map:` node: its body validated once per element type, with the element bound to
    /// `as` and the gathered outputs resolved inside the body.
    #[allow(clippy::too_many_arguments)]
    fn map_node(
        &mut self,
        id: &str,
        over: &str,
        decl: &NodeDecl,
        yaml: &[String],
        path: &str,
        line: Option<usize>,
        stack: &mut Vec<ScopeInfo>,
        ctx: &Ctx<'_>,
    ) -> Option<PlanNode> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        let mut y = yref.clone();
        y.push("map");
        let (over_ref, over_ty) =
            self.resolve(over, stack, ctx.input_types, &y, Some(path), Some("map"))?;
        let Some(elem) = over_ty.element().cloned() else {
            self.err(
                &y,
                Some(path),
                Some("map"),
                ErrorKind::BadMap(format!("`{over}` is {over_ty}, not a List")),
            );
            return None;
        };
        let Some(as_name) = decl.as_name.clone() else {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap("a map needs `as: name` for its element".into()),
            );
            return None;
        };
        let Some(inner) = &decl.nodes else {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap("a map needs `nodes`".into()),
            );
            return None;
        };
        if !decl.inputs.is_empty() || !decl.params.is_empty() {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap("a map takes no `inputs` or `params`; its nodes do".into()),
            );
        }
        let scope = self.scope(inner, yaml, stack, vec![(as_name.clone(), elem)], ctx);
        let (gather, outputs) = self.map_gather(decl, inner, yaml, path, stack, ctx);
        if outputs.is_empty() {
            self.err(
                &yref,
                Some(path),
                None,
                ErrorKind::BadMap("a map needs `outputs` to gather".into()),
            );
        }
        Some(PlanNode {
            id: id.to_string(),
            path: path.to_string(),
            line,
            kind: PlanKind::Map {
                over: over_ref.clone(),
                as_name,
                scope,
                gather,
                concurrency: decl.concurrency,
            },
            inputs: vec![("map".to_string(), over_ref)],
            outputs,
        })
    }

    /// A map's gathered outputs: each names a node of the map's own body, and gathers that
    /// output over the elements as a `List` of its type.
    #[allow(clippy::type_complexity)]
    fn map_gather(
        &mut self,
        decl: &NodeDecl,
        inner: &IndexMap<String, NodeDecl>,
        yaml: &[String],
        path: &str,
        stack: &mut Vec<ScopeInfo>,
        ctx: &Ctx<'_>,
    ) -> (Vec<(String, Ref)>, BTreeMap<String, PortType>) {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        // Gathered outputs refer to nodes of the map's own body.
        stack.push(self.scope_info(inner, Vec::new(), yaml));
        let mut gather = Vec::new();
        let mut outputs = BTreeMap::new();
        for (port, r) in &decl.outputs {
            let mut y = yref.clone();
            y.extend(["outputs", port.as_str()]);
            let own = r
                .split_once('.')
                .is_some_and(|(n, _)| inner.contains_key(n));
            if !own {
                self.err(
                    &y,
                    Some(path),
                    Some(port),
                    ErrorKind::BadMap(format!("map output `{r}` must name a node inside the map")),
                );
                continue;
            }
            if let Some((src, ty)) = self.resolve(
                r,
                &stack[stack.len() - 1..],
                ctx.input_types,
                &y,
                Some(path),
                Some(port),
            ) {
                gather.push((port.clone(), src));
                outputs.insert(port.clone(), PortType::list_of(ty));
            }
        }
        stack.pop();
        (gather, outputs)
    }

    /// An `iterate` scope: the initial state resolves outside the body, `next` and `stop`
    /// inside it, and each state's type is checked on both sides like a port.
    #[allow(clippy::too_many_arguments)]
    fn iterate(
        &mut self,
        id: &str,
        decl: &NodeDecl,
        yaml: &[String],
        path: &str,
        line: Option<usize>,
        stack: &mut Vec<ScopeInfo>,
        ctx: &Ctx<'_>,
    ) -> Option<PlanNode> {
        let yref: Vec<&str> = yaml.iter().map(String::as_str).collect();
        let sub = |k: &[&str]| -> Vec<String> {
            yaml.iter()
                .cloned()
                .chain(k.iter().map(|s| s.to_string()))
                .collect()
        };
        let it = decl.iterate.as_ref().expect("caller checked");
        let bad = |why: String| ErrorKind::BadIterate(why);
        let y_it = sub(&["iterate"]);
        let y_it: Vec<&str> = y_it.iter().map(String::as_str).collect();
        if decl.map.is_some()
            || !decl.inputs.is_empty()
            || !decl.params.is_empty()
            || !decl.outputs.is_empty()
            || decl.concurrency.is_some()
        {
            self.err(
                &yref,
                Some(path),
                None,
                bad("an iterate scope takes `state`, `nodes`, `next` (and `as`); its outputs are its state".into()),
            );
        }
        let times = self.iterate_times(it, &y_it, path, ctx)?;
        let Some(inner) = &decl.nodes else {
            self.err(
                &yref,
                Some(path),
                None,
                bad("an iterate scope needs `nodes`".into()),
            );
            return None;
        };
        if decl.state.is_empty() {
            self.err(
                &yref,
                Some(path),
                None,
                bad("an iterate scope needs `state` (what one iteration hands the next)".into()),
            );
            return None;
        }
        let (inputs, state) = self.iterate_state(decl, yaml, path, stack, ctx);
        let index_name = decl.as_name.clone();
        let mut elements = state.clone();
        if let Some(i) = &index_name {
            if state.iter().any(|(s, _)| s == i) {
                self.err(
                    &sub(&["as"]).iter().map(String::as_str).collect::<Vec<_>>(),
                    Some(path),
                    None,
                    bad(format!("`as: {i}` names a state too")),
                );
            }
            elements.push((i.clone(), PortType::Scalar));
        }
        let keep = self.iterate_keep(it, &state, &y_it, path);
        let scope = self.scope(inner, yaml, stack, elements, ctx);
        let (next, stop) = self.iterate_next_stop(decl, it, &state, inner, yaml, path, stack, ctx);
        let mut outputs = BTreeMap::new();
        for (name, ty) in &state {
            outputs.insert(name.clone(), ty.clone());
            outputs.insert(format!("{name}_history"), PortType::list_of(ty.clone()));
        }
        Some(PlanNode {
            id: id.to_string(),
            path: path.to_string(),
            line,
            kind: PlanKind::Iterate {
                times: times as usize,
                keep,
                stop,
                index_name,
                state,
                next,
                scope,
                cache_iterations: it.cache_iterations.unwrap_or(false),
            },
            inputs,
            outputs,
        })
    }

    /// The initial state: each entry a valid name and a reference resolved outside the body.
    #[allow(clippy::type_complexity)]
    fn iterate_state(
        &mut self,
        decl: &NodeDecl,
        yaml: &[String],
        path: &str,
        stack: &[ScopeInfo],
        ctx: &Ctx<'_>,
    ) -> (Vec<(String, Ref)>, Vec<(String, PortType)>) {
        let sub = |k: &[&str]| -> Vec<String> {
            yaml.iter()
                .cloned()
                .chain(k.iter().map(|s| s.to_string()))
                .collect()
        };
        let mut inputs = Vec::new();
        let mut state: Vec<(String, PortType)> = Vec::new();
        for (name, r) in &decl.state {
            let y = sub(&["state", name]);
            let y: Vec<&str> = y.iter().map(String::as_str).collect();
            if !valid_id(name) {
                self.err(&y, Some(path), Some(name), ErrorKind::BadNodeId);
            }
            if let Some((src, ty)) =
                self.resolve(r, stack, ctx.input_types, &y, Some(path), Some(name))
            {
                inputs.push((name.clone(), src));
                state.push((name.clone(), ty));
            }
        }
        (inputs, state)
    }

    /// `times`: an integer up to `MAX_ITERATIONS`, or a graph param that is one.
    fn iterate_times(
        &mut self,
        it: &IterateDecl,
        y_it: &[&str],
        path: &str,
        ctx: &Ctx<'_>,
    ) -> Option<u64> {
        let bad = |why: String| ErrorKind::BadIterate(why);
        let times_json = match it.times.as_str().and_then(|s| s.strip_prefix('$')) {
            Some(name) => match ctx.gparams.get(name) {
                Some(v) => v.clone(),
                None => {
                    self.err(
                        y_it,
                        Some(path),
                        Some("times"),
                        ErrorKind::UnknownGraphParam {
                            name: name.to_string(),
                        },
                    );
                    return None;
                }
            },
            None => it.times.clone(),
        };
        let Some(times) = times_json.as_u64().filter(|t| *t <= MAX_ITERATIONS) else {
            self.err(
                y_it,
                Some(path),
                Some("times"),
                bad(format!(
                    "`times` must be an integer from 0 to {MAX_ITERATIONS}, got {times_json}"
                )),
            );
            return None;
        };
        Some(times)
    }

    /// `keep`: `last`, or `best_by(STATE)` naming a Scalar state.
    fn iterate_keep(
        &mut self,
        it: &IterateDecl,
        state: &[(String, PortType)],
        y_it: &[&str],
        path: &str,
    ) -> Keep {
        let bad = |why: String| ErrorKind::BadIterate(why);
        match it.keep.as_deref().map(str::trim) {
            None | Some("last") => Keep::Last,
            Some(k) => match k
                .strip_prefix("best_by(")
                .and_then(|r| r.strip_suffix(')'))
                .map(str::trim)
            {
                Some(name) => match state.iter().find(|(s, _)| s == name) {
                    Some((_, PortType::Scalar)) => Keep::BestBy(name.to_string()),
                    Some((_, t)) => {
                        self.err(
                            y_it,
                            Some(path),
                            Some("keep"),
                            bad(format!(
                                "`best_by({name})`: state `{name}` is {t}, not Scalar"
                            )),
                        );
                        Keep::Last
                    }
                    None => {
                        self.err(
                            y_it,
                            Some(path),
                            Some("keep"),
                            bad(format!("`best_by({name})` names no state")),
                        );
                        Keep::Last
                    }
                },
                None => {
                    self.err(
                        y_it,
                        Some(path),
                        Some("keep"),
                        bad(format!("`keep` is `last` or `best_by(STATE)`, not `{k}`")),
                    );
                    Keep::Last
                }
            },
        }
    }

    /// `next` (one body output per state, of the state's type) and `stop` (a body Scalar),
    /// both resolved inside the body.
    #[allow(clippy::too_many_arguments)]
    fn iterate_next_stop(
        &mut self,
        decl: &NodeDecl,
        it: &IterateDecl,
        state: &[(String, PortType)],
        inner: &IndexMap<String, NodeDecl>,
        yaml: &[String],
        path: &str,
        stack: &mut Vec<ScopeInfo>,
        ctx: &Ctx<'_>,
    ) -> (Vec<(String, Ref)>, Option<Ref>) {
        let sub = |k: &[&str]| -> Vec<String> {
            yaml.iter()
                .cloned()
                .chain(k.iter().map(|s| s.to_string()))
                .collect()
        };
        let bad = |why: String| ErrorKind::BadIterate(why);
        let y_it = sub(&["iterate"]);
        let y_it: Vec<&str> = y_it.iter().map(String::as_str).collect();
        // `next` and `stop` refer to nodes of the body.
        stack.push(self.scope_info(inner, Vec::new(), yaml));
        let own = |r: &str| {
            r.split_once('.')
                .is_some_and(|(n, _)| inner.contains_key(n))
        };
        let mut next = Vec::new();
        for (name, ty) in state {
            let Some(r) = decl.next.get(name) else {
                self.err(
                    &sub(&["next"])
                        .iter()
                        .map(String::as_str)
                        .collect::<Vec<_>>(),
                    Some(path),
                    Some(name),
                    bad(format!(
                        "state `{name}` has no `next` (the body output that replaces it)"
                    )),
                );
                continue;
            };
            let y = sub(&["next", name]);
            let y: Vec<&str> = y.iter().map(String::as_str).collect();
            if !own(r) {
                self.err(
                    &y,
                    Some(path),
                    Some(name),
                    bad(format!(
                        "`next.{name}: {r}` must name a node inside the iterate scope"
                    )),
                );
                continue;
            }
            if let Some((src, found)) = self.resolve(
                r,
                &stack[stack.len() - 1..],
                ctx.input_types,
                &y,
                Some(path),
                Some(name),
            ) {
                if &found != ty {
                    self.err(
                        &y,
                        Some(path),
                        Some(name),
                        ErrorKind::TypeMismatch {
                            expected: ty.clone(),
                            found,
                            source: r.clone(),
                        },
                    );
                }
                next.push((name.clone(), src));
            }
        }
        for name in decl.next.keys() {
            if !decl.state.contains_key(name) {
                self.err(
                    &sub(&["next", name])
                        .iter()
                        .map(String::as_str)
                        .collect::<Vec<_>>(),
                    Some(path),
                    Some(name),
                    bad(format!("`next.{name}` names no state")),
                );
            }
        }
        let stop = self.iterate_stop(it, &own, &y_it, path, stack, ctx);
        stack.pop();
        (next, stop)
    }

    /// `stop`: a Scalar output of a body node, resolved inside the body (the top of `stack`).
    fn iterate_stop(
        &mut self,
        it: &IterateDecl,
        own: &dyn Fn(&str) -> bool,
        y_it: &[&str],
        path: &str,
        stack: &[ScopeInfo],
        ctx: &Ctx<'_>,
    ) -> Option<Ref> {
        let bad = |why: String| ErrorKind::BadIterate(why);
        let mut stop = None;
        if let Some(r) = &it.stop {
            if !own(r) {
                self.err(
                    y_it,
                    Some(path),
                    Some("stop"),
                    bad(format!(
                        "`stop: {r}` must name a node inside the iterate scope"
                    )),
                );
            } else if let Some((src, found)) = self.resolve(
                r,
                &stack[stack.len() - 1..],
                ctx.input_types,
                y_it,
                Some(path),
                Some("stop"),
            ) {
                if found != PortType::Scalar {
                    self.err(
                        y_it,
                        Some(path),
                        Some("stop"),
                        ErrorKind::TypeMismatch {
                            expected: PortType::Scalar,
                            found,
                            source: r.clone(),
                        },
                    );
                }
                stop = Some(src);
            }
        }
        stop
    }

    /// Orders a scope's nodes so every node follows what it reads; reports cycles by name.
    /// `depth` is the number of scopes enclosing this one.
    fn toposort(&mut self, nodes: Vec<PlanNode>, yaml_prefix: &[String], depth: usize) -> Scope {
        let mut g = DiGraph::<usize, ()>::new();
        let idx: Vec<_> = (0..nodes.len()).map(|i| g.add_node(i)).collect();
        let by_id: HashMap<&str, usize> = nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (n.id.as_str(), i))
            .collect();
        for (i, n) in nodes.iter().enumerate() {
            let mut deps = BTreeSet::new();
            collect_deps(n, 0, &mut deps);
            for d in deps {
                if let Some(&j) = by_id.get(d.as_str()) {
                    g.add_edge(idx[j], idx[i], ());
                }
            }
        }
        let _ = depth;
        match petgraph::algo::toposort(&g, None) {
            Ok(order) => {
                let mut slots: Vec<Option<PlanNode>> = nodes.into_iter().map(Some).collect();
                Scope {
                    nodes: order
                        .into_iter()
                        .map(|ix| slots[g[ix]].take().expect("each node once"))
                        .collect(),
                }
            }
            Err(_) => {
                // Name every node on a cycle (strongly connected components of size > 1, or self loops).
                for scc in petgraph::algo::tarjan_scc(&g) {
                    let self_loop = scc.len() == 1 && g.contains_edge(scc[0], scc[0]);
                    if scc.len() > 1 || self_loop {
                        let mut names: Vec<String> =
                            scc.iter().map(|ix| nodes[g[*ix]].path.clone()).collect();
                        names.sort();
                        names.push(names[0].clone());
                        let first = names[0].rsplit('/').next().unwrap_or_default().to_string();
                        let mut y: Vec<&str> = yaml_prefix.iter().map(String::as_str).collect();
                        y.extend(["nodes", first.as_str()]);
                        let node = names[0].clone();
                        self.err(&y, Some(&node), None, ErrorKind::Cycle { nodes: names });
                    }
                }
                Scope { nodes }
            }
        }
    }
}

struct Ctx<'a> {
    gparams: &'a BTreeMap<String, Json>,
    node_overrides: &'a BTreeMap<Vec<String>, BTreeMap<String, Json>>,
    input_types: &'a HashMap<String, PortType>,
}

fn node_path(yaml_prefix: &[String], id: &str) -> String {
    // yaml_prefix is [nodes, a, nodes, b, ...]: the node ids are every second element.
    let mut parts: Vec<&str> = yaml_prefix
        .iter()
        .skip(1)
        .step_by(2)
        .map(String::as_str)
        .collect();
    parts.push(id);
    parts.join("/")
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

/// Names of same-scope nodes that `n` (or anything nested in it) reads, where `level` is how
/// deep below that scope the reference sits.
fn collect_deps(n: &PlanNode, level: usize, out: &mut BTreeSet<String>) {
    for (_, r) in &n.inputs {
        if let Ref::Node { up, node, .. } = r {
            if *up == level {
                out.insert(node.clone());
            }
        }
    }
    if let Some(scope) = n.kind.body() {
        for inner in &scope.nodes {
            collect_deps(inner, level + 1, out);
        }
    }
}

fn hash_scope(s: &Scope, key: &mut KeyBuilder) {
    for n in &s.nodes {
        key.field("node", n.path.as_bytes());
        for (p, r) in &n.inputs {
            key.field("in", format!("{p}={r:?}").as_bytes());
        }
        match &n.kind {
            PlanKind::Task {
                type_name,
                params,
                cache,
                reg,
            } => {
                key.field("type", type_name.as_bytes());
                key.field("version", reg.manifest().version.as_bytes());
                key.field("params", params.canonical_json().as_bytes());
                key.field("cache", &[*cache as u8]);
            }
            PlanKind::Map {
                as_name,
                scope,
                gather,
                concurrency,
                ..
            } => {
                key.field("map", as_name.as_bytes());
                key.field("concurrency", format!("{concurrency:?}").as_bytes());
                for (p, r) in gather {
                    key.field("gather", format!("{p}={r:?}").as_bytes());
                }
                hash_scope(scope, key);
            }
            PlanKind::Iterate {
                times,
                keep,
                stop,
                index_name,
                state,
                next,
                scope,
                cache_iterations,
            } => {
                key.field("iterate", &(*times as u64).to_le_bytes());
                key.field("keep", keep.to_string().as_bytes());
                key.field("stop", format!("{stop:?}").as_bytes());
                key.field("index", format!("{index_name:?}").as_bytes());
                key.field("cache_iterations", &[*cache_iterations as u8]);
                for (s, t) in state {
                    key.field("state", format!("{s}:{t}").as_bytes());
                }
                for (s, r) in next {
                    key.field("next", format!("{s}={r:?}").as_bytes());
                }
                hash_scope(scope, key);
            }
        }
    }
}
