//! References: `node.port` (an output in this scope or an enclosing one, inner names shadowing
//! outer ones) and `$name` (a map element, an iterate state or index, or a graph input).

use std::collections::HashMap;

use ras_plugin_api::PortType;

use super::scope::ScopeInfo;
use super::{ErrorKind, Validator};
use crate::graph::plan::Ref;

impl Validator<'_> {
    pub(super) fn resolve(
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
}
