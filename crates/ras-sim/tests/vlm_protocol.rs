//! The real OpenAI client against the protocol-faithful sim server, with injected faults.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use ras_backends::vlm_prompts::{parse_prompt, PromptKind};
use ras_backends::{OpenAiVlm, OpenAiVlmConfig, Vlm};
use ras_scene::{Image, Mask};
use ras_sim::vlm_server::{Malformed, SimAnswerer, SimFaults, SimRequest, SimVlmServer};

const MODEL: &str = "sim/qwen3-vl";

/// Answers from a tiny "ground truth": the room holds a sofa, a lamp and a rug; the lamp stands
/// on the rug. Relation answers check that the highlight overlay actually reached the server.
struct GroundTruth;

impl SimAnswerer for GroundTruth {
    fn answer(&self, req: &SimRequest) -> Result<String, String> {
        let truth = ["sofa", "lamp", "rug"];
        match parse_prompt(&req.text).ok_or("unknown prompt")? {
            PromptKind::Discover { registry } => {
                assert_eq!(req.images.len(), 1);
                let new: Vec<&str> = truth
                    .iter()
                    .copied()
                    .filter(|t| {
                        !registry
                            .iter()
                            .any(|r| r == t || (r == "couch" && *t == "sofa"))
                    })
                    .collect();
                Ok(serde_json::json!({ "objects": new }).to_string())
            }
            PromptKind::DiscoverVideo { frames } => {
                assert_eq!(req.images.len(), frames);
                Ok(serde_json::json!({ "objects": truth }).to_string())
            }
            PromptKind::Relation { label, others } => {
                let img = &req.images[0];
                let red = img.data.chunks(3).filter(|p| p == &[255, 0, 0]).count();
                if red == 0 {
                    return Err("no highlight overlay in the image".into());
                }
                assert!(others.contains(&"rug".to_string()));
                Ok(format!(
                    r#"{{"relation": "supported_by", "target": "rug", "label": "{label}"}}"#
                ))
            }
            PromptKind::Material { label, choices } => {
                let red = req.images[0]
                    .data
                    .chunks(3)
                    .filter(|p| p == &[255, 0, 0])
                    .count();
                if red == 0 || label != "lamp" || !choices.contains(&"metal".to_string()) {
                    return Err("bad material query".into());
                }
                // Loosely formatted, as models answer: the client normalises it.
                Ok(r#"{"material": " Metal "}"#.into())
            }
            PromptKind::Name => {
                let red = req.images[0]
                    .data
                    .chunks(3)
                    .filter(|p| p == &[255, 0, 0])
                    .count();
                Ok(if red == 0 {
                    r#"{"name": "none"}"#.into()
                } else {
                    r#"{"name": " Floor Lamp "}"#.into()
                })
            }
        }
    }
}

fn frame() -> Image {
    let mut img = Image::new(32, 24, 3);
    for (i, v) in img.data.iter_mut().enumerate() {
        *v = (40 + i % 90) as u8;
    }
    img
}

fn lamp_mask() -> Mask {
    let mut m = Mask::new(32, 24);
    for y in 5..15 {
        for x in 10..20 {
            m.data[y * 32 + x] = 1;
        }
    }
    m
}

fn server(faults: SimFaults) -> SimVlmServer {
    SimVlmServer::start(Arc::new(GroundTruth), MODEL, faults).unwrap()
}

fn client(srv: &SimVlmServer, f: impl FnOnce(&mut OpenAiVlmConfig)) -> OpenAiVlm {
    let mut cfg = OpenAiVlmConfig {
        base_url: srv.base_url(),
        model: MODEL.into(),
        timeout_s: 5.0,
        max_retries: 3,
        backoff_initial_s: 0.01,
        backoff_max_s: 0.05,
        ..Default::default()
    };
    f(&mut cfg);
    OpenAiVlm::new(cfg).unwrap()
}

#[test]
fn happy_path_discovery_video_and_relation() {
    let srv = server(SimFaults::default());
    let vlm = client(&srv, |_| {});
    assert_eq!(
        vlm.discover(&frame(), &[]).unwrap(),
        vec!["sofa", "lamp", "rug"]
    );
    assert_eq!(
        vlm.discover(&frame(), &["couch".into(), "lamp".into()])
            .unwrap(),
        vec!["rug"]
    );
    assert_eq!(
        vlm.discover_video(&[frame(), frame(), frame()]).unwrap(),
        vec!["sofa", "lamp", "rug"]
    );
    let r = vlm
        .relation(
            &frame(),
            &lamp_mask(),
            "lamp",
            &["sofa".into(), "rug".into()],
        )
        .unwrap();
    assert_eq!(
        (r.relation.as_str(), r.target.as_str()),
        ("supported_by", "rug")
    );
    let m = vlm
        .material(
            &frame(),
            &lamp_mask(),
            "lamp",
            &["wood".into(), "metal".into()],
        )
        .unwrap();
    assert_eq!(m, "metal");
    // The naming query: the client sends the highlighted view and normalises the answer.
    assert_eq!(
        vlm.name_object(&frame(), &lamp_mask()).unwrap().as_deref(),
        Some("floor lamp")
    );
    assert_eq!(vlm.name_object(&frame(), &Mask::new(32, 24)).unwrap(), None);
    assert_eq!(srv.stats().completions_ok.load(Ordering::SeqCst), 7);
}

#[test]
fn models_endpoint_and_openai_response_shape() {
    let srv = server(SimFaults::default());
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .build()
        .into();
    let models: serde_json::Value = agent
        .get(format!("{}/models", srv.base_url()))
        .call()
        .unwrap()
        .into_body()
        .read_json()
        .unwrap();
    assert_eq!(models["data"][0]["id"], MODEL);
    let req = serde_json::json!({"model": MODEL, "messages": [
        {"role": "user", "content": ras_backends::vlm_prompts::discovery_video(0)}]});
    let v: serde_json::Value = agent
        .post(format!("{}/chat/completions", srv.base_url()))
        .send_json(&req)
        .unwrap()
        .into_body()
        .read_json()
        .unwrap();
    assert_eq!(v["object"], "chat.completion");
    assert_eq!(v["model"], MODEL);
    assert_eq!(v["choices"][0]["finish_reason"], "stop");
    assert_eq!(v["choices"][0]["message"]["role"], "assistant");
    assert!(v["id"].as_str().unwrap().starts_with("chatcmpl-"));
    assert!(v["created"].as_u64().unwrap() > 1_600_000_000);
    assert!(v["usage"]["total_tokens"].as_u64().unwrap() > 0);
    // Wrong model name: OpenAI-style 404 error body.
    let bad = serde_json::json!({"model": "nope", "messages": [{"role": "user", "content": "hi"}]});
    let r = agent
        .post(format!("{}/chat/completions", srv.base_url()))
        .send_json(&bad)
        .unwrap();
    assert_eq!(r.status().as_u16(), 404);
}

#[test]
fn wrong_model_is_not_retried_and_names_the_url() {
    let srv = server(SimFaults::default());
    let vlm = client(&srv, |c| c.model = "other-model".into());
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("HTTP 404") && e.contains(&srv.base_url()) && e.contains("other-model"),
        "{e}"
    );
    assert_eq!(
        srv.stats().requests.load(Ordering::SeqCst),
        1,
        "4xx must not be retried"
    );
}

#[test]
fn repairable_malformed_json_needs_no_second_request() {
    let srv = server(SimFaults {
        malformed_first: 1,
        malformed: Malformed::Repairable,
        ..Default::default()
    });
    let vlm = client(&srv, |_| {});
    assert_eq!(
        vlm.discover(&frame(), &["sofa".into()]).unwrap(),
        vec!["lamp", "rug"]
    );
    assert_eq!(srv.stats().requests.load(Ordering::SeqCst), 1);
}

#[test]
fn unrepairable_json_is_retried_once_with_follow_up_then_errors() {
    let srv = server(SimFaults {
        malformed_first: 1,
        malformed: Malformed::Unrepairable,
        ..Default::default()
    });
    let vlm = client(&srv, |_| {});
    let r = vlm
        .relation(&frame(), &lamp_mask(), "lamp", &["rug".into()])
        .unwrap();
    assert_eq!(r.target, "rug");
    assert_eq!(
        srv.stats().requests.load(Ordering::SeqCst),
        2,
        "one follow-up request"
    );

    let srv = server(SimFaults {
        malformed_first: 10,
        malformed: Malformed::Unrepairable,
        ..Default::default()
    });
    let vlm = client(&srv, |_| {});
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("openai-vlm") && e.contains("no valid JSON") && e.contains("Sorry"),
        "{e}"
    );
    assert_eq!(
        srv.stats().requests.load(Ordering::SeqCst),
        2,
        "exactly one follow-up"
    );
}

#[test]
fn reply_cut_off_at_max_tokens_names_the_setting_and_is_not_asked_again() {
    let srv = server(SimFaults {
        malformed_first: 10,
        malformed: Malformed::CutOffWhileThinking,
        ..Default::default()
    });
    let vlm = client(&srv, |c| c.max_tokens = 64);
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("max_tokens = 64") && e.contains("finish_reason") && e.contains("raise"),
        "{e}"
    );
    assert_eq!(
        srv.stats().requests.load(Ordering::SeqCst),
        1,
        "a cut-off reply is not followed up: it would stop at the same place"
    );
}

#[test]
fn timeouts_are_retried_then_reported() {
    // First request stalls past the client timeout; the retry succeeds.
    let srv = server(SimFaults {
        delay: Duration::from_millis(800),
        delay_first: Some(1),
        ..Default::default()
    });
    let vlm = client(&srv, |c| c.timeout_s = 0.3);
    assert_eq!(vlm.discover(&frame(), &[]).unwrap().len(), 3);
    assert_eq!(srv.stats().requests.load(Ordering::SeqCst), 2);

    // Always slow: gives up after 1 + max_retries attempts with a timeout message.
    let srv = server(SimFaults {
        delay: Duration::from_millis(600),
        ..Default::default()
    });
    let vlm = client(&srv, |c| {
        c.timeout_s = 0.2;
        c.max_retries = 1;
    });
    let t = Instant::now();
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("timed out")
            && e.contains("gave up after 2 attempts")
            && e.contains(&srv.base_url()),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(3));
}

#[test]
fn http_429_then_success() {
    let srv = server(SimFaults {
        status_429_first: 2,
        ..Default::default()
    });
    let vlm = client(&srv, |_| {});
    assert_eq!(vlm.discover(&frame(), &[]).unwrap().len(), 3);
    assert_eq!(srv.stats().requests.load(Ordering::SeqCst), 3);
}

#[test]
fn http_500_then_success_and_exhaustion() {
    let srv = server(SimFaults {
        status_500_first: 3,
        ..Default::default()
    });
    let vlm = client(&srv, |_| {});
    assert_eq!(vlm.discover_video(&[frame()]).unwrap().len(), 3);
    assert_eq!(srv.stats().requests.load(Ordering::SeqCst), 4);

    let srv = server(SimFaults {
        status_500_first: 100,
        ..Default::default()
    });
    let vlm = client(&srv, |c| c.max_retries = 2);
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("HTTP 500") && e.contains("Injected server error") && e.contains("3 attempts"),
        "{e}"
    );
}

#[test]
fn server_down_is_a_clear_error() {
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    };
    let base = format!("http://127.0.0.1:{port}/v1");
    let vlm = OpenAiVlm::new(OpenAiVlmConfig {
        base_url: base.clone(),
        model: MODEL.into(),
        max_retries: 1,
        backoff_initial_s: 0.01,
        ..Default::default()
    })
    .unwrap();
    let e = vlm.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("openai-vlm") && e.contains(&base) && e.contains("connection refused"),
        "{e}"
    );
}

#[test]
fn concurrency_limit_is_shared_by_clones() {
    let srv = server(SimFaults {
        delay: Duration::from_millis(150),
        ..Default::default()
    });
    let vlm = client(&srv, |c| c.max_concurrency = 2);
    let t = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..6 {
            let v = vlm.clone();
            s.spawn(move || v.discover(&frame(), &[]).unwrap());
        }
    });
    let max = srv.stats().max_in_flight.load(Ordering::SeqCst);
    assert_eq!(max, 2, "server saw {max} concurrent requests");
    // 6 requests, 2 at a time, 150 ms each: at least 3 rounds.
    assert!(
        t.elapsed() >= Duration::from_millis(440),
        "{:?}",
        t.elapsed()
    );
}

#[test]
fn api_key_from_named_env_var_is_sent() {
    let srv = server(SimFaults {
        api_key: Some("sekrit".into()),
        ..Default::default()
    });
    std::env::set_var("RAS_TEST_VLM_KEY", "sekrit");
    let ok = client(&srv, |c| c.api_key_env = Some("RAS_TEST_VLM_KEY".into()));
    assert_eq!(ok.discover(&frame(), &[]).unwrap().len(), 3);
    let no_key = client(&srv, |c| {
        c.api_key_env = Some("RAS_TEST_VLM_KEY_UNSET".into())
    });
    let e = no_key.discover(&frame(), &[]).unwrap_err().to_string();
    assert!(
        e.contains("HTTP 401") && e.contains("Invalid API key"),
        "{e}"
    );
}
