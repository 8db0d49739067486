//! What validation reports: an [`ErrorKind`] plus where it is (file, line, node path, port),
//! collected into [`ValidationErrors`] so one run shows every problem, not just the first.

use std::fmt;
use std::path::PathBuf;

use ras_plugin_api::PortType;

use crate::params::ParamError;

/// What went wrong, without the location (see [`ValidationError`]).
#[derive(Clone, Debug, PartialEq)]
pub enum ErrorKind {
    /// The graph file (or a base it extends) could not be read.
    Read(String),
    /// The YAML does not parse, or has a shape the format does not allow (an unknown key).
    Syntax(String),
    /// `version:` is not 1.
    UnsupportedVersion(u32),
    /// `type:` names no registered node type.
    UnknownNodeType {
        /// The name as written.
        type_name: String,
        /// Registered names close to it, for "did you mean".
        suggestions: Vec<String>,
    },
    /// An input port the node type does not have.
    UnknownPort {
        /// The port as written.
        port: String,
        /// The type's input ports with their types.
        known: Vec<String>,
    },
    /// A required input port left unconnected.
    MissingInput {
        /// The port.
        port: String,
        /// Its type.
        ty: PortType,
    },
    /// A reference whose type differs from the port's (types match exactly; no coercion).
    TypeMismatch {
        /// The port's type.
        expected: PortType,
        /// The type of what the reference names.
        found: PortType,
        /// The reference as written.
        source: String,
    },
    /// Nodes of one scope that read each other in a loop (loops are `iterate` scopes).
    Cycle {
        /// The node paths around the cycle, the first repeated at the end.
        nodes: Vec<String>,
    },
    /// Two nodes of one scope with the same id.
    DuplicateNode,
    /// A node param that its type's spec refuses.
    Param(ParamError),
    /// A `$name` param value naming no graph param.
    UnknownGraphParam {
        /// The name after `$`.
        name: String,
    },
    /// A reference that names nothing in scope, or is not `node.port` / `$name`.
    BadReference {
        /// The reference as written.
        reference: String,
        /// What it failed to find.
        reason: String,
    },
    /// A port type name that does not parse (under `inputs:`).
    BadType(String),
    /// A node that is not a well-formed task or `map` (keys of the other kind, no body, ...).
    BadMap(String),
    /// An `iterate` scope that is not well formed.
    BadIterate(String),
    /// An overlay (`extends`, `replace`, `remove`, `rewire`, `add`) that does not apply to its
    /// base.
    BadExtends(String),
    /// A node id with characters other than letters, digits, `_` and `-`.
    BadNodeId,
    /// A `--set` / config `set:` override naming no graph param or node.
    BadOverride {
        /// The override key as given.
        key: String,
        /// What it failed to find.
        reason: String,
    },
    /// A key written twice in one mapping (YAML parsers silently keep the last one).
    DuplicateKey {
        /// `parent.key`.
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
    /// The file that holds the mistake (for an overlay, the base or the overlay).
    pub file: PathBuf,
    /// 1-based line, when the locator can place it (else the nearest parent key's).
    pub line: Option<usize>,
    /// Node path (`objects/pose`).
    pub node: Option<String>,
    /// The port or output involved, if any.
    pub port: Option<String>,
    /// What is wrong.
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
pub struct ValidationErrors(
    /// At least one error.
    pub Vec<ValidationError>,
);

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
    /// The kinds alone, in order (what tests usually compare).
    pub fn kinds(&self) -> Vec<&ErrorKind> {
        self.0.iter().map(|e| &e.kind).collect()
    }
}
