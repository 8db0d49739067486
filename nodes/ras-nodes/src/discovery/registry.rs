//! The dynamic category registry: labels, with synonyms folded into one entry.

use crate::data::Category;

/// Synonym sets a VLM commonly mixes up; used to merge answers that name one concept twice
/// (the registry prompt asks the VLM not to, but answers are not always obedient).
pub const SYNONYMS: &[&[&str]] = &[
    &["sofa", "couch", "settee"],
    &["cup", "mug"],
    &["painting", "picture", "artwork", "framed picture"],
    &["cabinet", "cupboard"],
    &["plant", "potted plant", "houseplant"],
    &["board", "whiteboard", "bulletin board"],
    &["trash can", "bin", "wastebasket"],
    &["shelf", "bookshelf", "bookcase"],
    &["door", "doorway"],
    &["window", "windowpane"],
    &["desk", "writing desk", "work desk"],
    &["chair", "side chair"],
    &["table lamp", "desk lamp", "lamp"],
    &["book", "books"],
    &["map", "wall map"],
    &["bed", "double bed"],
    &["bottle", "water bottle"],
    &["box", "storage box", "cardboard box"],
];

/// The comparison key of a name: trimmed, lower case, single spaces, a trailing plural `s` dropped.
pub fn normalise(s: &str) -> String {
    s.trim()
        .to_lowercase()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .trim_end_matches('s')
        .to_string()
}

/// Whether two names denote one concept: equal after normalisation, or in one synonym set.
pub fn same_concept(a: &str, b: &str) -> bool {
    let (na, nb) = (normalise(a), normalise(b));
    if na == nb {
        return true;
    }
    SYNONYMS
        .iter()
        .any(|set| set.iter().any(|s| normalise(s) == na) && set.iter().any(|s| normalise(s) == nb))
}

/// The dynamic category registry of progressive discovery (paper §3.1): the categories found so
/// far, with the frame that first named each. Named apart from `ras_engine::Registry` (node
/// types) and `ras_backends::BackendRegistry` (backends by role and name).
#[derive(Default)]
pub struct CategoryRegistry {
    /// The categories found so far, in discovery order.
    pub entries: Vec<Category>,
    /// Whether synonyms merge (progressive discovery) or only identical strings do (the
    /// single-frame merging ablation, which is what makes its redundancy measurable).
    pub merge_synonyms: bool,
}

impl CategoryRegistry {
    /// Adds `label`; returns whether it was new.
    pub fn add(&mut self, label: &str, frame: usize) -> bool {
        let label = label.trim().to_lowercase();
        if label.is_empty() {
            return false;
        }
        for e in &mut self.entries {
            let same = if self.merge_synonyms {
                same_concept(&e.label, &label) || e.synonyms.iter().any(|s| same_concept(s, &label))
            } else {
                e.label == label
            };
            if same {
                if e.label != label && !e.synonyms.contains(&label) {
                    e.synonyms.push(label);
                }
                return false;
            }
        }
        self.entries.push(Category {
            label,
            synonyms: Vec::new(),
            first_frame: frame,
        });
        true
    }

    /// Every name in the registry (labels and synonyms), as shown to the VLM.
    pub fn names(&self) -> Vec<String> {
        self.entries
            .iter()
            .flat_map(|e| std::iter::once(e.label.clone()).chain(e.synonyms.iter().cloned()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synonyms_fold_into_one_entry() {
        let mut r = CategoryRegistry {
            merge_synonyms: true,
            ..Default::default()
        };
        assert!(r.add("Sofa", 0));
        assert!(!r.add("couch", 3));
        assert!(r.add("chair", 3));
        assert!(!r.add("chairs", 4));
        assert_eq!(r.entries.len(), 2);
        assert_eq!(r.entries[0].synonyms, vec!["couch"]);
        let mut plain = CategoryRegistry::default();
        assert!(plain.add("sofa", 0) && plain.add("couch", 0));
    }
}
