//! `iterate` scopes: a body run K times in order, each iteration reading the previous one's
//! state; the initial state resolves outside the body, `next` and `stop` inside it.

use std::collections::BTreeMap;

use indexmap::IndexMap;
use ras_plugin_api::PortType;

use super::bounds::MAX_ITERATIONS;
use super::scope::{valid_id, ScopeInfo};
use super::{Ctx, ErrorKind, Validator};
use crate::graph::model::{IterateDecl, NodeDecl};
use crate::graph::plan::{Keep, PlanKind, PlanNode, Ref};

impl Validator<'_> {
    /// An `iterate` scope: the initial state resolves outside the body, `next` and `stop`
    /// inside it, and each state's type is checked on both sides like a port.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn iterate(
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
    pub(super) fn iterate_state(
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
    pub(super) fn iterate_times(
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
    pub(super) fn iterate_keep(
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
    pub(super) fn iterate_next_stop(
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
    pub(super) fn iterate_stop(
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
}
