//! `map:` nodes: a body run once per element of a `List<T>`, its element bound by `as:`, its
//! `outputs` gathered into `List`s.

use std::collections::BTreeMap;

use indexmap::IndexMap;
use ras_plugin_api::PortType;

use super::scope::ScopeInfo;
use super::{Ctx, ErrorKind, Validator};
use crate::graph::model::NodeDecl;
use crate::graph::plan::{PlanKind, PlanNode, Ref};

impl Validator<'_> {
    /// A `map:` node: its body validated once per element type, with the element bound to
    /// `as` and the gathered outputs resolved inside the body.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn map_node(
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
    pub(super) fn map_gather(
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
}
