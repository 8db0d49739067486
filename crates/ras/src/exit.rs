//! Exit codes, so scripts and schedulers can tell a usage mistake from a failed node.
//!
//! | code | meaning |
//! |------|---------|
//! | 0    | success (also a run with degraded nodes: see `run.json`) |
//! | 1    | error before or outside a run: bad graph, config or input, I/O |
//! | 2    | usage error: the command line itself is wrong (clap's convention) |
//! | 3    | a run finished with failed nodes |
//! | 130  | interrupted by Ctrl-C or SIGTERM (everything finished is cached) |

use std::fmt;

pub const ERROR: u8 = 1;
pub const USAGE: u8 = 2;
pub const NODE_FAILED: u8 = 3;
pub const INTERRUPTED: u8 = 130;

/// A mistake in the command line that clap cannot see (a malformed `--set`, an `--input` that
/// names no graph input): exits with [`USAGE`].
#[derive(Debug)]
pub struct Usage(pub String);

impl fmt::Display for Usage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

pub fn usage(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(Usage(message.into()))
}

/// The error and its causes, each printed once: many library errors repeat their source's text
/// in their own message, and `{:#}` would print it again.
pub fn render(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

pub fn code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<Usage>().is_some()) {
        USAGE
    } else {
        ERROR
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_are_printed_once() {
        let io = std::io::Error::other("disk full");
        let e = anyhow::Error::new(io)
            .context("cannot write x.glb: disk full")
            .context("writing graph output `files`");
        assert_eq!(
            render(&e),
            "writing graph output `files`: cannot write x.glb: disk full"
        );
        assert_eq!(code(&e), ERROR);
        assert_eq!(code(&usage("--set `k`: expected KEY=VALUE")), USAGE);
    }
}
