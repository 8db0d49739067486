//! `type:` nodes: a task of a registered node type, its inputs checked port by port against
//! the manifest and its params substituted, overridden and validated.

use ras_plugin_api::abi::NodeManifest;

use super::scope::ScopeInfo;
use super::{Ctx, ErrorKind, Validator};
use crate::graph::model::NodeDecl;
use crate::graph::plan::{PlanKind, PlanNode, Ref};
use crate::params::{self, ParamError, Params};

impl Validator<'_> {
    /// A `type:` node: a task of a registered node type.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn type_node(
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
    pub(super) fn task_inputs(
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
    pub(super) fn task_params(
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
}
