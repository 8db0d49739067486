//! Source positions for graph errors.
//!
//! serde gives positions only for syntax errors, so semantic errors (an unknown port, a type
//! mismatch) find their line here: a light scan of the YAML that records the line of every
//! mapping key by its key path, in block style and in one-line flow mappings (`{ a: { b: 1 } }`).
//! It is a locator, not a parser: when it cannot place a key it falls back to the nearest parent.

use std::collections::BTreeMap;

/// Line numbers of a YAML text's mapping keys, by key path (`["nodes", "view", "inputs"]`).
#[derive(Clone, Debug, Default)]
pub struct SourceMap {
    /// Key path -> every line (1-based) where that path occurs (more than one means a duplicate).
    lines: BTreeMap<Vec<String>, Vec<usize>>,
}

impl SourceMap {
    /// One pass over `text`, recording every key's line; comments, blank lines and sequence
    /// items hold no key and are passed over.
    pub fn scan(text: &str) -> SourceMap {
        let mut map = SourceMap::default();
        let mut stack: Vec<(usize, String)> = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line_no = i + 1;
            let line = strip_comment(raw);
            if line.trim().is_empty() || line.trim_start().starts_with('-') {
                continue;
            }
            let indent = line.len() - line.trim_start().len();
            let body = line.trim_start();
            let Some((key, rest)) = split_key(body) else {
                continue;
            };
            while stack.last().is_some_and(|(ind, _)| *ind >= indent) {
                stack.pop();
            }
            stack.push((indent, key));
            let path: Vec<String> = stack.iter().map(|(_, k)| k.clone()).collect();
            map.lines.entry(path.clone()).or_default().push(line_no);
            let rest = rest.trim();
            if rest.starts_with('{') {
                map.scan_flow(rest, &path, line_no);
            }
        }
        map
    }

    fn scan_flow(&mut self, s: &str, base: &[String], line_no: usize) {
        let mut path: Vec<String> = base.to_vec();
        let mut last_key: Option<String> = None;
        let mut depth_keys: Vec<usize> = Vec::new();
        let mut token = String::new();
        for c in s.chars() {
            match c {
                '{' => {
                    depth_keys.push(path.len());
                    if let Some(k) = last_key.take() {
                        // The key that opened this mapping was already pushed when seen.
                        let _ = k;
                    }
                    token.clear();
                }
                '}' => {
                    let keep = depth_keys.pop().unwrap_or(base.len());
                    path.truncate(keep.max(base.len()));
                    token.clear();
                }
                ':' => {
                    let key = token
                        .trim()
                        .trim_matches('"')
                        .trim_matches('\'')
                        .to_string();
                    if !key.is_empty() {
                        let level = depth_keys.last().copied().unwrap_or(base.len());
                        path.truncate(level);
                        path.push(key.clone());
                        self.lines.entry(path.clone()).or_default().push(line_no);
                        last_key = Some(key);
                    }
                    token.clear();
                }
                ',' => token.clear(),
                _ => token.push(c),
            }
        }
    }

    /// The line of `path`, or of its nearest recorded ancestor.
    pub fn line_of(&self, path: &[&str]) -> Option<usize> {
        for n in (1..=path.len()).rev() {
            let key: Vec<String> = path[..n].iter().map(|s| s.to_string()).collect();
            if let Some(lines) = self.lines.get(&key) {
                return lines.first().copied();
            }
        }
        None
    }

    /// The line of exactly `path`, if this file writes that key.
    pub fn line_exact(&self, path: &[&str]) -> Option<usize> {
        let key: Vec<String> = path.iter().map(|s| s.to_string()).collect();
        self.lines.get(&key).and_then(|l| l.first().copied())
    }

    /// Keys under `parent` written more than once: `(key, second line)`.
    pub fn duplicates_under(&self, parent: &[&str]) -> Vec<(String, usize)> {
        self.lines
            .iter()
            .filter(|(k, v)| {
                v.len() > 1
                    && k.len() == parent.len() + 1
                    && k.iter().zip(parent).all(|(a, b)| a == b)
            })
            .map(|(k, v)| (k.last().cloned().unwrap_or_default(), v[1]))
            .collect()
    }
}

fn strip_comment(line: &str) -> &str {
    // A '#' starts a comment at line start or after whitespace, outside quotes.
    let mut in_single = false;
    let mut in_double = false;
    let mut prev_ws = true;
    for (i, c) in line.char_indices() {
        match c {
            '\'' if !in_double => in_single = !in_single,
            '"' if !in_single => in_double = !in_double,
            '#' if !in_single && !in_double && prev_ws => return &line[..i],
            _ => {}
        }
        prev_ws = c.is_whitespace();
    }
    line
}

fn split_key(body: &str) -> Option<(String, &str)> {
    let (key, rest) = if let Some(stripped) = body.strip_prefix('"') {
        let end = stripped.find('"')?;
        (
            stripped[..end].to_string(),
            stripped[end + 1..].strip_prefix(':')?,
        )
    } else {
        let idx = body.find(':')?;
        let key = &body[..idx];
        if key.is_empty()
            || key.contains(' ')
                && !key
                    .trim()
                    .chars()
                    .all(|c| c.is_alphanumeric() || "_-.$".contains(c))
        {
            return None;
        }
        (key.trim().to_string(), &body[idx + 1..])
    };
    if !(rest.is_empty() || rest.starts_with(' ')) {
        return None;
    }
    Some((key, rest))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "version: 1\nnodes:\n  a: { type: x, inputs: { frames: $video } }\n  b:\n    type: y # comment\n    inputs:\n      src: a.out\n  a: { type: z }\n";

    #[test]
    fn finds_block_and_flow_keys() {
        let m = SourceMap::scan(SRC);
        assert_eq!(m.line_of(&["nodes", "a"]), Some(3));
        assert_eq!(m.line_of(&["nodes", "a", "inputs", "frames"]), Some(3));
        assert_eq!(m.line_of(&["nodes", "b", "inputs", "src"]), Some(7));
        assert_eq!(m.line_of(&["nodes", "b", "params", "zzz"]), Some(4));
    }

    #[test]
    fn reports_duplicate_keys() {
        let m = SourceMap::scan(SRC);
        assert_eq!(m.duplicates_under(&["nodes"]), vec![("a".to_string(), 8)]);
    }
}
