//! [`OpenAiVlm`]: the VLM backend speaking the OpenAI chat-completions protocol.
//!
//! One client covers every server the project targets, because they all accept the same request
//! shape (`POST {base_url}/chat/completions` with `messages`, `model`, `max_tokens`,
//! `temperature`) and images as `image_url` parts holding `data:image/png;base64,...` URLs:
//!
//! | server | base_url | notes |
//! |---|---|---|
//! | vLLM (`vllm serve Qwen/Qwen3-VL-8B-Instruct`) | `http://HOST:8000/v1` | `model` must equal the served name; key only with `--api-key` |
//! | SGLang (`python -m sglang.launch_server`) | `http://HOST:30000/v1` | same as vLLM |
//! | llama.cpp (`llama-server -m ... --mmproj ...`) | `http://HOST:8080/v1` | needs the `--mmproj` projector for images; `model` is ignored; keep images small (context) |
//! | Ollama | `http://HOST:11434/v1` | ignores the API key (any value works); `model` is the Ollama tag, e.g. `qwen2.5vl:7b` |
//!
//! We send `temperature: 0` (discovery and relations should be deterministic) and a `max_tokens`
//! cap (a runaway list otherwise costs seconds of GPU time). We do not send `response_format`,
//! because support for it differs between these servers; the reply is parsed leniently instead
//! (see [`crate::vlm_json`]), and a reply that is still malformed gets exactly one follow-up asking
//! for valid JSON only. A reply cut off at `max_tokens` (`finish_reason: "length"`, typical of
//! reasoning models that think first) gets no follow-up, which would stop at the same place; the
//! error names the setting to raise.
//!
//! Transport failures (timeouts, refused or reset connections) and HTTP 429 / 5xx are retried
//! with exponential backoff, because model servers shed load that way while warming up or under
//! batch pressure; other 4xx are configuration errors (wrong model name, bad key) and fail at
//! once. Concurrency is bounded by a semaphore shared by all clones of one client, so the
//! scheduler's fan-out over objects cannot flood a single GPU server.
//!
//! Replies are bounded, because a misbehaving server must not stall a run: the HTTP body is
//! read up to [`MAX_BODY_BYTES`], the message content is cut at [`MAX_REPLY_CHARS`] and an
//! object list at [`MAX_LABELS_PER_ANSWER`] labels, each cut with a warning. (Before these, a
//! reply with 200 000 labels stalled discovery for minutes.) A real answer for one frame names
//! a few dozen objects and takes a few KiB.

use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// Largest HTTP response body read from the server.
pub const MAX_BODY_BYTES: u64 = 16 << 20;
/// Longest message content kept (bytes); the rest is cut with a warning.
pub const MAX_REPLY_CHARS: usize = 256 << 10;
/// Most object labels kept from one discovery answer; the rest are cut with a warning.
pub const MAX_LABELS_PER_ANSWER: usize = 128;

use base64::Engine;
use ras_scene::{Image, Mask};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::{image_util, vlm_json, vlm_prompts, BackendError, RelationAnswer, Vlm};
use ras_scene::RelationKind;

/// Configuration of [`OpenAiVlm`] (the `vlm:` entry of a backends config).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OpenAiVlmConfig {
    /// Up to and including `/v1`, e.g. `http://127.0.0.1:8000/v1`.
    pub base_url: String,
    /// Model name as the server knows it.
    pub model: String,
    /// Name of the environment variable holding the API key (the key itself never sits in a
    /// config file). `None`, or an unset variable, sends no `Authorization` header.
    pub api_key_env: Option<String>,
    /// Per-request wall-clock limit in seconds (connect + upload + generation + download).
    pub timeout_s: f64,
    /// Retries after the first attempt for retryable failures.
    pub max_retries: u32,
    /// First backoff in seconds; doubles per retry up to `backoff_max_s`.
    pub backoff_initial_s: f64,
    /// Backoff cap in seconds.
    pub backoff_max_s: f64,
    /// Most requests in flight at once, across all clones of the client.
    pub max_concurrency: usize,
    /// Most tokens the model may generate per answer.
    pub max_tokens: u32,
    /// Sampling temperature (0: the most likely answer, repeatable where the server is).
    pub temperature: f64,
    /// Images are downscaled so their longer side is at most this (VLM servers resize anyway;
    /// sending 4K frames only costs upload time and context). `None` sends them as they are.
    pub max_image_side: Option<u32>,
}

impl Default for OpenAiVlmConfig {
    fn default() -> Self {
        OpenAiVlmConfig {
            base_url: "http://127.0.0.1:8000/v1".into(),
            model: "Qwen/Qwen3-VL-8B-Instruct".into(),
            api_key_env: None,
            timeout_s: 120.0,
            max_retries: 3,
            backoff_initial_s: 1.0,
            backoff_max_s: 30.0,
            max_concurrency: 4,
            max_tokens: 512,
            temperature: 0.0,
            max_image_side: Some(1024),
        }
    }
}

/// A counting semaphore on std primitives (the client is blocking; no async runtime needed).
#[derive(Debug)]
struct Semaphore {
    free: Mutex<usize>,
    cv: Condvar,
}

struct Permit<'a>(&'a Semaphore);

impl Semaphore {
    fn new(n: usize) -> Self {
        Semaphore {
            free: Mutex::new(n.max(1)),
            cv: Condvar::new(),
        }
    }
    fn acquire(&self) -> Permit<'_> {
        let mut free = self.free.lock().unwrap_or_else(|e| e.into_inner());
        while *free == 0 {
            free = self.cv.wait(free).unwrap_or_else(|e| e.into_inner());
        }
        *free -= 1;
        Permit(self)
    }
}

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        *self.0.free.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.0.cv.notify_one();
    }
}

/// OpenAI-compatible VLM client. Cheap to clone; clones share the connection pool and the
/// concurrency limit.
#[derive(Clone)]
pub struct OpenAiVlm {
    cfg: OpenAiVlmConfig,
    name: String,
    url: String,
    agent: ureq::Agent,
    sem: Arc<Semaphore>,
}

/// One completion's answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Reply {
    /// `choices[0].message.content` (parts joined; empty when the server sent none).
    pub content: String,
    /// `finish_reason` was `"length"`: generation stopped at `max_tokens`. Reasoning models
    /// (Qwen3-VL-Thinking, ...) spend tokens thinking first, and vLLM / SGLang with a reasoning
    /// parser then return `content: null` with the thoughts beside it; asking again would be cut
    /// off at the same place, so such a reply is reported, not retried.
    pub cut_off: bool,
}

/// One failed attempt, classified for the retry loop.
enum Attempt {
    Retryable(String),
    Fatal(String),
}

impl OpenAiVlm {
    /// A client for `cfg`; checks `base_url` and `timeout_s`, contacts nothing yet.
    pub fn new(cfg: OpenAiVlmConfig) -> Result<Self, BackendError> {
        let name = format!("openai-vlm ({})", cfg.model);
        if !(cfg.base_url.starts_with("http://") || cfg.base_url.starts_with("https://")) {
            return Err(BackendError::Failed {
                backend: name,
                message: format!(
                    "base_url {:?} must start with http:// or https://",
                    cfg.base_url
                ),
            });
        }
        if cfg.timeout_s.is_nan() || cfg.timeout_s <= 0.0 {
            return Err(BackendError::Failed {
                backend: name,
                message: format!("timeout_s must be positive, got {}", cfg.timeout_s),
            });
        }
        let url = format!("{}/chat/completions", cfg.base_url.trim_end_matches('/'));
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs_f64(cfg.timeout_s)))
            .http_status_as_error(false)
            .build()
            .into();
        let sem = Arc::new(Semaphore::new(cfg.max_concurrency));
        Ok(OpenAiVlm {
            cfg,
            name,
            url,
            agent,
            sem,
        })
    }

    /// The config the client was built with.
    pub fn config(&self) -> &OpenAiVlmConfig {
        &self.cfg
    }

    /// The endpoint requests go to.
    pub fn url(&self) -> &str {
        &self.url
    }

    fn http_err(&self, message: String) -> BackendError {
        BackendError::Http {
            backend: self.name.clone(),
            url: self.url.clone(),
            message,
        }
    }

    fn api_key(&self) -> Option<String> {
        let var = self.cfg.api_key_env.as_deref()?;
        std::env::var(var).ok().filter(|k| !k.is_empty())
    }

    /// `image_url` content part with a PNG data URL.
    fn image_part(&self, img: &Image) -> Result<Value, BackendError> {
        let img = match self.cfg.max_image_side {
            Some(m) if img.width.max(img.height) > m => {
                let s = m as f64 / img.width.max(img.height) as f64;
                let (w, h) = (
                    ((img.width as f64 * s).round() as u32).max(1),
                    ((img.height as f64 * s).round() as u32).max(1),
                );
                image_util::from_rgb(&image_util::resize_rgb(&image_util::to_rgb(img), w, h))
            }
            _ => img.clone(),
        };
        let png = image_util::encode_png(&img).map_err(|m| BackendError::Failed {
            backend: self.name.clone(),
            message: m,
        })?;
        let b64 = base64::engine::general_purpose::STANDARD.encode(png);
        Ok(
            json!({"type": "image_url", "image_url": {"url": format!("data:image/png;base64,{b64}")}}),
        )
    }

    /// Builds the user message: the images first (Qwen-VL's recommended order), then the text.
    fn user_message(&self, images: &[&Image], text: &str) -> Result<Value, BackendError> {
        let mut parts = Vec::with_capacity(images.len() + 1);
        for img in images {
            parts.push(self.image_part(img)?);
        }
        parts.push(json!({"type": "text", "text": text}));
        Ok(json!({"role": "user", "content": parts}))
    }

    /// Sends one chat completion with retries.
    pub fn complete(&self, messages: &[Value]) -> Result<Reply, BackendError> {
        let body = json!({
            "model": self.cfg.model,
            "messages": messages,
            "max_tokens": self.cfg.max_tokens,
            "temperature": self.cfg.temperature,
            "stream": false,
        });
        let key = self.api_key();
        let mut backoff = self.cfg.backoff_initial_s.max(0.0);
        let mut attempt = 0u32;
        loop {
            let result = {
                let _permit = self.sem.acquire();
                self.send_once(&body, key.as_deref())
            };
            match result {
                Ok(content) => return Ok(content),
                Err(Attempt::Fatal(m)) => return Err(self.http_err(m)),
                Err(Attempt::Retryable(m)) => {
                    if attempt >= self.cfg.max_retries {
                        let tries = attempt + 1;
                        return Err(self.http_err(format!("{m} (gave up after {tries} attempts)")));
                    }
                    tracing::warn!(backend = %self.name, url = %self.url, attempt, "retrying: {m}");
                    std::thread::sleep(Duration::from_secs_f64(backoff));
                    backoff = (backoff * 2.0).min(self.cfg.backoff_max_s);
                    attempt += 1;
                }
            }
        }
    }

    fn send_once(&self, body: &Value, key: Option<&str>) -> Result<Reply, Attempt> {
        let mut req = self
            .agent
            .post(&self.url)
            .header("Content-Type", "application/json");
        if let Some(k) = key {
            req = req.header("Authorization", &format!("Bearer {k}"));
        }
        let resp = match req.send_json(body) {
            Ok(r) => r,
            Err(e) => return Err(classify_transport(e, &self.cfg)),
        };
        let status = resp.status().as_u16();
        let mut body = resp.into_body();
        let text = body
            .with_config()
            .limit(MAX_BODY_BYTES)
            .read_to_string()
            .map_err(|e| classify_transport(e, &self.cfg))?;
        if status == 429 || (500..600).contains(&status) {
            return Err(Attempt::Retryable(format!(
                "HTTP {status}: {}",
                error_message(&text)
            )));
        }
        if status != 200 {
            return Err(Attempt::Fatal(format!(
                "HTTP {status}: {}",
                error_message(&text)
            )));
        }
        let v: Value = serde_json::from_str(&text).map_err(|e| {
            Attempt::Fatal(format!(
                "response is not chat-completion JSON ({e}): {}",
                vlm_json::snippet(&text)
            ))
        })?;
        let cut_off = v
            .pointer("/choices/0/finish_reason")
            .and_then(Value::as_str)
            == Some("length");
        let content = match v.pointer("/choices/0/message/content") {
            Some(Value::String(s)) => s.clone(),
            // Some servers return content as a list of parts.
            Some(Value::Array(parts)) => parts
                .iter()
                .filter_map(|p| p.get("text").and_then(Value::as_str))
                .collect::<Vec<_>>()
                .join(""),
            Some(Value::Null) | None if cut_off => String::new(),
            _ => {
                return Err(Attempt::Fatal(format!(
                    "response has no choices[0].message.content: {}",
                    vlm_json::snippet(&text)
                )))
            }
        };
        Ok(Reply {
            content: cut_reply(content, &self.url),
            cut_off,
        })
    }

    fn cut_off_err(&self, parse_err: &str) -> BackendError {
        BackendError::Failed {
            backend: self.name.clone(),
            message: format!(
                "the reply from {} stopped at max_tokens = {} (finish_reason \"length\") before \
                 its JSON was complete ({parse_err}); raise `max_tokens` in the vlm config \
                 (reasoning models spend tokens thinking before they answer)",
                self.url, self.cfg.max_tokens
            ),
        }
    }

    /// Asks `text` about `images` and decodes the reply with `decode`. An unparsable reply gets
    /// one follow-up turn asking for valid JSON only; a second failure is an error.
    pub fn ask_json<T>(
        &self,
        images: &[&Image],
        text: &str,
        decode: impl Fn(&Value) -> Result<T, String>,
    ) -> Result<T, BackendError> {
        let mut messages = vec![
            json!({"role": "system", "content": vlm_prompts::SYSTEM}),
            self.user_message(images, text)?,
        ];
        let first = self.complete(&messages)?;
        let first_err = match vlm_json::extract_json(&first.content).and_then(|v| decode(&v)) {
            Ok(t) => return Ok(t),
            Err(e) => e,
        };
        if first.cut_off {
            return Err(self.cut_off_err(&first_err));
        }
        tracing::warn!(backend = %self.name, "malformed reply, asking again: {first_err}");
        messages.push(json!({"role": "assistant", "content": first.content}));
        messages.push(json!({"role": "user", "content": vlm_prompts::JSON_ONLY_FOLLOW_UP}));
        let second = self.complete(&messages)?;
        vlm_json::extract_json(&second.content)
            .and_then(|v| decode(&v))
            .map_err(|e| {
                if second.cut_off {
                    return self.cut_off_err(&e);
                }
                BackendError::Failed {
                    backend: self.name.clone(),
                    message: format!(
                        "no valid JSON from {} after a follow-up: first reply: {first_err}; \
                         second: {e}",
                        self.url
                    ),
                }
            })
    }
}

/// The OpenAI error body's `error.message`, else the raw text.
fn error_message(text: &str) -> String {
    serde_json::from_str::<Value>(text)
        .ok()
        .and_then(|v| {
            v.pointer("/error/message")
                .and_then(Value::as_str)
                .map(str::to_string)
        })
        .unwrap_or_else(|| vlm_json::snippet(text))
}

fn classify_transport(e: ureq::Error, cfg: &OpenAiVlmConfig) -> Attempt {
    match e {
        ureq::Error::Timeout(t) => {
            Attempt::Retryable(format!("timed out ({t}) after {} s", cfg.timeout_s))
        }
        ureq::Error::Io(io) if io.kind() == std::io::ErrorKind::ConnectionRefused => {
            Attempt::Retryable(format!(
                "connection refused ({io}): is the VLM server running at {}?",
                cfg.base_url
            ))
        }
        ureq::Error::Io(io) => Attempt::Retryable(format!("I/O error: {io}")),
        ureq::Error::ConnectionFailed => Attempt::Retryable("connection failed".into()),
        ureq::Error::HostNotFound => Attempt::Retryable("host not found".into()),
        ureq::Error::Protocol(p) => Attempt::Retryable(format!("protocol error: {p}")),
        other => Attempt::Fatal(other.to_string()),
    }
}

/// Cuts an oversized reply at a character boundary (see [`MAX_REPLY_CHARS`]).
fn cut_reply(mut content: String, url: &str) -> String {
    if content.len() > MAX_REPLY_CHARS {
        let mut end = MAX_REPLY_CHARS;
        while !content.is_char_boundary(end) {
            end -= 1;
        }
        tracing::warn!(
            "the VLM at {url} replied with {} bytes; keeping the first {MAX_REPLY_CHARS}",
            content.len()
        );
        content.truncate(end);
    }
    content
}

fn decode_objects(v: &Value) -> Result<Vec<String>, String> {
    let list = v.get("objects").and_then(Value::as_array).ok_or_else(|| {
        format!(
            "expected {{\"objects\": [...]}}, got {}",
            vlm_json::snippet(&v.to_string())
        )
    })?;
    if list.len() > MAX_LABELS_PER_ANSWER {
        tracing::warn!(
            "the VLM named {} objects in one answer; keeping the first {MAX_LABELS_PER_ANSWER}",
            list.len()
        );
    }
    let mut out: Vec<String> = Vec::new();
    for item in list.iter().take(MAX_LABELS_PER_ANSWER) {
        let s = item
            .as_str()
            .ok_or_else(|| format!("object names must be strings, got {item}"))?;
        let n = vlm_prompts::normalise_label(s);
        if !n.is_empty() && !out.contains(&n) {
            out.push(n);
        }
    }
    Ok(out)
}

/// `{"material": "..."}` naming one of `choices` (case and spacing aside): a model that names
/// something else is asked again rather than guessed for.
fn decode_material(v: &Value, choices: &[String]) -> Result<String, String> {
    let m = v
        .get("material")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("expected {{\"material\": ...}}, got {v}"))?;
    let m = vlm_prompts::normalise_label(m);
    choices
        .iter()
        .find(|c| vlm_prompts::normalise_label(c) == m)
        .cloned()
        .ok_or_else(|| format!("material {m:?} is not one of {}", choices.join(", ")))
}

/// `{"name": "..."}`; `none` (or an empty name) means the region is not one object.
fn decode_name(v: &Value) -> Result<Option<String>, String> {
    let n = v
        .get("name")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("expected {{\"name\": ...}}, got {v}"))?;
    let n = vlm_prompts::normalise_label(n);
    Ok((!n.is_empty() && n != "none").then_some(n))
}

fn decode_relation(v: &Value) -> Result<RelationAnswer, String> {
    let rel = v
        .get("relation")
        .and_then(Value::as_str)
        .ok_or_else(|| format!("expected {{\"relation\": ..., \"target\": ...}}, got {v}"))?;
    let relation =
        vlm_prompts::normalise_relation(rel).ok_or_else(|| format!("unknown relation {rel:?}"))?;
    let target = match v.get("target") {
        Some(Value::String(s)) => vlm_prompts::normalise_label(s),
        Some(Value::Null) | None => String::new(),
        Some(other) => return Err(format!("target must be a string, got {other}")),
    };
    if relation != RelationKind::None && target.is_empty() {
        return Err(format!("relation {relation} needs a target"));
    }
    Ok(RelationAnswer { relation, target })
}

impl Vlm for OpenAiVlm {
    fn name(&self) -> &str {
        &self.name
    }

    fn discover(&self, image: &Image, registry: &[String]) -> Result<Vec<String>, BackendError> {
        let found = self.ask_json(&[image], &vlm_prompts::discovery(registry), decode_objects)?;
        // The model is told to skip registry entries; exact repeats are removed here too.
        let known: Vec<String> = registry
            .iter()
            .map(|r| vlm_prompts::normalise_label(r))
            .collect();
        Ok(found.into_iter().filter(|o| !known.contains(o)).collect())
    }

    fn discover_video(&self, images: &[Image]) -> Result<Vec<String>, BackendError> {
        let refs: Vec<&Image> = images.iter().collect();
        self.ask_json(
            &refs,
            &vlm_prompts::discovery_video(images.len()),
            decode_objects,
        )
    }

    fn relation(
        &self,
        image: &Image,
        mask: &Mask,
        label: &str,
        others: &[String],
    ) -> Result<RelationAnswer, BackendError> {
        let highlighted = image_util::highlight_mask(image, mask);
        self.ask_json(
            &[&highlighted],
            &vlm_prompts::relation(label, others),
            decode_relation,
        )
    }

    fn material(
        &self,
        image: &Image,
        mask: &Mask,
        label: &str,
        choices: &[String],
    ) -> Result<String, BackendError> {
        let highlighted = image_util::highlight_mask(image, mask);
        self.ask_json(
            &[&highlighted],
            &vlm_prompts::material(label, choices),
            |v| decode_material(v, choices),
        )
    }

    fn name_object(&self, image: &Image, mask: &Mask) -> Result<Option<String>, BackendError> {
        let highlighted = image_util::highlight_mask(image, mask);
        self.ask_json(&[&highlighted], &vlm_prompts::name(), decode_name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_deserialises_with_defaults_and_rejects_typos() {
        let c: OpenAiVlmConfig = serde_json::from_str(
            r#"{"base_url": "http://h:1/v1", "model": "m", "api_key_env": "K"}"#,
        )
        .unwrap();
        assert_eq!(c.max_retries, OpenAiVlmConfig::default().max_retries);
        assert_eq!(c.api_key_env.as_deref(), Some("K"));
        assert!(serde_json::from_str::<OpenAiVlmConfig>(r#"{"modle": "x"}"#).is_err());
    }

    #[test]
    fn bad_base_url_is_a_clear_error() {
        let e = OpenAiVlm::new(OpenAiVlmConfig {
            base_url: "localhost:8000".into(),
            ..Default::default()
        })
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("openai-vlm") && e.contains("http://"), "{e}");
    }

    #[test]
    fn decoders_validate_shape() {
        assert_eq!(
            decode_objects(&json!({"objects": ["Chair", "chair", " Floor Lamp "]})).unwrap(),
            vec!["chair", "floor lamp"]
        );
        assert!(decode_objects(&json!({"items": []})).is_err());
        // A runaway answer is cut, not processed whole.
        let many: Vec<String> = (0..200_000).map(|i| format!("thing {i}")).collect();
        let kept = decode_objects(&json!({ "objects": many })).unwrap();
        assert_eq!(kept.len(), MAX_LABELS_PER_ANSWER);
        assert_eq!(kept[0], "thing 0");
        let long = "x".repeat(MAX_REPLY_CHARS + 10) + "é";
        assert_eq!(cut_reply(long, "http://test").len(), MAX_REPLY_CHARS);
        assert!(decode_objects(&json!({"objects": [1]})).is_err());
        let r = decode_relation(&json!({"relation": "supported by", "target": "Table"})).unwrap();
        assert_eq!(
            r,
            RelationAnswer {
                relation: RelationKind::SupportedBy,
                target: "table".into()
            }
        );
        assert!(decode_relation(&json!({"relation": "levitating", "target": "x"})).is_err());
        let choices = ["wood".to_string(), "metal".to_string()];
        assert_eq!(
            decode_material(&json!({"material": " Metal "}), &choices).unwrap(),
            "metal"
        );
        assert!(decode_material(&json!({"material": "unobtainium"}), &choices).is_err());
        assert_eq!(
            decode_name(&json!({"name": " Floor Lamp."}))
                .unwrap()
                .as_deref(),
            Some("floor lamp")
        );
        assert_eq!(decode_name(&json!({"name": "None"})).unwrap(), None);
        assert!(decode_name(&json!({"label": "cup"})).is_err());
        assert!(decode_relation(&json!({"relation": "attached_to"})).is_err());
        assert_eq!(
            decode_relation(&json!({"relation": "none", "target": null}))
                .unwrap()
                .relation,
            RelationKind::None
        );
    }
}
