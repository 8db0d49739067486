//! What a run did: one record per node run, written as `run.json` and printed as a table.
//!
//! `run.json` schema (version 1):
//!
//! ```json
//! { "schema": "ras.run/1", "graph": "graphs/replicate.yaml", "graph_hash": "…",
//!   "status": "ok" | "degraded" | "failed" | "interrupted", "seconds": 12.3,
//!   "nodes": [ { "id": "objects/pose", "object": "3", "type": "align.render_match_optimize",
//!                "status": "computed" | "cached" | "degraded" | "failed" | "skipped",
//!                "seconds": 0.42, "error": null } ] }
//! ```
//!
//! `skipped` marks a node that did not run because something it reads failed. `degraded` marks
//! a node that fell back (its `error` says why): its output was used but not cached as good. For a `cached`
//! node, `seconds` is the lookup time and `saved_seconds` the original compute time.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// How one node run ended (`status` in `run.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeStatus {
    /// Ran and stored its outputs.
    Computed,
    /// Its outputs came from the cache; nothing ran.
    Cached,
    /// Computed, but by a fallback: used by this run, not stored as a cache hit.
    Degraded,
    /// Returned an error (the record's `error`).
    Failed,
    /// Did not run because something it reads failed.
    Skipped,
}

/// One node run: a node outside maps runs once, one inside a `map` once per object.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct NodeRecord {
    /// Node path (`objects/pose`).
    pub id: String,
    /// The map element's object id, for runs inside a `map`.
    pub object: Option<String>,
    /// Node type name.
    #[serde(rename = "type")]
    pub type_name: String,
    /// How the run ended.
    pub status: NodeStatus,
    /// Wall-clock seconds of the run (for a cache hit, of the lookup).
    pub seconds: f64,
    /// For a cache hit: the seconds the original computation took.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saved_seconds: Option<f64>,
    /// The error message, for failed or degraded runs.
    #[serde(default)]
    pub error: Option<String>,
}

/// How the whole run ended (`status` in `run.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    /// Every node computed or cached.
    Ok,
    /// Every node ran, but at least one fell back (its record says why); rerun to retry.
    Degraded,
    /// At least one node failed (under `on_failure: continue` the other objects still ran).
    Failed,
    /// Stopped by Ctrl-C before every node ran.
    Interrupted,
}

/// Everything `run.json` holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunReport {
    /// Format tag, `ras.run/1`.
    pub schema: String,
    /// The graph file, as given on the command line.
    pub graph: String,
    /// The validated plan's hash (`ras graph check` prints its short form).
    pub graph_hash: String,
    /// How the run ended.
    pub status: RunStatus,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
    /// One record per node run.
    pub nodes: Vec<NodeRecord>,
}

impl RunReport {
    /// Node runs that ended with `status`.
    pub fn count(&self, status: NodeStatus) -> usize {
        self.nodes.iter().filter(|n| n.status == status).count()
    }

    /// Writes `run.json` atomically.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let tmp = path.with_extension("json.tmp");
        let r = std::fs::write(
            &tmp,
            serde_json::to_vec_pretty(self).map_err(std::io::Error::other)?,
        )
        .and_then(|_| std::fs::rename(&tmp, path));
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r
    }

    /// The end-of-run table: one row per node type and status (objects aggregated), sorted by
    /// time, then totals. Rows for single nodes name them; fanned-out rows give counts.
    pub fn summary_table(&self) -> String {
        use std::collections::BTreeMap;
        #[derive(Default)]
        struct Row {
            runs: usize,
            computed: usize,
            cached: usize,
            degraded: usize,
            failed: usize,
            skipped: usize,
            seconds: f64,
            saved: f64,
        }
        let mut rows: BTreeMap<String, Row> = BTreeMap::new();
        for n in &self.nodes {
            let r = rows.entry(n.id.clone()).or_default();
            r.runs += 1;
            r.seconds += n.seconds;
            r.saved += n.saved_seconds.unwrap_or(0.0);
            match n.status {
                NodeStatus::Computed => r.computed += 1,
                NodeStatus::Degraded => {
                    r.computed += 1;
                    r.degraded += 1
                }
                NodeStatus::Cached => r.cached += 1,
                NodeStatus::Failed => r.failed += 1,
                NodeStatus::Skipped => r.skipped += 1,
            }
        }
        let width = rows.keys().map(|k| k.len()).max().unwrap_or(4).max(4);
        let mut out = format!(
            "{:<width$}  {:>5}  {:>8}  {:>6}  {:>6}  {:>9}  {:>9}\n",
            "node", "runs", "computed", "cached", "failed", "time (s)", "saved (s)"
        );
        let mut sorted: Vec<_> = rows.into_iter().collect();
        sorted.sort_by(|a, b| b.1.seconds.total_cmp(&a.1.seconds));
        for (id, r) in &sorted {
            let mut failed = if r.skipped > 0 {
                format!("{}+{}s", r.failed, r.skipped)
            } else {
                r.failed.to_string()
            };
            if r.degraded > 0 {
                failed.push_str(&format!("+{}d", r.degraded));
            }
            out.push_str(&format!(
                "{:<width$}  {:>5}  {:>8}  {:>6}  {:>6}  {:>9.3}  {:>9.3}\n",
                id, r.runs, r.computed, r.cached, failed, r.seconds, r.saved
            ));
        }
        out.push_str(&format!(
            "{} node runs: {} computed, {} cached, {} degraded, {} failed, {} skipped; {:.2} s wall\n",
            self.nodes.len(),
            self.count(NodeStatus::Computed),
            self.count(NodeStatus::Cached),
            self.count(NodeStatus::Degraded),
            self.count(NodeStatus::Failed),
            self.count(NodeStatus::Skipped),
            self.seconds
        ));
        out
    }
}
