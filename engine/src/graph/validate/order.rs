//! Ordering and hashing: a scope's nodes sorted so each follows what it reads (cycles reported
//! by name), and the plan's structural hash (no source text or line numbers enter it).

use std::collections::{BTreeSet, HashMap};

use petgraph::graph::DiGraph;

use super::{ErrorKind, Validator};
use crate::graph::plan::{PlanKind, PlanNode, Ref, Scope};
use crate::hash::KeyBuilder;

/// Names of same-scope nodes that `n` (or anything nested in it) reads, where `level` is how
/// deep below that scope the reference sits.
pub(super) fn collect_deps(n: &PlanNode, level: usize, out: &mut BTreeSet<String>) {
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

pub(super) fn hash_scope(s: &Scope, key: &mut KeyBuilder) {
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

impl Validator<'_> {
    /// Orders a scope's nodes so every node follows what it reads; reports cycles by name.
    /// `depth` is the number of scopes enclosing this one.
    pub(super) fn toposort(
        &mut self,
        nodes: Vec<PlanNode>,
        yaml_prefix: &[String],
        depth: usize,
    ) -> Scope {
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
