//! Names outside the ground truth's vocabulary: what a real VLM says that no label list has.
//!
//! A C3DR-Synth object has a label and a few listed synonyms. A real VLM also names it in its
//! own words: a near-synonym (`dresser` for a cabinet, `lamp` for either lamp), or the label
//! with a qualifier (`wooden chair`). And it names things that are not there but would be
//! plausible in a room (distractors). Open-vocabulary segmenters (SAM 3) understand those words
//! too, so the simulated segmenter resolves a prompt through [`objects_named`], the same world
//! knowledge: a `dresser` prompt finds the cabinets, `lamp` finds both kinds of lamp.
//!
//! Nothing here is used by the `easy` preset's VLM (its out-of-vocabulary and distractor
//! rates are 0), and none of these names is a label or listed synonym of a C3DR-Synth
//! category, so the `easy` simulation resolves prompts exactly as before.

use ras_synth::loader::LoadedScene;

/// Near-synonyms per ground-truth label: words a VLM uses for the concept that the scene's
/// synonym list does not have. Some are broader than the category (`lamp`), as real answers are.
const NEAR_SYNONYMS: &[(&str, &[&str])] = &[
    ("door", &["entrance door", "interior door"]),
    ("window", &["glass window", "casement window"]),
    ("table", &["kitchen table", "wooden table"]),
    ("chair", &["dining chair", "wooden chair"]),
    ("cabinet", &["dresser", "storage cabinet"]),
    ("shelf", &["shelving unit", "bookshelves"]),
    ("plant", &["indoor plant", "ficus"]),
    ("floor lamp", &["lamp", "standing light"]),
    ("table lamp", &["lamp", "bedside lamp"]),
    ("coffee table", &["center table", "cocktail table"]),
    ("painting", &["framed picture", "wall art"]),
    ("board", &["notice board", "bulletin board"]),
    ("cup", &["coffee mug", "teacup"]),
    ("book", &["notebook", "hardcover"]),
    ("bottle", &["plastic bottle", "glass bottle"]),
    ("box", &["carton", "container"]),
    ("sofa", &["loveseat", "lounge sofa"]),
    ("bed", &["queen bed", "bed frame"]),
    ("desk", &["office desk", "computer desk"]),
    ("nightstand", &["bedside cabinet", "end table"]),
    ("trash can", &["garbage can", "waste bin"]),
    ("map", &["world map", "city map"]),
];

/// Qualifiers a VLM puts before a label (`small box`).
const QUALIFIERS: &[&str] = &["small", "large", "wooden", "white", "black", "old"];

/// Plausible room objects that C3DR-Synth never places (a VLM's distractors).
pub const DISTRACTORS: &[&str] = &[
    "rug",
    "curtain",
    "radiator",
    "light switch",
    "power outlet",
    "ceiling light",
    "air vent",
    "remote control",
    "cushion",
    "picture frame",
    "speaker",
    "ceiling fan",
];

fn norm(s: &str) -> String {
    ras_backends::vlm_prompts::normalise_label(s)
}

/// The near-synonyms of a label (none for an unknown label).
pub fn near_synonyms(label: &str) -> &'static [&'static str] {
    let l = norm(label);
    NEAR_SYNONYMS
        .iter()
        .find(|(k, _)| norm(k) == l)
        .map(|(_, v)| *v)
        .unwrap_or(&[])
}

/// The out-of-vocabulary names a VLM may use for an object labelled `label`: its
/// near-synonyms, then the label with each qualifier.
pub fn out_of_vocabulary_names(label: &str) -> Vec<String> {
    near_synonyms(label)
        .iter()
        .map(|s| s.to_string())
        .chain(QUALIFIERS.iter().map(|q| format!("{q} {label}")))
        .collect()
}

/// Whether `name` names an object with this label and these listed synonyms, in a speaker's
/// (and an open-vocabulary segmenter's) understanding: the label or a listed synonym exactly,
/// a near-synonym, or either with one qualifier in front.
pub fn names_object(name: &str, label: &str, synonyms: &[String]) -> bool {
    let n = norm(name);
    let bare = QUALIFIERS
        .iter()
        .find_map(|q| n.strip_prefix(&format!("{q} ")).map(str::to_string));
    let base: Vec<String> = std::iter::once(label.to_string())
        .chain(synonyms.iter().cloned())
        .map(|s| norm(&s))
        .collect();
    let near: Vec<String> = near_synonyms(label).iter().map(|s| norm(s)).collect();
    let hit = |x: &str| base.iter().any(|b| b == x) || near.iter().any(|b| b == x);
    hit(&n) || bare.as_deref().is_some_and(hit)
}

/// The ground-truth ids of the objects `name` names (see [`names_object`]).
pub fn objects_named(scene: &LoadedScene, name: &str) -> Vec<u32> {
    scene
        .gt
        .objects
        .iter()
        .filter(|o| names_object(name, &o.label, &o.synonyms))
        .map(|o| o.id)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_vocabulary_names_are_understood_and_not_listed() {
        let syn = vec!["cupboard".to_string(), "sideboard".to_string()];
        for n in out_of_vocabulary_names("cabinet") {
            assert!(names_object(&n, "cabinet", &syn), "{n}");
            assert!(!syn.contains(&n) && n != "cabinet", "{n} is in the list");
        }
        assert!(names_object(" Cabinet ", "cabinet", &syn));
        assert!(names_object("wooden cupboard", "cabinet", &syn));
        assert!(!names_object("chair", "cabinet", &syn));
        assert!(!names_object("wooden chair", "cabinet", &syn));
        // Broader words name more than one category, as they do for a real segmenter.
        assert!(names_object("lamp", "floor lamp", &[]));
        assert!(names_object("lamp", "table lamp", &[]));
        // A label is not a suffix match: "coffee table" does not name a table.
        assert!(!names_object(
            "coffee table",
            "table",
            &["dining table".into()]
        ));
    }

    #[test]
    fn no_extra_name_is_a_category_label_or_synonym_of_c3dr_synth() {
        use ras_synth::Category::*;
        let cats = [
            Table,
            CoffeeTable,
            Desk,
            Chair,
            Sofa,
            Bed,
            Shelf,
            Cabinet,
            Nightstand,
            FloorLamp,
            TableLamp,
            TrashCan,
            Plant,
            Cup,
            Book,
            Box,
            Bottle,
            Painting,
            Map,
            Board,
            Door,
            Window,
        ];
        for c in cats {
            assert!(
                !near_synonyms(c.label()).is_empty(),
                "{} has no near-synonyms",
                c.label()
            );
        }
        for (_, near) in NEAR_SYNONYMS {
            for n in near.iter().chain(DISTRACTORS) {
                for c in cats {
                    assert!(
                        norm(c.label()) != norm(n)
                            && c.synonyms().iter().all(|s| norm(s) != norm(n)),
                        "`{n}` is already a C3DR-Synth name ({})",
                        c.label()
                    );
                }
            }
        }
    }
}
