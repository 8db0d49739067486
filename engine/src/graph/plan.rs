//! A validated graph, ready to run.

use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;

use ras_plugin_api::PortType;

use crate::hash::Digest;
use crate::params::Params;
use crate::registry::Registered;

/// Where a node input comes from. `up` counts enclosing scopes: 0 is the scope of the node that
/// holds the reference, 1 its parent, and so on, so the executor resolves references by walking
/// up its environment chain without name lookups across scopes.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Ref {
    /// `$name` naming a graph input (bound by `ras run --input`).
    GraphInput(String),
    /// `$name` naming a map element, an iterate state or an iterate index, `up` scopes out.
    Element {
        /// Scopes between the reference and the one that binds the name.
        up: usize,
        /// The bound name.
        name: String,
    },
    /// `node.port`: an output of a node `up` scopes out.
    Node {
        /// Scopes between the reference and the node's scope.
        up: usize,
        /// The node's id in its scope.
        node: String,
        /// Its output port.
        port: String,
    },
}

/// A validated graph: every type resolved, every reference typed, every param checked, each
/// scope's nodes in an order where a node follows what it reads. Running it cannot fail
/// validation-style errors; only nodes can fail.
#[derive(Clone)]
pub struct Plan {
    /// The graph file it was loaded from (the most derived one, for overlays).
    pub file: PathBuf,
    /// The graph's `description`.
    pub description: String,
    /// Graph inputs and their types, in declaration order.
    pub inputs: Vec<(String, PortType)>,
    /// The top-level scope.
    pub root: Scope,
    /// Graph outputs and what produces them.
    pub outputs: Vec<PlanOutput>,
    /// Hash of the validated graph (types, params after overrides, wiring), for provenance.
    pub graph_hash: Digest,
}

/// One graph output.
#[derive(Clone, Debug)]
pub struct PlanOutput {
    /// Its name under `outputs:`.
    pub name: String,
    /// The root-scope reference it reads (`up` 0).
    pub source: Ref,
    /// Its type.
    pub ty: PortType,
}

/// The nodes of one scope in a topological order.
#[derive(Clone, Default)]
pub struct Scope {
    /// In dependency order (validation refused cycles).
    pub nodes: Vec<PlanNode>,
}

/// One node of a scope: a task, a `map` or an `iterate`, with its resolved wiring.
#[derive(Clone)]
pub struct PlanNode {
    /// Id within its scope, as written.
    pub id: String,
    /// Slash-separated path from the root (`objects/pose`), unique in the plan.
    pub path: String,
    /// Source line of its declaration, for run-time errors.
    pub line: Option<usize>,
    /// What it is and runs.
    pub kind: PlanKind,
    /// Input port -> where its value comes from (a map's list is input `map`).
    pub inputs: Vec<(String, Ref)>,
    /// Output port -> type (for a map, `List` of the gathered type; for an iterate, the state).
    pub outputs: BTreeMap<String, PortType>,
}

/// What a plan node does.
#[derive(Clone)]
pub enum PlanKind {
    /// A run of a registered node type.
    Task {
        /// The node type name.
        type_name: String,
        /// The registration (implementation, build id, origin).
        reg: Registered,
        /// Validated params with defaults and overrides applied.
        params: Params,
        /// Whether results are cached (`cache: false` in the graph, or a non-cacheable type, turns it
        /// off).
        cache: bool,
    },
    /// A body run once per element of a list, elements in parallel up to `concurrency`.
    Map {
        /// The `List` it fans out over.
        over: Ref,
        /// Name of the element inside the body (`$as_name`).
        as_name: String,
        /// The body.
        scope: Scope,
        /// Gathered output port -> body output it collects.
        gather: Vec<(String, Ref)>,
        /// Elements in flight at once (`None`: the config's `objects.concurrency`).
        concurrency: Option<usize>,
    },
    /// A loop: the body runs `times` times in order; the node's inputs are the initial state
    /// (port = state name), its outputs each state's kept value and `<state>_history`.
    Iterate {
        /// How many iterations at most (`stop` can end it earlier).
        times: usize,
        /// Which state becomes the result.
        keep: Keep,
        /// A Scalar output of the body (`up` 0 = the body) that ends the loop when non-zero.
        stop: Option<Ref>,
        /// Name of the iteration index element inside the body (`as:`).
        index_name: Option<String>,
        /// State name and type, in declaration order.
        state: Vec<(String, PortType)>,
        /// State name -> body output giving the next iteration's state.
        next: Vec<(String, Ref)>,
        /// The body, run once per iteration.
        scope: Scope,
        /// Whether every inner node run of every iteration is cached (default: only the scope's
        /// result).
        cache_iterations: bool,
    },
}

/// Which state of an `iterate` scope becomes its result.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Keep {
    /// The state after the last completed iteration.
    Last,
    /// The state with the largest value of this Scalar state (earliest on ties).
    BestBy(String),
}

impl std::fmt::Display for Keep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Keep::Last => write!(f, "last"),
            Keep::BestBy(s) => write!(f, "best_by({s})"),
        }
    }
}

impl PlanKind {
    /// The body of a `map` or `iterate` scope.
    pub fn body(&self) -> Option<&Scope> {
        match self {
            PlanKind::Task { .. } => None,
            PlanKind::Map { scope, .. } | PlanKind::Iterate { scope, .. } => Some(scope),
        }
    }
}

impl Scope {
    /// The nodes of this body that `roots` (references from the body's own level, `up` 0) need,
    /// directly or through other nodes of the body, nested scopes included.
    pub fn needed_by<'a>(&self, roots: impl IntoIterator<Item = &'a Ref>) -> HashSet<String> {
        let mut needed = HashSet::new();
        let mut todo: Vec<String> = roots
            .into_iter()
            .filter_map(|r| match r {
                Ref::Node { up: 0, node, .. } => Some(node.clone()),
                _ => None,
            })
            .collect();
        while let Some(id) = todo.pop() {
            if !needed.insert(id.clone()) {
                continue;
            }
            if let Some(n) = self.nodes.iter().find(|n| n.id == id) {
                refs_to_level(n, 0, &mut todo);
            }
        }
        needed
    }

    /// The body of an `iterate` scope with only the nodes its `next` state and `stop` read:
    /// an iteration's only results are those, so a node a rewiring bypassed (the matcher when
    /// `solve.icp` replaces `solve.umeyama`) is neither run nor part of the scope's cache key.
    pub fn live_iterate_body(&self, next: &[(String, Ref)], stop: Option<&Ref>) -> Scope {
        let needed = self.needed_by(next.iter().map(|(_, r)| r).chain(stop));
        Scope {
            nodes: self
                .nodes
                .iter()
                .filter(|n| needed.contains(&n.id))
                .cloned()
                .collect(),
        }
    }
}

/// Ids of the nodes at `level` scopes above `n`'s own (0 = its scope) that `n` reads, nested
/// scopes included.
fn refs_to_level(n: &PlanNode, level: usize, out: &mut Vec<String>) {
    for (_, r) in &n.inputs {
        if let Ref::Node { up, node, .. } = r {
            if *up == level {
                out.push(node.clone());
            }
        }
    }
    match &n.kind {
        PlanKind::Task { .. } => {}
        // A map's `over` is among its inputs; its gathers name nodes of its own body.
        PlanKind::Map { scope, .. } => {
            for m in &scope.nodes {
                refs_to_level(m, level + 1, out);
            }
        }
        PlanKind::Iterate {
            next, stop, scope, ..
        } => {
            for r in next.iter().map(|(_, r)| r).chain(stop) {
                if let Ref::Node { up, node, .. } = r {
                    if *up == level + 1 {
                        out.push(node.clone());
                    }
                }
            }
            for m in &scope.nodes {
                refs_to_level(m, level + 1, out);
            }
        }
    }
}

impl Plan {
    /// Number of task nodes, counting each map body once.
    pub fn task_count(&self) -> usize {
        fn count(s: &Scope) -> usize {
            s.nodes
                .iter()
                .map(|n| match &n.kind {
                    PlanKind::Task { .. } => 1,
                    PlanKind::Map { scope, .. } | PlanKind::Iterate { scope, .. } => count(scope),
                })
                .sum()
        }
        count(&self.root)
    }

    /// Graphviz DOT of the plan: maps become clusters, edges carry port names and types.
    pub fn to_dot(&self) -> String {
        let mut out = String::from(
            "digraph pipeline {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n",
        );
        for (name, ty) in &self.inputs {
            out.push_str(&format!(
                "  \"in:{name}\" [shape=ellipse, label=\"{name}\\n{ty}\"];\n"
            ));
        }
        let mut scopes: Vec<String> = Vec::new();
        dot_scope(&self.root, &mut scopes, &mut out, 1);
        for o in &self.outputs {
            out.push_str(&format!(
                "  \"out:{}\" [shape=ellipse, label=\"{}\\n{}\"];\n",
                o.name, o.name, o.ty
            ));
            out.push_str(&format!(
                "  {} -> \"out:{}\";\n",
                dot_source(&o.source, &scopes),
                o.name
            ));
        }
        out.push_str("}\n");
        out
    }

    /// A plain-text outline of the plan for terminals.
    pub fn to_text(&self) -> String {
        let mut out = format!("graph {}\n", self.file.display());
        if !self.description.is_empty() {
            out.push_str(&format!("  {}\n", self.description));
        }
        for (n, t) in &self.inputs {
            out.push_str(&format!("  input  ${n}: {t}\n"));
        }
        text_scope(&self.root, 1, &mut out);
        for o in &self.outputs {
            out.push_str(&format!(
                "  output {}: {} <- {}\n",
                o.name,
                o.ty,
                ref_text(&o.source)
            ));
        }
        out
    }
}

/// What `ras graph diff` compares of one node: its kind (type, or scope shape), params and
/// wiring, each as text.
fn facets(n: &PlanNode) -> BTreeMap<String, String> {
    let mut f = BTreeMap::new();
    match &n.kind {
        PlanKind::Task {
            type_name, params, ..
        } => {
            f.insert("type".into(), type_name.clone());
            f.insert("params".into(), params.canonical_json());
        }
        PlanKind::Map {
            as_name, gather, ..
        } => {
            f.insert("type".into(), "map".into());
            f.insert("as".into(), format!("${as_name}"));
            for (p, r) in gather {
                f.insert(format!("output {p}"), ref_text(r));
            }
        }
        PlanKind::Iterate {
            times,
            keep,
            stop,
            next,
            ..
        } => {
            f.insert("type".into(), "iterate".into());
            f.insert("times".into(), times.to_string());
            f.insert("keep".into(), keep.to_string());
            if let Some(s) = stop {
                f.insert("stop".into(), ref_text(s));
            }
            for (s, r) in next {
                f.insert(format!("next {s}"), ref_text(r));
            }
        }
    }
    for (p, r) in &n.inputs {
        f.insert(format!("input {p}"), ref_text(r));
    }
    f
}

fn collect_facets(s: &Scope, out: &mut BTreeMap<String, BTreeMap<String, String>>) {
    for n in &s.nodes {
        out.insert(n.path.clone(), facets(n));
        if let Some(body) = n.kind.body() {
            collect_facets(body, out);
        }
    }
}

impl Plan {
    /// What changed from `self` to `other`, node by node (`+` added, `-` removed, `~` changed
    /// with each changed facet), then graph outputs. Empty when the plans agree.
    pub fn diff(&self, other: &Plan) -> Vec<String> {
        let (mut a, mut b) = (BTreeMap::new(), BTreeMap::new());
        collect_facets(&self.root, &mut a);
        collect_facets(&other.root, &mut b);
        let mut out = Vec::new();
        for (path, fa) in &a {
            match b.get(path) {
                None => out.push(format!("- {path} [{}]", fa["type"])),
                Some(fb) if fa != fb => {
                    let kind = if fa["type"] != fb["type"] {
                        "replaced"
                    } else {
                        "changed"
                    };
                    out.push(format!("~ {path} ({kind})"));
                    let keys: std::collections::BTreeSet<&String> =
                        fa.keys().chain(fb.keys()).collect();
                    for k in keys {
                        let (x, y) = (fa.get(k), fb.get(k));
                        if x != y {
                            let show =
                                |v: Option<&String>| v.cloned().unwrap_or_else(|| "(none)".into());
                            out.push(format!("    {k}: {} -> {}", show(x), show(y)));
                        }
                    }
                }
                Some(_) => {}
            }
        }
        for (path, fb) in &b {
            if !a.contains_key(path) {
                out.push(format!("+ {path} [{}]", fb["type"]));
            }
        }
        let outs = |p: &Plan| -> BTreeMap<String, String> {
            p.outputs
                .iter()
                .map(|o| (o.name.clone(), ref_text(&o.source)))
                .collect()
        };
        let (oa, ob) = (outs(self), outs(other));
        for (k, v) in &oa {
            match ob.get(k) {
                None => out.push(format!("- output {k} <- {v}")),
                Some(w) if w != v => out.push(format!("~ output {k}: {v} -> {w}")),
                _ => {}
            }
        }
        for (k, w) in &ob {
            if !oa.contains_key(k) {
                out.push(format!("+ output {k} <- {w}"));
            }
        }
        out
    }
}

fn ref_text(r: &Ref) -> String {
    match r {
        Ref::GraphInput(n) => format!("${n}"),
        Ref::Element { name, .. } => format!("${name}"),
        Ref::Node { node, port, .. } => format!("{node}.{port}"),
    }
}

fn text_scope(s: &Scope, depth: usize, out: &mut String) {
    let pad = "  ".repeat(depth);
    for n in &s.nodes {
        match &n.kind {
            PlanKind::Task {
                type_name, params, ..
            } => {
                out.push_str(&format!(
                    "{pad}{} [{}] {}\n",
                    n.id,
                    type_name,
                    params.canonical_json()
                ));
            }
            PlanKind::Map {
                over,
                as_name,
                scope,
                ..
            } => {
                out.push_str(&format!(
                    "{pad}{} [map over {} as ${}]\n",
                    n.id,
                    ref_text(over),
                    as_name
                ));
                text_scope(scope, depth + 1, out);
            }
            PlanKind::Iterate {
                times,
                keep,
                scope,
                next,
                stop,
                ..
            } => {
                out.push_str(&format!("{pad}{} [iterate x{times}, keep {keep}]\n", n.id));
                text_scope(scope, depth + 1, out);
                let live = scope.needed_by(next.iter().map(|(_, r)| r).chain(stop.as_ref()));
                for m in scope.nodes.iter().filter(|m| !live.contains(&m.id)) {
                    out.push_str(&format!(
                        "{pad}    ({} is unused: neither the next state nor stop reads it, so it is not run)\n",
                        m.id
                    ));
                }
                for (s, r) in next {
                    out.push_str(&format!("{pad}    next ${s} <- {}\n", ref_text(r)));
                }
            }
        }
        for (port, r) in &n.inputs {
            out.push_str(&format!("{pad}    <- {port}: {}\n", ref_text(r)));
        }
        for (port, ty) in &n.outputs {
            out.push_str(&format!("{pad}    -> {port}: {ty}\n"));
        }
    }
}

fn dot_source(r: &Ref, scopes: &[String]) -> String {
    match r {
        Ref::GraphInput(n) => format!("\"in:{n}\""),
        Ref::Element { up, name } => {
            let s = scopes
                .len()
                .checked_sub(*up)
                .map(|i| scopes[..i].join("/"))
                .unwrap_or_default();
            format!("\"{s}/${name}\"")
        }
        Ref::Node { up, node, .. } => {
            let prefix = scopes
                .len()
                .checked_sub(*up)
                .map(|i| scopes[..i].join("/"))
                .unwrap_or_default();
            if prefix.is_empty() {
                format!("\"{node}\"")
            } else {
                format!("\"{prefix}/{node}\"")
            }
        }
    }
}

fn dot_scope(s: &Scope, scopes: &mut Vec<String>, out: &mut String, depth: usize) {
    let pad = "  ".repeat(depth);
    for n in &s.nodes {
        let me = format!("\"{}\"", n.path);
        match &n.kind {
            PlanKind::Task { type_name, .. } => {
                out.push_str(&format!(
                    "{pad}{me} [label=\"{}\\n{}\"];\n",
                    n.id, type_name
                ));
            }
            PlanKind::Map {
                over,
                as_name,
                scope,
                gather,
                ..
            } => {
                out.push_str(&format!(
                    "{pad}subgraph \"cluster_{}\" {{\n{pad}  label=\"map {} as ${}\";\n",
                    n.path, n.id, as_name
                ));
                out.push_str(&format!(
                    "{pad}  \"{}/${as_name}\" [shape=ellipse, label=\"${as_name}\"];\n",
                    n.path
                ));
                out.push_str(&format!(
                    "{pad}  {me} [shape=folder, label=\"{} (gather)\"];\n",
                    n.id
                ));
                scopes.push(n.id.clone());
                dot_scope(scope, scopes, out, depth + 1);
                for (port, r) in gather {
                    out.push_str(&format!(
                        "{pad}  {} -> {me} [label=\"{port}\"];\n",
                        dot_source(r, scopes)
                    ));
                }
                scopes.pop();
                out.push_str(&format!("{pad}}}\n"));
                out.push_str(&format!(
                    "{pad}{} -> \"{}/${as_name}\";\n",
                    dot_source(over, scopes),
                    n.path
                ));
            }
            PlanKind::Iterate {
                times,
                keep,
                index_name,
                state,
                next,
                scope,
                ..
            } => {
                out.push_str(&format!(
                    "{pad}subgraph \"cluster_{}\" {{\n{pad}  label=\"iterate {} x{times}, keep {keep}\";\n{pad}  style=dashed;\n",
                    n.path, n.id
                ));
                for name in state.iter().map(|(s, _)| s).chain(index_name.iter()) {
                    out.push_str(&format!(
                        "{pad}  \"{}/${name}\" [shape=ellipse, label=\"${name}\"];\n",
                        n.path
                    ));
                }
                out.push_str(&format!(
                    "{pad}  {me} [shape=folder, label=\"{} (keep {keep})\"];\n",
                    n.id
                ));
                scopes.push(n.id.clone());
                dot_scope(scope, scopes, out, depth + 1);
                for (s, r) in next {
                    out.push_str(&format!(
                        "{pad}  {} -> \"{}/${s}\" [label=\"next\", style=dashed, constraint=false];\n",
                        dot_source(r, scopes),
                        n.path
                    ));
                    out.push_str(&format!(
                        "{pad}  {} -> {me} [label=\"{s}\"];\n",
                        dot_source(r, scopes)
                    ));
                }
                scopes.pop();
                out.push_str(&format!("{pad}}}\n"));
                for (s, r) in &n.inputs {
                    out.push_str(&format!(
                        "{pad}{} -> \"{}/${s}\" [label=\"initial\"];\n",
                        dot_source(r, scopes),
                        n.path
                    ));
                }
            }
        }
        if let PlanKind::Task { .. } = n.kind {
            for (port, r) in &n.inputs {
                out.push_str(&format!(
                    "{pad}{} -> {me} [label=\"{port}\"];\n",
                    dot_source(r, scopes)
                ));
            }
        }
    }
}

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan")
            .field("file", &self.file)
            .field("tasks", &self.task_count())
            .field("hash", &self.graph_hash)
            .finish()
    }
}
