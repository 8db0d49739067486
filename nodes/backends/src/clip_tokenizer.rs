//! A CLIP byte-level BPE tokenizer (what SAM3's language encoder expects), loaded from a
//! Hugging Face `tokenizer.json` (`model.vocab`, `model.merges`).
//!
//! WHY hand-written: the text side is tiny (short noun phrases), and the `tokenizers` crate
//! would pull in a large dependency tree for it. Behaviour follows OpenAI CLIP's
//! `SimpleTokenizer`: lowercase, collapse whitespace, split into letter runs / single digits /
//! punctuation runs (plus English contractions), map bytes to GPT-2's printable symbols, mark
//! the word end with `</w>`, apply merges by rank, wrap in `<|startoftext|>` / `<|endoftext|>`,
//! truncate (keeping the end token) and pad with 0 to the context length (32 for SAM3).

use std::collections::HashMap;
use std::path::Path;

#[derive(Debug, Clone)]
pub struct ClipTokenizer {
    vocab: HashMap<String, i64>,
    ranks: HashMap<(String, String), usize>,
    byte_sym: Vec<char>,
    sot: i64,
    eot: i64,
}

/// GPT-2's reversible byte -> printable-char table.
fn bytes_to_unicode() -> Vec<char> {
    let mut bs: Vec<u32> = (b'!' as u32..=b'~' as u32)
        .chain(0xA1..=0xAC)
        .chain(0xAE..=0xFF)
        .collect();
    let mut cs = bs.clone();
    let mut n = 0;
    for b in 0..256u32 {
        if !bs.contains(&b) {
            bs.push(b);
            cs.push(256 + n);
            n += 1;
        }
    }
    let mut table = vec![' '; 256];
    for (b, c) in bs.iter().zip(cs) {
        table[*b as usize] = char::from_u32(c).expect("valid char");
    }
    table
}

impl ClipTokenizer {
    pub fn from_file(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| format!("{}: not JSON: {e}", path.display()))?;
        let vocab_v = v
            .pointer("/model/vocab")
            .and_then(|x| x.as_object())
            .ok_or("tokenizer.json has no model.vocab")?;
        let vocab: HashMap<String, i64> = vocab_v
            .iter()
            .filter_map(|(k, id)| Some((k.clone(), id.as_i64()?)))
            .collect();
        let merges = v
            .pointer("/model/merges")
            .and_then(|x| x.as_array())
            .ok_or("tokenizer.json has no model.merges")?;
        let mut ranks = HashMap::new();
        for (i, m) in merges.iter().enumerate() {
            let pair = match m {
                serde_json::Value::String(s) => s
                    .split_once(' ')
                    .map(|(a, b)| (a.to_string(), b.to_string())),
                serde_json::Value::Array(a) if a.len() == 2 => Some((
                    a[0].as_str().unwrap_or("").into(),
                    a[1].as_str().unwrap_or("").into(),
                )),
                _ => None,
            };
            let pair = pair.ok_or_else(|| format!("bad merge entry {m}"))?;
            ranks.entry(pair).or_insert(i);
        }
        let special = |t: &str| {
            vocab
                .get(t)
                .copied()
                .ok_or_else(|| format!("tokenizer vocab lacks {t}"))
        };
        Ok(ClipTokenizer {
            sot: special("<|startoftext|>")?,
            eot: special("<|endoftext|>")?,
            vocab,
            ranks,
            byte_sym: bytes_to_unicode(),
        })
    }

    /// Pre-tokenisation: letters runs, single digits, punctuation runs, contractions.
    fn words(text: &str) -> Vec<String> {
        let t = text.to_lowercase();
        let chars: Vec<char> = t.chars().collect();
        let mut out = Vec::new();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if c.is_whitespace() {
                i += 1;
            } else if c == '\'' {
                let rest: String = chars[i + 1..].iter().take(2).collect();
                let k = ["ll", "re", "ve"]
                    .iter()
                    .find(|s| rest.starts_with(**s))
                    .map(|_| 2)
                    .or_else(|| {
                        rest.chars()
                            .next()
                            .filter(|ch| "stmd".contains(*ch))
                            .map(|_| 1)
                    });
                let n = k.unwrap_or(0) + 1;
                out.push(chars[i..i + n].iter().collect());
                i += n;
            } else if c.is_alphabetic() {
                let j = (i..chars.len())
                    .find(|&j| !chars[j].is_alphabetic())
                    .unwrap_or(chars.len());
                out.push(chars[i..j].iter().collect());
                i = j;
            } else if c.is_numeric() {
                out.push(c.to_string());
                i += 1;
            } else {
                let j = (i..chars.len())
                    .find(|&j| {
                        chars[j].is_whitespace() || chars[j].is_alphanumeric() || chars[j] == '\''
                    })
                    .unwrap_or(chars.len());
                out.push(chars[i..j.max(i + 1)].iter().collect());
                i = j.max(i + 1);
            }
        }
        out
    }

    fn bpe(&self, word: &str) -> Vec<String> {
        let mut parts: Vec<String> = word
            .bytes()
            .map(|b| self.byte_sym[b as usize].to_string())
            .collect();
        if let Some(last) = parts.last_mut() {
            last.push_str("</w>");
        }
        loop {
            let best = parts
                .windows(2)
                .enumerate()
                .filter_map(|(i, w)| {
                    self.ranks
                        .get(&(w[0].clone(), w[1].clone()))
                        .map(|r| (*r, i))
                })
                .min();
            let Some((_, i)) = best else { break };
            let merged = format!("{}{}", parts[i], parts[i + 1]);
            parts.splice(i..i + 2, [merged]);
        }
        parts
    }

    /// Token ids: SOT, BPE ids, EOT, padded with 0 to `context` (truncated keeping EOT).
    pub fn encode(&self, text: &str, context: usize) -> Vec<i64> {
        let mut ids = vec![self.sot];
        for w in Self::words(text) {
            for p in self.bpe(&w) {
                // Symbols missing from the vocabulary cannot happen with a complete CLIP vocab;
                // with a partial one, skip rather than invent an id.
                if let Some(&id) = self.vocab.get(&p) {
                    ids.push(id);
                }
            }
        }
        ids.truncate(context.saturating_sub(1));
        ids.push(self.eot);
        ids.resize(context, 0);
        ids
    }
}
