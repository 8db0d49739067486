//! A CLIP byte-level BPE tokenizer (what SAM3's language encoder expects), loaded from either
//! a Hugging Face `tokenizer.json` (`model.vocab`, `model.merges`; what the `transformers`
//! SAM3 export ships) or CLIP's own merges file `bpe_simple_vocab_16e6.txt.gz` (what the `sam3`
//! Python package bundles, and what the `sam3_*.onnx` export's tokenizer reads). The second has
//! no explicit vocabulary: ids follow CLIP's construction (256 byte symbols, their `</w>` forms,
//! one id per merge, then `<|startoftext|>`, `<|endoftext|>`), which gives 49408 ids.
//!
//! WHY hand-written: the text side is tiny (short noun phrases), and the `tokenizers` crate
//! would pull in a large dependency tree for it. Behaviour follows OpenAI CLIP's
//! `SimpleTokenizer`: lowercase, collapse whitespace, split into letter runs / single digits /
//! punctuation runs (plus English contractions), map bytes to GPT-2's printable symbols, mark
//! the word end with `</w>`, apply merges by rank, wrap in `<|startoftext|>` / `<|endoftext|>`,
//! truncate (keeping the end token) and pad with 0 to the context length (32 for SAM3).

use std::collections::HashMap;
use std::path::Path;

/// CLIP BPE tokenizer: text → `<|startoftext|> … <|endoftext|>` ids, padded (module docs).
#[derive(Debug, Clone)]
pub struct ClipTokenizer {
    vocab: HashMap<String, i64>,
    ranks: HashMap<(String, String), usize>,
    byte_sym: Vec<char>,
    sot: i64,
    eot: i64,
}

/// CLIP's merges file holds more merges than the model uses: it reads the first
/// 49152 - 256 - 2 of them (after a header line), so that the vocabulary has 49408 entries.
const CLIP_MERGES: usize = 49152 - 256 - 2;

/// The byte symbols in CLIP's vocabulary order (printable bytes first, then the rest), which is
/// the order of the first 256 ids.
fn byte_symbols_in_vocab_order() -> Vec<char> {
    let table = bytes_to_unicode();
    let printable: Vec<u8> = (b'!'..=b'~')
        .chain(0xA1..=0xAC)
        .chain(0xAE..=0xFF)
        .collect();
    let rest = (0..=255u8).filter(|b| !printable.contains(b));
    printable
        .iter()
        .copied()
        .chain(rest)
        .map(|b| table[b as usize])
        .collect()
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
    /// Loads `tokenizer.json`, or a CLIP merges file (`*.txt.gz` or `*.txt`), by extension.
    pub fn from_path(path: &Path) -> Result<Self, String> {
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if name.ends_with(".gz") || name.ends_with(".txt") {
            Self::from_clip_merges(path)
        } else {
            Self::from_file(path)
        }
    }

    /// CLIP's `bpe_simple_vocab_16e6.txt[.gz]`: a header line, then one merge (`a b`) per line.
    pub fn from_clip_merges(path: &Path) -> Result<Self, String> {
        let raw = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let text = if raw.starts_with(&[0x1f, 0x8b]) {
            let mut s = String::new();
            std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&raw[..]), &mut s)
                .map_err(|e| format!("{}: not a valid gzip text file: {e}", path.display()))?;
            s
        } else {
            String::from_utf8(raw).map_err(|e| format!("{}: not UTF-8: {e}", path.display()))?
        };
        let mut merges = Vec::new();
        for (n, line) in text.lines().skip(1).take(CLIP_MERGES).enumerate() {
            if line.is_empty() {
                continue;
            }
            let (a, b) = line.split_once(' ').ok_or_else(|| {
                format!(
                    "{}: line {} is not a merge `a b`: {line:?}",
                    path.display(),
                    n + 2
                )
            })?;
            merges.push((a.to_string(), b.to_string()));
        }
        if merges.is_empty() {
            return Err(format!(
                "{}: no merges after the header line",
                path.display()
            ));
        }
        let mut vocab = HashMap::new();
        let symbols = byte_symbols_in_vocab_order();
        for s in &symbols {
            let id = vocab.len() as i64;
            vocab.insert(s.to_string(), id);
        }
        for s in &symbols {
            let id = vocab.len() as i64;
            vocab.insert(format!("{s}</w>"), id);
        }
        let mut ranks = HashMap::new();
        for (i, (a, b)) in merges.into_iter().enumerate() {
            let id = vocab.len() as i64;
            vocab.entry(format!("{a}{b}")).or_insert(id);
            ranks.entry((a, b)).or_insert(i);
        }
        let sot = vocab.len() as i64;
        vocab.insert("<|startoftext|>".into(), sot);
        vocab.insert("<|endoftext|>".into(), sot + 1);
        Ok(ClipTokenizer {
            sot,
            eot: sot + 1,
            vocab,
            ranks,
            byte_sym: bytes_to_unicode(),
        })
    }

    /// Loads a Hugging Face `tokenizer.json` (`model.vocab`, `model.merges`); see [`ClipTokenizer::from_clip_merges`] for CLIP's own file.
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

    /// The `<|endoftext|>` id, which the `transformers` export also uses as padding.
    pub fn eot(&self) -> i64 {
        self.eot
    }

    /// Token ids: SOT, BPE ids, EOT, padded with 0 to `context` (truncated keeping EOT).
    pub fn encode(&self, text: &str, context: usize) -> Vec<i64> {
        self.encode_padded(text, context, 0)
    }

    /// As [`Self::encode`], padding with `pad`; the attention mask is 1 for the first
    /// [`Self::real_len`] ids.
    pub fn encode_padded(&self, text: &str, context: usize, pad: i64) -> Vec<i64> {
        let mut ids = self.unpadded(text, context);
        ids.resize(context, pad);
        ids
    }

    /// How many ids come before the padding (SOT..=EOT, capped at `context`).
    pub fn real_len(&self, text: &str, context: usize) -> usize {
        self.unpadded(text, context).len()
    }

    fn unpadded(&self, text: &str, context: usize) -> Vec<i64> {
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
        ids
    }
}
