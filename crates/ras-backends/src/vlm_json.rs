//! Pulling one JSON object out of a chat model's free-form reply.
//!
//! Instruction-tuned VLMs (Qwen-VL, LLaVA, ...) are asked for JSON but often wrap it in prose or a
//! Markdown fence, and small or quantised models emit near-JSON (single quotes, trailing commas).
//! Rejecting those replies outright would waste a slow GPU request, so we extract and repair the
//! obvious cases here; anything still unparsable is reported so the client can ask again.

use serde_json::Value;

/// Extracts and parses the JSON object in `reply`.
///
/// Reasoning models (Qwen3-VL "Thinking", QwQ, DeepSeek-R1 style) put their chain of thought in
/// `<think>...</think>` before the answer, and thoughts often contain braces; those blocks are
/// dropped first (an unclosed `<think>` means the answer was cut off, so nothing after it counts).
///
/// Order: a ```` ```json ```` (or bare ```` ``` ````) fenced block, else the first balanced
/// `{...}`; each candidate is tried as-is, then repaired (single-quoted strings -> double-quoted,
/// trailing commas removed, Python `True`/`False`/`None` -> JSON literals).
pub fn extract_json(reply: &str) -> Result<Value, String> {
    let answer = strip_thinking(reply);
    let reply = answer.as_str();
    let mut candidates: Vec<String> = Vec::new();
    if let Some(block) = fenced_block(reply) {
        if let Some(obj) = first_balanced_object(&block) {
            candidates.push(obj);
        }
        candidates.push(block);
    }
    if let Some(obj) = first_balanced_object(reply) {
        candidates.push(obj);
    }
    if candidates.is_empty() {
        return Err(format!("no JSON object in reply: {}", snippet(reply)));
    }
    let mut errors: Vec<String> = Vec::new();
    for c in &candidates {
        for text in [c.clone(), repair(c)] {
            match serde_json::from_str::<Value>(&text) {
                Ok(v) if v.is_object() => return Ok(v),
                Ok(_) => errors.push("not a JSON object".into()),
                Err(e) => errors.push(e.to_string()),
            }
        }
    }
    let last_err = errors.pop().unwrap_or_default();
    Err(format!(
        "malformed JSON ({last_err}) in reply: {}",
        snippet(reply)
    ))
}

/// `reply` without its `<think>...</think>` blocks.
fn strip_thinking(reply: &str) -> String {
    let mut out = String::new();
    let mut rest = reply;
    while let Some(start) = rest.find("<think>") {
        out.push_str(&rest[..start]);
        match rest[start..].find("</think>") {
            Some(end) => rest = &rest[start + end + "</think>".len()..],
            None => return out,
        }
    }
    // A server that strips the opening tag (some chat templates open it in the prompt) leaves
    // a lone `</think>`: everything before it is thought.
    if let Some(end) = rest.find("</think>") {
        out.clear();
        rest = &rest[end + "</think>".len()..];
    }
    out.push_str(rest);
    out
}

/// The first 200 characters of a reply, for error messages.
pub fn snippet(s: &str) -> String {
    let t: String = s.chars().take(200).collect();
    if t.len() < s.len() {
        format!("{t:?}...")
    } else {
        format!("{t:?}")
    }
}

/// Contents of the first Markdown code fence, if the reply has one.
fn fenced_block(reply: &str) -> Option<String> {
    let start = reply.find("```")?;
    let after = &reply[start + 3..];
    // Skip the info string (`json`, `JSON`, ...) up to the end of the line.
    let body_start = after.find('\n').map(|i| i + 1).unwrap_or(0);
    let info = after[..body_start].trim();
    let body = if info.starts_with('{') {
        after
    } else {
        &after[body_start..]
    };
    let end = body.find("```").unwrap_or(body.len());
    Some(body[..end].trim().to_string())
}

/// The first `{...}` whose braces balance, ignoring braces inside (single- or double-quoted)
/// strings. Unbalanced input yields `None`.
fn first_balanced_object(s: &str) -> Option<String> {
    let start = s.find('{')?;
    let mut depth = 0usize;
    let mut quote: Option<char> = None;
    let mut escaped = false;
    for (i, ch) in s[start..].char_indices() {
        if let Some(q) = quote {
            if escaped {
                escaped = false;
            } else if ch == '\\' {
                escaped = true;
            } else if ch == q {
                quote = None;
            }
            continue;
        }
        match ch {
            '"' | '\'' => quote = Some(ch),
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(s[start..start + i + 1].to_string());
                }
            }
            _ => {}
        }
    }
    None
}

/// Best-effort repair of near-JSON: converts single-quoted strings to double-quoted ones
/// (escaping inner double quotes), drops commas directly before `}` / `]`, and maps Python
/// literals. Apostrophes inside double-quoted strings are left alone.
pub fn repair(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 8);
    let chars: Vec<char> = s.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let ch = chars[i];
        match ch {
            '"' | '\'' => {
                out.push('"');
                i += 1;
                while i < chars.len() {
                    let c = chars[i];
                    if c == '\\' && i + 1 < chars.len() {
                        // `\'` is not a JSON escape; everything else passes through.
                        if chars[i + 1] == '\'' {
                            out.push('\'');
                        } else {
                            out.push(c);
                            out.push(chars[i + 1]);
                        }
                        i += 2;
                        continue;
                    }
                    if c == ch {
                        break;
                    }
                    if c == '"' {
                        out.push_str("\\\"");
                    } else if c == '\n' {
                        out.push_str("\\n");
                    } else {
                        out.push(c);
                    }
                    i += 1;
                }
                out.push('"');
                i += 1;
            }
            ',' => {
                let mut j = i + 1;
                while j < chars.len() && chars[j].is_whitespace() {
                    j += 1;
                }
                if j < chars.len() && (chars[j] == '}' || chars[j] == ']') {
                    i += 1;
                } else {
                    out.push(',');
                    i += 1;
                }
            }
            c if c.is_ascii_alphabetic() => {
                let mut j = i;
                while j < chars.len() && (chars[j].is_ascii_alphanumeric() || chars[j] == '_') {
                    j += 1;
                }
                let word: String = chars[i..j].iter().collect();
                out.push_str(match word.as_str() {
                    "True" => "true",
                    "False" => "false",
                    "None" => "null",
                    w => w,
                });
                i = j;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn plain_object_parses() {
        assert_eq!(
            extract_json(r#"{"objects": ["lamp"]}"#).unwrap(),
            json!({"objects": ["lamp"]})
        );
    }

    #[test]
    fn fenced_block_wins_over_prose() {
        let r = "Here you go {not this}\n```json\n{\"objects\": [\"chair\", \"desk\"]}\n```\nDone.";
        assert_eq!(
            extract_json(r).unwrap(),
            json!({"objects": ["chair", "desk"]})
        );
    }

    #[test]
    fn balanced_object_inside_prose_with_braces_in_strings() {
        let r = "Answer: {\"relation\": \"none\", \"target\": \"a {weird} name\"} hope it helps }";
        assert_eq!(
            extract_json(r).unwrap(),
            json!({"relation": "none", "target": "a {weird} name"})
        );
    }

    #[test]
    fn repairs_single_quotes_trailing_commas_and_python_literals() {
        let r = "{'objects': ['tv stand', 'rug',], 'sure': True,}";
        assert_eq!(
            extract_json(r).unwrap(),
            json!({"objects": ["tv stand", "rug"], "sure": true})
        );
        let r2 = "{'target': 'the \"big\" table', 'relation': 'supported_by'}";
        assert_eq!(
            extract_json(r2).unwrap()["target"],
            json!("the \"big\" table")
        );
    }

    #[test]
    fn apostrophes_in_double_quoted_strings_survive() {
        let r = r#"{"objects": ["child's bed"],}"#;
        assert_eq!(
            extract_json(r).unwrap(),
            json!({"objects": ["child's bed"]})
        );
    }

    #[test]
    fn thinking_blocks_are_ignored() {
        let r = "<think>The user wants {objects}. Maybe {\"objects\": [\"sofa\"]}?</think>\n{\"objects\": [\"lamp\"]}";
        assert_eq!(extract_json(r).unwrap(), json!({"objects": ["lamp"]}));
        // Opening tag eaten by the chat template: only the part after `</think>` counts.
        let r = "I think {\"objects\": [\"sofa\"]} fits.</think>{\"objects\": [\"lamp\"]}";
        assert_eq!(extract_json(r).unwrap(), json!({"objects": ["lamp"]}));
        // Cut off while thinking: no answer, even though the thought holds JSON.
        let e = extract_json("<think>{\"objects\": [\"sofa\"]} and then").unwrap_err();
        assert!(e.contains("no JSON object"), "{e}");
    }

    #[test]
    fn garbage_is_an_error_with_snippet() {
        let e = extract_json("I cannot help with that.").unwrap_err();
        assert!(
            e.contains("no JSON object") && e.contains("I cannot help"),
            "{e}"
        );
        let e = extract_json("{\"objects\": [\"lamp\"").unwrap_err();
        assert!(e.contains("no JSON object"), "{e}");
        let e = extract_json("{objects: lamp lamp}").unwrap_err();
        assert!(e.contains("malformed JSON"), "{e}");
    }
}
