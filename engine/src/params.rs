//! Node parameters: validation against a node type's [`ParamSpec`]s and typed access.
//!
//! Params are checked when a graph loads (unknown name, wrong kind, out of range, missing
//! required), so a typo never surfaces an hour into a run. The checked params, with defaults
//! filled in, are canonical JSON (sorted keys), which is what the cache key hashes.

use ras_plugin_api::abi::{ParamKind, ParamSpec};
use serde_json::{Map, Value as Json};

use crate::node::NodeError;

/// Validated params of one node instance, defaults included.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params(pub Map<String, Json>);

impl Params {
    /// Params given in code (tests, benches), taken as already valid: no spec is checked.
    pub fn from_pairs(pairs: &[(&str, Json)]) -> Params {
        Params(
            pairs
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect(),
        )
    }

    /// The raw JSON value, if the param is set (optional params without a default are not).
    pub fn get(&self, name: &str) -> Option<&Json> {
        self.0.get(name)
    }

    fn need(&self, name: &str) -> Result<&Json, NodeError> {
        self.0.get(name).ok_or_else(|| NodeError::Param {
            param: name.into(),
            message: "missing".into(),
        })
    }

    /// A number param; an error naming the param if it is missing or not a number.
    pub fn f64(&self, name: &str) -> Result<f64, NodeError> {
        self.need(name)?
            .as_f64()
            .ok_or_else(|| bad(name, "expected a number"))
    }

    /// An integer param; an error naming the param if it is missing or not an integer.
    pub fn i64(&self, name: &str) -> Result<i64, NodeError> {
        self.need(name)?
            .as_i64()
            .ok_or_else(|| bad(name, "expected an integer"))
    }

    /// A non-negative integer param (counts, sizes).
    pub fn usize(&self, name: &str) -> Result<usize, NodeError> {
        let v = self.i64(name)?;
        usize::try_from(v).map_err(|_| bad(name, "expected a non-negative integer"))
    }

    /// A boolean param.
    pub fn bool(&self, name: &str) -> Result<bool, NodeError> {
        self.need(name)?
            .as_bool()
            .ok_or_else(|| bad(name, "expected true or false"))
    }

    /// A string param.
    pub fn str(&self, name: &str) -> Result<&str, NodeError> {
        self.need(name)?
            .as_str()
            .ok_or_else(|| bad(name, "expected a string"))
    }

    /// Sorted-key JSON of every param, defaults included: the form the cache key hashes, so two
    /// spellings of the same params share entries.
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(&Json::Object(self.0.clone())).expect("params serialise")
    }
}

fn bad(name: &str, msg: &str) -> NodeError {
    NodeError::Param {
        param: name.into(),
        message: msg.into(),
    }
}

/// Why a param was refused at load time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// The node type has no param of this name (usually a typo).
    #[error("unknown param `{name}` (this node type takes: {known})")]
    Unknown {
        /// The name as written.
        name: String,
        /// The type's params, comma-separated, for the message.
        known: String,
    },
    /// The value has the wrong kind or is out of the spec's range or choices.
    #[error("param `{name}`: {message}")]
    Invalid {
        /// The param.
        name: String,
        /// What the spec expected.
        message: String,
    },
    /// A required param (no default) was not given.
    #[error("param `{name}` is required")]
    Missing {
        /// The param.
        name: String,
    },
}

/// Checks `given` against `specs`, coercing where a user would expect it (`--set k=3` gives an
/// integer that a float param accepts), and fills defaults.
pub fn validate(specs: &[ParamSpec], given: &Map<String, Json>) -> Result<Params, ParamError> {
    for name in given.keys() {
        if !specs.iter().any(|s| &s.name == name) {
            let known = if specs.is_empty() {
                "no params".to_string()
            } else {
                specs
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            return Err(ParamError::Unknown {
                name: name.clone(),
                known,
            });
        }
    }
    let mut out = Map::new();
    for spec in specs {
        let v = match given.get(&spec.name).or(spec.default.as_ref()) {
            Some(v) => v.clone(),
            None => {
                return Err(ParamError::Missing {
                    name: spec.name.clone(),
                })
            }
        };
        let v = check(spec, v).map_err(|message| ParamError::Invalid {
            name: spec.name.clone(),
            message,
        })?;
        out.insert(spec.name.clone(), v);
    }
    Ok(Params(out))
}

fn check(spec: &ParamSpec, v: Json) -> Result<Json, String> {
    match &spec.kind {
        ParamKind::Int { min, max } => {
            let i = v
                .as_i64()
                .ok_or_else(|| format!("expected an integer, got {v}"))?;
            if min.is_some_and(|m| i < m) || max.is_some_and(|m| i > m) {
                return Err(format!(
                    "{i} is outside {}",
                    range(min.map(|x| x as f64), max.map(|x| x as f64))
                ));
            }
            Ok(Json::from(i))
        }
        ParamKind::Float { min, max } => {
            let f = v
                .as_f64()
                .ok_or_else(|| format!("expected a number, got {v}"))?;
            if !f.is_finite() || min.is_some_and(|m| f < m) || max.is_some_and(|m| f > m) {
                return Err(format!("{f} is outside {}", range(*min, *max)));
            }
            Ok(serde_json::json!(f))
        }
        ParamKind::Bool => v
            .as_bool()
            .map(Json::from)
            .ok_or_else(|| format!("expected true or false, got {v}")),
        ParamKind::String => v
            .as_str()
            .map(Json::from)
            .ok_or_else(|| format!("expected a string, got {v}")),
        ParamKind::Enum { choices } => {
            let s = v
                .as_str()
                .ok_or_else(|| format!("expected one of {}, got {v}", choices.join("|")))?;
            if choices.iter().any(|c| c == s) {
                Ok(Json::from(s))
            } else {
                Err(format!("`{s}` is not one of {}", choices.join("|")))
            }
        }
        ParamKind::Json => Ok(v),
    }
}

fn range(min: Option<f64>, max: Option<f64>) -> String {
    match (min, max) {
        (Some(a), Some(b)) => format!("[{a}, {b}]"),
        (Some(a), None) => format!("[{a}, inf)"),
        (None, Some(b)) => format!("(-inf, {b}]"),
        (None, None) => "the allowed range".into(),
    }
}

/// Parses the value side of `--set k=v` as YAML, so `3`, `0.5`, `true`, `[1, 2]` and bare words
/// all mean what a user expects.
pub fn parse_cli_value(s: &str) -> Json {
    serde_yaml_ng::from_str::<Json>(s).unwrap_or_else(|_| Json::String(s.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec {
                name: "k".into(),
                kind: ParamKind::Int {
                    min: Some(1),
                    max: None,
                },
                default: Some(json!(20)),
                doc: String::new(),
            },
            ParamSpec {
                name: "tau".into(),
                kind: ParamKind::Float {
                    min: Some(0.0),
                    max: None,
                },
                default: Some(json!(3.0)),
                doc: String::new(),
            },
            ParamSpec {
                name: "mode".into(),
                kind: ParamKind::Enum {
                    choices: vec!["a".into(), "b".into()],
                },
                default: None,
                doc: String::new(),
            },
        ]
    }

    #[test]
    fn defaults_fill_and_ints_coerce_to_floats() {
        let p = validate(
            &specs(),
            json!({"mode": "a", "tau": 2}).as_object().unwrap(),
        )
        .unwrap();
        assert_eq!(p.i64("k").unwrap(), 20);
        assert_eq!(p.f64("tau").unwrap(), 2.0);
    }

    #[test]
    fn errors_name_the_param() {
        let e = validate(&specs(), json!({"mode": "a", "kk": 1}).as_object().unwrap()).unwrap_err();
        assert!(
            matches!(e, ParamError::Unknown { ref name, .. } if name == "kk"),
            "{e}"
        );
        let e = validate(&specs(), json!({"mode": "c"}).as_object().unwrap()).unwrap_err();
        assert!(e.to_string().contains("mode"), "{e}");
        let e = validate(&specs(), json!({"mode": "a", "k": 0}).as_object().unwrap()).unwrap_err();
        assert!(e.to_string().contains("outside"), "{e}");
        let e = validate(&specs(), json!({}).as_object().unwrap()).unwrap_err();
        assert_eq!(
            e,
            ParamError::Missing {
                name: "mode".into()
            }
        );
    }

    #[test]
    fn cli_values_parse_as_yaml() {
        assert_eq!(parse_cli_value("3"), json!(3));
        assert_eq!(parse_cli_value("0.5"), json!(0.5));
        assert_eq!(parse_cli_value("true"), json!(true));
        assert_eq!(parse_cli_value("sam3-onnx"), json!("sam3-onnx"));
    }
}
