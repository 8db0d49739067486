//! What a batch runs: the manifest formats, and items with ids that depend only on content.
//!
//! Formats (chosen by extension):
//! - `*.yaml` / `*.yml`: defaults (`graph`, `graphs`, `config`, `set`) and `items`, each a path or
//!   `{input, graph, config, set}`; or `glob: videos/*.mp4` crossed with `graphs: [...]`.
//! - `*.csv`: a header naming `input` and optionally `graph`, `config`, `set` (`k=v;k2=v2`).
//! - anything else: one input path per line (`#` starts a comment).
//! - a MANIFEST that is not a file but contains `*` or `?` is itself a glob.
//!
//! Relative paths in a manifest file are relative to the manifest's folder; on the command line
//! (and in a bare glob) to the current folder. Items without a graph get every `--graph` (or the
//! manifest's `graphs`), so a folder of videos crossed with ablation graphs is one manifest.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ras_engine::cache::Cache;
use ras_engine::hash::{hash_bytes, KeyBuilder};
use serde::{Deserialize, Serialize};

use crate::common;

/// One unit of a batch: one `ras run` into `OUT/<id>/`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Item {
    /// `<input>-<graph>-<12 hex>`: the hex is a digest of the input's content, the graph file,
    /// the config file and the `--set` overrides, so it survives moving the data and differs
    /// whenever the work does.
    pub id: String,
    pub input: PathBuf,
    pub graph: PathBuf,
    pub config: PathBuf,
    #[serde(default)]
    pub sets: Vec<String>,
}

impl Item {
    pub fn graph_name(&self) -> String {
        common::graph_label(&self.graph)
    }

    pub fn input_name(&self) -> String {
        self.input
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("input")
            .to_string()
    }
}

/// Item fields before ids are computed.
#[derive(Clone, Debug, Default)]
struct Spec {
    input: PathBuf,
    graph: Option<PathBuf>,
    config: Option<PathBuf>,
    sets: Vec<String>,
}

/// The command-line defaults.
#[derive(Clone, Debug)]
pub struct Defaults {
    pub graphs: Vec<PathBuf>,
    pub config: PathBuf,
    pub sets: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct YamlManifest {
    graph: Option<PathBuf>,
    #[serde(default)]
    graphs: Vec<PathBuf>,
    config: Option<PathBuf>,
    #[serde(default)]
    set: SetList,
    glob: Option<String>,
    #[serde(default)]
    items: Vec<YamlItem>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum YamlItem {
    Path(PathBuf),
    Full {
        input: PathBuf,
        graph: Option<PathBuf>,
        config: Option<PathBuf>,
        #[serde(default)]
        set: SetList,
    },
}

/// `set:` as a list of `k=v` or a map.
#[derive(Deserialize, Default)]
#[serde(untagged)]
enum SetList {
    #[default]
    None,
    List(Vec<String>),
    Map(std::collections::BTreeMap<String, serde_yaml_ng::Value>),
}

impl SetList {
    fn into_vec(self, file: &Path) -> Result<Vec<String>> {
        Ok(match self {
            SetList::None => vec![],
            SetList::List(v) => v,
            SetList::Map(m) => m
                .into_iter()
                .map(|(k, v)| {
                    let v = match v {
                        serde_yaml_ng::Value::String(s) => s,
                        other => serde_json::to_string(&other).with_context(|| {
                            format!("{}: set.{k} is not a plain value", file.display())
                        })?,
                    };
                    Ok(format!("{k}={v}"))
                })
                .collect::<Result<_>>()?,
        })
    }
}

fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// Expands `*` and `?` in any component of a path pattern; sorted matches.
pub fn glob(pattern: &str) -> Result<Vec<PathBuf>> {
    fn matches(p: &[u8], s: &[u8]) -> bool {
        match (p.first(), s.first()) {
            (None, None) => true,
            (Some(b'*'), _) => matches(&p[1..], s) || (!s.is_empty() && matches(p, &s[1..])),
            (Some(b'?'), Some(_)) => matches(&p[1..], &s[1..]),
            (Some(a), Some(b)) if a == b => matches(&p[1..], &s[1..]),
            _ => false,
        }
    }
    let path = Path::new(pattern);
    let mut current = vec![PathBuf::new()];
    for comp in path.components() {
        let text = comp.as_os_str().to_string_lossy().to_string();
        if !text.contains(['*', '?']) {
            for c in &mut current {
                c.push(comp.as_os_str());
            }
            continue;
        }
        let mut next = Vec::new();
        for dir in &current {
            let d = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir.as_path()
            };
            let Ok(entries) = std::fs::read_dir(d) else {
                continue;
            };
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if !name.starts_with('.') && matches(text.as_bytes(), name.as_bytes()) {
                    next.push(dir.join(&name));
                }
            }
        }
        current = next;
    }
    current.retain(|p| p.exists());
    current.sort();
    if current.is_empty() {
        bail!("`{pattern}` matches nothing");
    }
    Ok(current)
}

fn read_specs(manifest: &str, defaults: &mut Defaults) -> Result<Vec<Spec>> {
    let path = Path::new(manifest);
    if !path.is_file() {
        if manifest.contains(['*', '?']) {
            return Ok(glob(manifest)?
                .into_iter()
                .map(|input| Spec {
                    input,
                    ..Default::default()
                })
                .collect());
        }
        bail!("manifest {manifest}: no such file (nor a glob pattern)");
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read manifest {manifest}"))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "yaml" | "yml" => {
            let m: YamlManifest = serde_yaml_ng::from_str(&text)
                .map_err(|e| anyhow::anyhow!("manifest {manifest}: {e}"))?;
            let graphs: Vec<PathBuf> = m.graph.into_iter().chain(m.graphs).collect();
            if !graphs.is_empty() {
                defaults.graphs = graphs.iter().map(|g| resolve(base, g)).collect();
            }
            if let Some(c) = m.config {
                defaults.config = resolve(base, &c);
            }
            let mut sets = m.set.into_vec(path)?;
            sets.append(&mut defaults.sets);
            defaults.sets = sets;
            let mut specs = Vec::new();
            if let Some(g) = &m.glob {
                let pattern = resolve(base, Path::new(g));
                for input in glob(&pattern.to_string_lossy())
                    .with_context(|| format!("manifest {manifest}: glob"))?
                {
                    specs.push(Spec {
                        input,
                        ..Default::default()
                    });
                }
            }
            for it in m.items {
                specs.push(match it {
                    YamlItem::Path(p) => Spec {
                        input: resolve(base, &p),
                        ..Default::default()
                    },
                    YamlItem::Full {
                        input,
                        graph,
                        config,
                        set,
                    } => Spec {
                        input: resolve(base, &input),
                        graph: graph.map(|g| resolve(base, &g)),
                        config: config.map(|c| resolve(base, &c)),
                        sets: set.into_vec(path)?,
                    },
                });
            }
            if specs.is_empty() {
                bail!("manifest {manifest}: no `items` and no `glob`");
            }
            Ok(specs)
        }
        "csv" => {
            let mut lines = text
                .lines()
                .enumerate()
                .filter(|(_, l)| !l.trim().is_empty());
            let (_, header) = lines
                .next()
                .with_context(|| format!("manifest {manifest}: empty"))?;
            let cols: Vec<String> = header.split(',').map(|c| c.trim().to_lowercase()).collect();
            let col = |name: &str| cols.iter().position(|c| c == name);
            let Some(ci) = col("input") else {
                bail!(
                    "manifest {manifest}: the header must name an `input` column (found: {header})"
                );
            };
            for c in &cols {
                if !["input", "graph", "config", "set"].contains(&c.as_str()) {
                    bail!("manifest {manifest}: unknown column `{c}` (columns: input, graph, config, set)");
                }
            }
            let mut specs = Vec::new();
            for (n, line) in lines {
                let cells: Vec<&str> = line.split(',').map(str::trim).collect();
                if cells.len() != cols.len() {
                    bail!(
                        "manifest {manifest}:{}: {} cells, the header has {}",
                        n + 1,
                        cells.len(),
                        cols.len()
                    );
                }
                let cell = |i: Option<usize>| i.map(|i| cells[i]).filter(|c| !c.is_empty());
                specs.push(Spec {
                    input: resolve(base, Path::new(cells[ci])),
                    graph: cell(col("graph")).map(|g| resolve(base, Path::new(g))),
                    config: cell(col("config")).map(|c| resolve(base, Path::new(c))),
                    sets: cell(col("set"))
                        .map(|s| s.split(';').map(|kv| kv.trim().to_string()).collect())
                        .unwrap_or_default(),
                });
            }
            Ok(specs)
        }
        _ => Ok(text
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .map(|l| Spec {
                input: resolve(base, Path::new(l)),
                ..Default::default()
            })
            .collect()),
    }
}

/// Reads a manifest into items (ids computed; duplicates of the same work dropped).
pub fn load(manifest: &str, mut defaults: Defaults, cache: &Cache) -> Result<Vec<Item>> {
    let specs = read_specs(manifest, &mut defaults)?;
    build(specs_expand(specs, &defaults), cache, manifest)
}

/// Items for inputs × graphs given directly (what `ras bench run` does).
pub fn from_inputs(inputs: &[PathBuf], defaults: Defaults, cache: &Cache) -> Result<Vec<Item>> {
    let specs = inputs
        .iter()
        .map(|i| Spec {
            input: i.clone(),
            ..Default::default()
        })
        .collect();
    build(specs_expand(specs, &defaults), cache, "inputs")
}

fn specs_expand(specs: Vec<Spec>, d: &Defaults) -> Vec<(PathBuf, PathBuf, PathBuf, Vec<String>)> {
    let mut out = Vec::new();
    for s in specs {
        let graphs = match &s.graph {
            Some(g) => vec![g.clone()],
            None => d.graphs.clone(),
        };
        for g in graphs {
            let mut sets = d.sets.clone();
            sets.extend(s.sets.iter().cloned());
            out.push((
                s.input.clone(),
                g,
                s.config.clone().unwrap_or_else(|| d.config.clone()),
                sets,
            ));
        }
    }
    out
}

fn build(
    specs: Vec<(PathBuf, PathBuf, PathBuf, Vec<String>)>,
    cache: &Cache,
    manifest: &str,
) -> Result<Vec<Item>> {
    let mut items = Vec::new();
    let mut seen = BTreeSet::new();
    let mut file_digests: std::collections::BTreeMap<PathBuf, String> =
        std::collections::BTreeMap::new();
    let mut file_digest = |p: &Path| -> Result<String> {
        if let Some(d) = file_digests.get(p) {
            return Ok(d.clone());
        }
        let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
        let d = hash_bytes(&bytes).to_hex();
        file_digests.insert(p.to_path_buf(), d.clone());
        Ok(d)
    };
    for (input, graph, config, sets) in specs {
        let abs = |p: &Path, what: &str| {
            std::fs::canonicalize(p)
                .with_context(|| format!("manifest {manifest}: {what} {} not found", p.display()))
        };
        let input = abs(&input, "input")?;
        let graph = abs(&graph, "graph")?;
        let config = abs(&config, "config")?;
        let content = cache
            .content_digest(&input)
            .with_context(|| format!("cannot read input {}", input.display()))?;
        let mut key = KeyBuilder::new();
        key.field("input", &content.0)
            .field("graph", file_digest(&graph)?.as_bytes())
            .field("config", file_digest(&config)?.as_bytes());
        for s in &sets {
            key.field("set", s.as_bytes());
        }
        let hex = key.finish().to_hex();
        let mut item = Item {
            id: String::new(),
            input,
            graph,
            config,
            sets,
        };
        let clean = |s: String| -> String {
            s.chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .take(40)
                .collect()
        };
        item.id = format!(
            "{}-{}-{}",
            clean(item.input_name()),
            clean(item.graph_name()),
            &hex[..12]
        );
        if seen.insert(item.id.clone()) {
            items.push(item);
        } else {
            eprintln!(
                "note: {} repeats an earlier item's work (same content, graph, config and sets); it runs once",
                item.input.display()
            );
        }
    }
    if items.is_empty() {
        bail!("manifest {manifest}: no items");
    }
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glob_matches_components() {
        let d = tempfile::tempdir().unwrap();
        for n in ["a1.mp4", "a2.mp4", "b.txt"] {
            std::fs::write(d.path().join(n), b"x").unwrap();
        }
        let got = glob(&format!("{}/a?.mp4", d.path().display())).unwrap();
        assert_eq!(got.len(), 2);
        assert!(glob(&format!("{}/*.avi", d.path().display())).is_err());
    }
}
