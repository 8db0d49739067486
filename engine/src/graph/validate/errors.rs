//! What validation reports: an [`ErrorKind`] plus where it is (file, line, node path, port),
//! collected into [`ValidationErrors`] so one run shows every problem, not just the first.

use std::fmt;
use std::path::PathBuf;

use ras_plugin_api::PortType;

use crate::params::ParamError;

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
