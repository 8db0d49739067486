//! Scopes: the nodes of the graph, of a `map` body or of an `iterate` body. A scope is checked
//! node by node against what its enclosing scopes expose ([`ScopeInfo`]), then ordered.

use std::collections::{BTreeMap, HashMap};

use indexmap::IndexMap;
use ras_plugin_api::PortType;

use super::{Ctx, ErrorKind, ValidationError, Validator};
use crate::graph::model::NodeDecl;
use crate::graph::plan::{PlanNode, Scope};

/// What validation knows of a scope while checking references into it.
pub(super) struct ScopeInfo {
    /// Node id -> output port -> type.
    pub(super) outputs: HashMap<String, BTreeMap<String, PortType>>,
    /// Names a `$name` reference finds here: a map's element, an iterate scope's state and
    /// index.
    pub(super) elements: Vec<(String, PortType)>,
}

pub(super) fn valid_id(id: &str) -> bool {
    let mut chars = id.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

pub(super) fn node_path(yaml_prefix: &[String], id: &str) -> String {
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

impl Validator<'_> {
    /// Output types of the nodes of one scope (structural: a map's outputs depend only on its
    /// own body, so no ordering is needed).
    pub(super) fn scope_info(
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

    pub(super) fn decl_outputs(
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

    pub(super) fn scope(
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

    pub(super) fn node(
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
}
