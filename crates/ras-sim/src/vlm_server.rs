//! A local OpenAI-compatible chat-completions server whose answers come from a [`SimAnswerer`].
//!
//! WHY: the default pipeline (synthetic benchmark, no weights) should still run the real VLM
//! client over the real protocol, so that the code users run against vLLM / SGLang / llama.cpp /
//! Ollama is the code the benchmark exercises. The simulated answerer (which reads ground truth)
//! plugs in behind this server; tests use its fault injection to drive the client's retry,
//! timeout and JSON-repair paths.
//!
//! Protocol: `POST /v1/chat/completions` answers with the OpenAI `chat.completion` object (`id`,
//! `object`, `created`, `model`, `choices[0].message.content`, `finish_reason`, `usage`);
//! `GET /v1/models` lists the one model; errors use OpenAI's `{"error": {"message", "type",
//! "code"}}` body. Requests are handled on their own threads, so a delayed answer does not block
//! others (needed to observe the client's concurrency limit).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine;
use ras_scene::Image;
use serde_json::{json, Value};

use ras_backends::image_util;

/// What the answerer sees of one request.
#[derive(Clone, Debug)]
pub struct SimRequest {
    /// `model` of the request.
    pub model: String,
    /// The text parts of the last user message, joined by newlines.
    pub text: String,
    /// Images of the last user message, decoded from their data URLs, in order.
    pub images: Vec<Image>,
    /// The full `messages` array as sent (follow-up turns included).
    pub messages: Value,
    /// `max_tokens` of the request, if given.
    pub max_tokens: Option<u64>,
    /// `temperature` of the request, if given.
    pub temperature: Option<f64>,
}

/// Produces the assistant's content for a request. `Err` becomes an HTTP 500 with the message.
/// Use [`ras_backends::vlm_prompts::parse_prompt`] on `req.text` to know what is asked.
pub trait SimAnswerer: Send + Sync {
    /// The assistant message content for `req`.
    fn answer(&self, req: &SimRequest) -> Result<String, String>;
}

impl<F: Fn(&SimRequest) -> Result<String, String> + Send + Sync> SimAnswerer for F {
    fn answer(&self, req: &SimRequest) -> Result<String, String> {
        self(req)
    }
}

/// How an injected malformed reply looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Malformed {
    /// The true answer with single quotes, trailing commas, prose around it and a fence: what
    /// small models emit; the client must repair it without another request.
    #[default]
    Repairable,
    /// Prose with no JSON at all; the client must ask again.
    Unrepairable,
    /// What vLLM / SGLang with a reasoning parser send when a thinking model reaches
    /// `max_tokens` before answering: `content: null`, the thoughts in `reasoning_content`,
    /// `finish_reason: "length"`. The client must say to raise `max_tokens`, not ask again.
    CutOffWhileThinking,
}

/// Fault injection, counted over completion requests (GET /v1/models is never faulted).
#[derive(Clone, Debug, Default)]
pub struct SimFaults {
    /// Answer the first N completions with HTTP 429 (with `Retry-After: 0`).
    pub status_429_first: usize,
    /// Answer the first N completions (after the 429s) with HTTP 500.
    pub status_500_first: usize,
    /// Corrupt the content of the first N successful completions.
    pub malformed_first: usize,
    /// What the corrupted replies look like.
    pub malformed: Malformed,
    /// Sleep this long before answering each completion.
    pub delay: Duration,
    /// Apply `delay` only to the first N completions (`None` = all).
    pub delay_first: Option<usize>,
    /// If set, require `Authorization: Bearer <key>` (401 otherwise).
    pub api_key: Option<String>,
}

/// Counters for tests and logs.
#[derive(Debug, Default)]
pub struct SimStats {
    /// HTTP requests received (every route).
    pub requests: AtomicUsize,
    /// Completions answered with 200.
    pub completions_ok: AtomicUsize,
    /// Requests being served now.
    pub in_flight: AtomicUsize,
    /// Most requests served at once (what concurrency tests check).
    pub max_in_flight: AtomicUsize,
}

struct Shared {
    answerer: Arc<dyn SimAnswerer>,
    faults: SimFaults,
    model: String,
    stats: SimStats,
    /// Completion requests seen (fault counters).
    completions: AtomicUsize,
    ok_count: AtomicUsize,
}

/// A running server; stops when dropped.
pub struct SimVlmServer {
    server: Arc<tiny_http::Server>,
    addr: std::net::SocketAddr,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl SimVlmServer {
    /// Binds `127.0.0.1:0` and serves until dropped.
    pub fn start(
        answerer: Arc<dyn SimAnswerer>,
        model: &str,
        faults: SimFaults,
    ) -> std::io::Result<Self> {
        Self::start_on("127.0.0.1:0", answerer, model, faults)
    }

    /// Binds `addr` (e.g. `127.0.0.1:8000` to stand in for a real server).
    pub fn start_on(
        addr: &str,
        answerer: Arc<dyn SimAnswerer>,
        model: &str,
        faults: SimFaults,
    ) -> std::io::Result<Self> {
        let server = tiny_http::Server::http(addr).map_err(std::io::Error::other)?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| std::io::Error::other("server bound a non-IP address"))?;
        let server = Arc::new(server);
        let shared = Arc::new(Shared {
            answerer,
            faults,
            model: model.to_string(),
            stats: SimStats::default(),
            completions: AtomicUsize::new(0),
            ok_count: AtomicUsize::new(0),
        });
        let (srv, sh) = (server.clone(), shared.clone());
        let thread = std::thread::Builder::new()
            .name("vlm-sim-accept".into())
            .spawn(move || {
                for rq in srv.incoming_requests() {
                    let sh = sh.clone();
                    std::thread::spawn(move || handle(&sh, rq));
                }
            })?;
        Ok(SimVlmServer {
            server,
            addr,
            shared,
            thread: Some(thread),
        })
    }

    /// The address the server listens on (the port the OS chose, for `127.0.0.1:0`).
    pub fn addr(&self) -> std::net::SocketAddr {
        self.addr
    }

    /// `http://127.0.0.1:PORT/v1`, what goes into the client's `base_url`.
    pub fn base_url(&self) -> String {
        format!("http://{}/v1", self.addr)
    }

    /// The counters so far.
    pub fn stats(&self) -> &SimStats {
        &self.shared.stats
    }
}

impl Drop for SimVlmServer {
    fn drop(&mut self) {
        self.server.unblock();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn now_s() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn respond_json(rq: tiny_http::Request, status: u16, body: &Value, extra: &[(&str, &str)]) {
    let mut resp = tiny_http::Response::from_string(body.to_string()).with_status_code(status);
    let ct =
        tiny_http::Header::from_bytes("Content-Type", "application/json").expect("static header");
    resp = resp.with_header(ct);
    for (k, v) in extra {
        if let Ok(h) = tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()) {
            resp = resp.with_header(h);
        }
    }
    let _ = rq.respond(resp);
}

fn error_body(message: &str, kind: &str, code: u16) -> Value {
    json!({"error": {"message": message, "type": kind, "param": null, "code": code}})
}

struct InFlight<'a>(&'a SimStats);
impl<'a> InFlight<'a> {
    fn enter(s: &'a SimStats) -> Self {
        let now = s.in_flight.fetch_add(1, Ordering::SeqCst) + 1;
        s.max_in_flight.fetch_max(now, Ordering::SeqCst);
        InFlight(s)
    }
}
impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::SeqCst);
    }
}

fn handle(sh: &Shared, mut rq: tiny_http::Request) {
    sh.stats.requests.fetch_add(1, Ordering::SeqCst);
    let url = rq.url().split('?').next().unwrap_or("").to_string();
    let method = rq.method().clone();
    if let Some(key) = &sh.faults.api_key {
        let want = format!("Bearer {key}");
        let ok = rq
            .headers()
            .iter()
            .any(|h| h.field.equiv("Authorization") && h.value.as_str() == want);
        if !ok {
            return respond_json(
                rq,
                401,
                &error_body("Invalid API key", "invalid_request_error", 401),
                &[],
            );
        }
    }
    match (method, url.as_str()) {
        (tiny_http::Method::Get, "/v1/models") => {
            let body = json!({"object": "list", "data": [
                {"id": sh.model, "object": "model", "created": now_s(), "owned_by": "ras-sim"}]});
            respond_json(rq, 200, &body, &[]);
        }
        (tiny_http::Method::Post, "/v1/chat/completions") => {
            let guard = InFlight::enter(&sh.stats);
            let (status, body, extra) = completion(sh, &mut rq);
            // Leave the in-flight count before the reply is written: a client holding its reply
            // may send its next request at once, and must not be counted twice.
            drop(guard);
            respond_json(rq, status, &body, &extra);
        }
        (_, path) => {
            let b = error_body(
                &format!("no route for {path}"),
                "invalid_request_error",
                404,
            );
            respond_json(rq, 404, &b, &[]);
        }
    }
}

type Reply = (u16, Value, Vec<(&'static str, &'static str)>);

/// One chat completion: the reply's status, body and extra headers.
fn completion(sh: &Shared, rq: &mut tiny_http::Request) -> Reply {
    let n = sh.completions.fetch_add(1, Ordering::SeqCst);
    let f = &sh.faults;
    if f.delay_first.is_none_or(|k| n < k) && !f.delay.is_zero() {
        std::thread::sleep(f.delay);
    }
    if n < f.status_429_first {
        let b = error_body("Rate limit reached, retry later", "rate_limit_error", 429);
        return (429, b, vec![("Retry-After", "0")]);
    }
    if n < f.status_429_first + f.status_500_first {
        let b = error_body("Injected server error", "server_error", 500);
        return (500, b, vec![]);
    }
    let mut body = String::new();
    if let Err(e) = std::io::Read::read_to_string(rq.as_reader(), &mut body) {
        return (
            400,
            error_body(
                &format!("unreadable body: {e}"),
                "invalid_request_error",
                400,
            ),
            vec![],
        );
    }
    let req = match parse_request(&body) {
        Ok(r) => r,
        Err(m) => return (400, error_body(&m, "invalid_request_error", 400), vec![]),
    };
    if req.model != sh.model {
        let m = format!(
            "The model `{}` does not exist (serving `{}`)",
            req.model, sh.model
        );
        return (404, error_body(&m, "NotFoundError", 404), vec![]);
    }
    let content = match sh.answerer.answer(&req) {
        Ok(c) => c,
        Err(m) => return (500, error_body(&m, "server_error", 500), vec![]),
    };
    let k = sh.ok_count.fetch_add(1, Ordering::SeqCst);
    let faulted = k < f.malformed_first;
    let content = if faulted {
        corrupt(&content, f.malformed)
    } else {
        content
    };
    sh.stats.completions_ok.fetch_add(1, Ordering::SeqCst);
    let prompt_tokens = body.len() / 4;
    let completion_tokens = content.len().div_ceil(4);
    let (message, finish_reason) = if faulted && f.malformed == Malformed::CutOffWhileThinking {
        let m = json!({"role": "assistant", "content": null, "reasoning_content": content});
        (m, "length")
    } else {
        (json!({"role": "assistant", "content": content}), "stop")
    };
    let out = json!({
        "id": format!("chatcmpl-sim-{n}"),
        "object": "chat.completion",
        "created": now_s(),
        "model": sh.model,
        "choices": [{
            "index": 0,
            "message": message,
            "logprobs": null,
            "finish_reason": finish_reason
        }],
        "usage": {
            "prompt_tokens": prompt_tokens,
            "completion_tokens": completion_tokens,
            "total_tokens": prompt_tokens + completion_tokens
        }
    });
    (200, out, vec![])
}

fn corrupt(content: &str, kind: Malformed) -> String {
    match kind {
        Malformed::Unrepairable => {
            "Sorry, I am not able to describe this image in the requested format.".into()
        }
        Malformed::CutOffWhileThinking => {
            format!("The user wants a JSON answer. Candidates so far: {content}. Let me check")
        }
        Malformed::Repairable => {
            let mut s = content.replace('"', "'");
            if let Some(i) = s.rfind('}') {
                s.insert(i, ',');
            }
            if let Some(i) = s.rfind(']') {
                s.insert(i, ',');
            }
            format!("Sure! Here is the answer:\n```json\n{s}\n```\nLet me know if you need more.")
        }
    }
}

/// Decodes a chat-completions request body into a [`SimRequest`].
pub fn parse_request(body: &str) -> Result<SimRequest, String> {
    let v: Value = serde_json::from_str(body).map_err(|e| format!("request is not JSON: {e}"))?;
    let model = v
        .get("model")
        .and_then(Value::as_str)
        .ok_or("missing `model`")?
        .to_string();
    let messages = v
        .get("messages")
        .and_then(Value::as_array)
        .ok_or("missing `messages` array")?;
    let last_user = messages
        .iter()
        .rev()
        .find(|m| m.get("role").and_then(Value::as_str) == Some("user"))
        .ok_or("no user message")?;
    // The first user message carries the images; the text is the last user turn's plus the
    // original question (follow-ups only say "reply with JSON").
    let first_user = messages
        .iter()
        .find(|m| m.get("role").and_then(Value::as_str) == Some("user"))
        .ok_or("no user message")?;
    let mut texts = Vec::new();
    let mut images = Vec::new();
    for msg in [first_user, last_user] {
        match msg.get("content") {
            Some(Value::String(s)) => texts.push(s.clone()),
            Some(Value::Array(parts)) => {
                for p in parts {
                    match p.get("type").and_then(Value::as_str) {
                        Some("text") => texts.push(
                            p.get("text")
                                .and_then(Value::as_str)
                                .unwrap_or("")
                                .to_string(),
                        ),
                        Some("image_url") if std::ptr::eq(msg, first_user) => {
                            let url = p
                                .pointer("/image_url/url")
                                .and_then(Value::as_str)
                                .ok_or("image_url part without image_url.url")?;
                            images.push(decode_data_url(url)?);
                        }
                        Some("image_url") => {}
                        other => return Err(format!("unsupported content part type {other:?}")),
                    }
                }
            }
            _ => return Err("message without content".into()),
        }
        if std::ptr::eq(first_user, last_user) {
            break;
        }
    }
    Ok(SimRequest {
        model,
        text: texts.join("\n"),
        images,
        messages: Value::Array(messages.clone()),
        max_tokens: v.get("max_tokens").and_then(Value::as_u64),
        temperature: v.get("temperature").and_then(Value::as_f64),
    })
}

fn decode_data_url(url: &str) -> Result<Image, String> {
    let rest = url
        .strip_prefix("data:")
        .ok_or("image_url is not a data: URL (the sim cannot fetch)")?;
    let (meta, data) = rest.split_once(',').ok_or("malformed data URL")?;
    if !meta.ends_with(";base64") {
        return Err("data URL is not base64".into());
    }
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(data)
        .map_err(|e| format!("bad base64 in data URL: {e}"))?;
    let dy = image::load_from_memory(&bytes)
        .map_err(|e| format!("undecodable image in data URL: {e}"))?;
    Ok(image_util::from_rgb(&dy.to_rgb8()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repairable_corruption_is_repairable_and_actually_corrupt() {
        let c = corrupt(r#"{"objects": ["lamp", "rug"]}"#, Malformed::Repairable);
        assert!(serde_json::from_str::<Value>(&c).is_err());
        assert_eq!(
            ras_backends::vlm_json::extract_json(&c).unwrap(),
            json!({"objects": ["lamp", "rug"]})
        );
        assert!(
            ras_backends::vlm_json::extract_json(&corrupt("{}", Malformed::Unrepairable)).is_err()
        );
    }

    #[test]
    fn parse_request_rejects_non_data_urls() {
        let b = json!({"model": "m", "messages": [{"role": "user", "content": [
            {"type": "image_url", "image_url": {"url": "http://x/y.png"}}]}]});
        assert!(parse_request(&b.to_string())
            .unwrap_err()
            .contains("data: URL"));
    }
}
