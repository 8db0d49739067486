//! The project's VLM prompts, and their inverse for simulated answerers.
//!
//! Every prompt embeds its variable parts (registry, label, other objects) as one JSON value on
//! a line of its own after a fixed tag, so that [`parse_prompt`] can recover them exactly. That
//! lets the simulated VLM (served by `ras-sim`) answer from ground truth while the
//! real client and the real wire protocol run unchanged.

use ras_scene::RelationKind;

/// What a prompt asks; recovered by [`parse_prompt`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PromptKind {
    /// Progressive discovery on one frame, against the current registry.
    Discover {
        /// Category names already registered.
        registry: Vec<String>,
    },
    /// Global video inference: all frames in one request.
    DiscoverVideo {
        /// Number of frames sent.
        frames: usize,
    },
    /// Relation of the highlighted object `label` to `others` (plus `floor` / `wall`).
    Relation {
        /// The highlighted object's label.
        label: String,
        /// Labels of the other objects it may relate to.
        others: Vec<String>,
    },
    /// The material most of the highlighted object `label` is made of, one of `choices`.
    Material {
        /// The highlighted object's label.
        label: String,
        /// The material names to choose from.
        choices: Vec<String>,
    },
    /// The everyday name of the highlighted object, or `none` when it is not one object.
    Name,
}

const REGISTRY_TAG: &str = "REGISTRY:";
const FRAMES_TAG: &str = "FRAMES:";
const LABEL_TAG: &str = "OBJECT:";
const OTHERS_TAG: &str = "OTHERS:";
const MATERIALS_TAG: &str = "MATERIALS:";
const QUERY_TAG: &str = "QUERY:";

/// The follow-up sent when a reply was not parsable JSON.
pub const JSON_ONLY_FOLLOW_UP: &str = "Your previous reply was not valid JSON in the requested \
shape. Reply with valid JSON only, exactly in the requested shape, with no other text.";

/// The system message: short, because some servers (llama.cpp with small context) truncate.
pub const SYSTEM: &str = "You are a precise visual annotator for 3D scene reconstruction. \
You always answer with a single JSON object and nothing else.";

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).expect("strings serialise")
}

/// Progressive discovery: only objects not in the registry; synonyms count as present.
pub fn discovery(registry: &[String]) -> String {
    format!(
        "List the objects visible in this image that are NOT in this registry of already known \
object categories.\n{REGISTRY_TAG} {}\n\
Treat synonyms as the same category (e.g. sofa/couch, tv/television, rug/carpet) and do not \
repeat registry entries under another name. Name each category with a short lowercase singular \
noun phrase (\"chair\", \"floor lamp\"). Include furniture, appliances, decorations and items on \
surfaces; exclude walls, floor, ceiling and people. If nothing new is visible, answer with an \
empty list.\nAnswer as JSON {{\"objects\": [\"...\"]}}",
        json_list(registry)
    )
}

/// Global video inference: one request with all frames.
pub fn discovery_video(frames: usize) -> String {
    format!(
        "These images are frames of one video walking through a room.\n{FRAMES_TAG} {frames}\n\
List every distinct object category visible in any of the frames, each once (treat synonyms \
such as sofa/couch as the same category). Name each with a short lowercase singular noun phrase. \
Include furniture, appliances, decorations and items on surfaces; exclude walls, floor, ceiling \
and people.\nAnswer as JSON {{\"objects\": [\"...\"]}}"
    )
}

/// Relation of the highlighted object. The image carries the object's mask tinted and outlined
/// in red (see [`crate::image_util::highlight_mask`]).
pub fn relation(label: &str, others: &[String]) -> String {
    let label_json = serde_json::to_string(label).expect("string serialises");
    format!(
        "The object highlighted in red (tinted and outlined) in this image is:\n{LABEL_TAG} \
{label_json}\nOther objects in the scene:\n{OTHERS_TAG} {}\n\
What is the physical relation of the highlighted object to its surroundings? Choose one:\n\
- supported_by: it rests on top of another object or on the floor\n\
- attached_to: it is mounted on a wall or fixed to another object (e.g. a wall shelf, a TV on a \
wall)\n\
- embedded_in: it is set into a wall or object (e.g. a window, a door, a built-in oven)\n\
- none: none of the above\n\
The target must be one of the other objects, \"floor\" or \"wall\" (empty for none).\n\
Answer JSON {{\"relation\": \"supported_by|attached_to|embedded_in|none\", \"target\": \"...\"}}",
        json_list(others)
    )
}

/// The material of the highlighted object (for the simulation's mass and friction). The image
/// carries the object's mask as for [`relation`].
pub fn material(label: &str, choices: &[String]) -> String {
    let label_json = serde_json::to_string(label).expect("string serialises");
    format!(
        "The object highlighted in red (tinted and outlined) in this image is:\n{LABEL_TAG} \
{label_json}\nWhat material is most of its volume made of? Choose exactly one of:\n\
{MATERIALS_TAG} {}\n\
Judge by what you see (a metal chair is metal, an upholstered chair is upholstery), not by the \
name alone.\nAnswer JSON {{\"material\": \"...\"}}",
        json_list(choices)
    )
}

/// The name of the highlighted object, asked per view to canonicalise the discovery's names
/// (`dedup.canonical_labels`). The detection's own label is deliberately not shown: each view
/// is meant to be an independent vote, and a model told a name tends to repeat it.
pub fn name() -> String {
    format!(
        "Look at the object highlighted in red (tinted and outlined) in this image.\n\
{QUERY_TAG} \"name\"\n\
Name it with its most common everyday name: a short lowercase singular noun phrase for the \
kind of object (\"chair\", \"floor lamp\", \"book\"), without colour, size, material or brand, \
and the general word rather than a rare or regional one. If the highlighted region is not a \
single object (a wall, the floor, empty space, or several unrelated things), answer \"none\".\n\
Answer JSON {{\"name\": \"...\"}}"
    )
}

fn tagged_json<T: serde::de::DeserializeOwned>(text: &str, tag: &str) -> Option<T> {
    let line = text.lines().find_map(|l| l.trim().strip_prefix(tag))?;
    serde_json::from_str(line.trim()).ok()
}

/// Recovers what a prompt built by this module asks. `None` for any other text.
pub fn parse_prompt(text: &str) -> Option<PromptKind> {
    if let Some(registry) = tagged_json::<Vec<String>>(text, REGISTRY_TAG) {
        return Some(PromptKind::Discover { registry });
    }
    if let Some(frames) = tagged_json::<usize>(text, FRAMES_TAG) {
        return Some(PromptKind::DiscoverVideo { frames });
    }
    if tagged_json::<String>(text, QUERY_TAG).as_deref() == Some("name") {
        return Some(PromptKind::Name);
    }
    let label = tagged_json::<String>(text, LABEL_TAG)?;
    if let Some(choices) = tagged_json::<Vec<String>>(text, MATERIALS_TAG) {
        return Some(PromptKind::Material { label, choices });
    }
    let others = tagged_json::<Vec<String>>(text, OTHERS_TAG)?;
    Some(PromptKind::Relation { label, others })
}

/// Normalises a category name: lowercase, single spaces, trimmed of punctuation.
pub fn normalise_label(s: &str) -> String {
    s.trim()
        .trim_matches(|c: char| c.is_ascii_punctuation() && c != '-')
        .to_lowercase()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Maps a relation word a model may say to the canonical vocabulary; `None` if it is none of
/// them.
pub fn normalise_relation(s: &str) -> Option<RelationKind> {
    let k = s.trim().to_lowercase().replace([' ', '-'], "_");
    Some(match k.as_str() {
        "supported_by" | "supported" | "on" | "on_top_of" | "rests_on" => RelationKind::SupportedBy,
        "attached_to" | "attached" | "mounted_on" | "hung_on" => RelationKind::AttachedTo,
        "embedded_in" | "embedded" | "built_in" | "inset_in" => RelationKind::EmbeddedIn,
        "none" | "" | "null" => RelationKind::None,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn material_prompts_round_trip() {
        let choices = vec!["wood".to_string(), "metal".to_string()];
        assert_eq!(
            parse_prompt(&material("arm \"chair\"", &choices)),
            Some(PromptKind::Material {
                label: "arm \"chair\"".into(),
                choices
            })
        );
    }

    #[test]
    fn name_prompts_round_trip_and_do_not_show_a_label() {
        assert_eq!(parse_prompt(&name()), Some(PromptKind::Name));
        assert!(!name().contains(LABEL_TAG) && !name().contains(REGISTRY_TAG));
        assert!(name().contains("{\"name\": \"...\"}"));
    }

    #[test]
    fn prompts_round_trip_through_parse_prompt() {
        let reg = vec!["sofa".to_string(), "a \"quoted\" lamp".to_string()];
        assert_eq!(
            parse_prompt(&discovery(&reg)),
            Some(PromptKind::Discover { registry: reg })
        );
        assert_eq!(
            parse_prompt(&discovery(&[])),
            Some(PromptKind::Discover { registry: vec![] })
        );
        assert_eq!(
            parse_prompt(&discovery_video(7)),
            Some(PromptKind::DiscoverVideo { frames: 7 })
        );
        let others = vec!["table".to_string()];
        assert_eq!(
            parse_prompt(&relation("mug", &others)),
            Some(PromptKind::Relation {
                label: "mug".into(),
                others
            })
        );
        assert_eq!(parse_prompt("hello"), None);
    }

    #[test]
    fn discovery_prompt_states_the_contract() {
        let p = discovery(&["sofa".into()]);
        assert!(p.contains("NOT in this registry") && p.contains("sofa/couch"));
        assert!(p.contains("{\"objects\": [\"...\"]}"));
    }

    #[test]
    fn relation_words_normalise() {
        assert_eq!(
            normalise_relation("Supported By"),
            Some(RelationKind::SupportedBy)
        );
        assert_eq!(
            normalise_relation("attached-to"),
            Some(RelationKind::AttachedTo)
        );
        assert_eq!(normalise_relation("floating"), None);
        assert_eq!(normalise_label("  Floor   Lamp. "), "floor lamp");
    }
}
