//! The documented table of physical materials and the category → material rules.
//!
//! Mass is `volume × density`, where `volume` is the watertight estimate of the object's mesh
//! ([`crate::volume`]) and `density` is the material's bulk density times the category's
//! *solid fraction*. The solid fraction exists because a reconstructed mesh is an outer
//! surface: a cabinet's mesh encloses its hollow carcass, a sofa's mesh encloses foam and air,
//! a cup's mesh may be closed over its opening. Without it a cabinet would weigh as much as a
//! block of oak.
//!
//! Material values are typical handbook figures (engineering tables of densities and of
//! static/kinetic friction against a like surface; restitution from drop tests of the material
//! on a hard floor), rounded, because a category says little more than that:
//!
//! | material | density kg/m³ | static μ | dynamic μ | restitution | typical objects |
//! | --- | --- | --- | --- | --- | --- |
//! | wood | 600 | 0.50 | 0.40 | 0.30 | tables, chairs, shelves, doors, frames |
//! | metal | 7850 | 0.60 | 0.45 | 0.40 | lamps (steel) |
//! | plastic | 950 | 0.40 | 0.30 | 0.40 | bins, bottles, screens |
//! | upholstery | 200 | 0.80 | 0.70 | 0.10 | sofas, beds, cushions (foam + fabric) |
//! | glass | 2500 | 0.60 | 0.50 | 0.50 | windows, vases |
//! | paper | 800 | 0.50 | 0.40 | 0.10 | books |
//! | cardboard | 700 | 0.50 | 0.40 | 0.15 | boxes |
//! | ceramic | 2400 | 0.60 | 0.50 | 0.30 | cups, mugs, plant pots |
//! | stone | 2600 | 0.70 | 0.60 | 0.20 | countertops, statues |
//!
//! Categories are matched on whole words of the (free-text, model-produced) label, in the
//! order of [`RULES`]: the first rule with a keyword in the label wins, so `table lamp` is a
//! lamp and `coffee table` a table. A label no rule knows gets [`DEFAULT_RULE`] (wood at half
//! solid), and the report says so (`material_source: "default"`).

use serde::{Deserialize, Serialize};

/// A physical material.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    /// Density 600 kg/m³; furniture, doors, frames.
    Wood,
    /// Density 7850 kg/m³ (steel); lamps.
    Metal,
    /// Density 950 kg/m³; bins, bottles, screens.
    Plastic,
    /// Density 200 kg/m³ (foam + fabric); sofas, beds.
    Upholstery,
    /// Density 2500 kg/m³; windows, vases.
    Glass,
    /// Density 800 kg/m³; books.
    Paper,
    /// Density 700 kg/m³; boxes.
    Cardboard,
    /// Density 2400 kg/m³; cups, plant pots.
    Ceramic,
    /// Density 2600 kg/m³; countertops, statues.
    Stone,
}

/// Bulk properties of a material (see the module table).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MaterialProps {
    /// kg/m³ of the solid material.
    pub density: f64,
    /// Static friction coefficient against a like surface.
    pub static_friction: f64,
    /// Kinetic friction coefficient.
    pub dynamic_friction: f64,
    /// Coefficient of restitution (0 dead, 1 elastic).
    pub restitution: f64,
}

impl Material {
    /// Every material, in the module table's order.
    pub const ALL: [Material; 9] = [
        Material::Wood,
        Material::Metal,
        Material::Plastic,
        Material::Upholstery,
        Material::Glass,
        Material::Paper,
        Material::Cardboard,
        Material::Ceramic,
        Material::Stone,
    ];

    /// Lower-case name, as files and the VLM answer write it.
    pub fn name(self) -> &'static str {
        match self {
            Material::Wood => "wood",
            Material::Metal => "metal",
            Material::Plastic => "plastic",
            Material::Upholstery => "upholstery",
            Material::Glass => "glass",
            Material::Paper => "paper",
            Material::Cardboard => "cardboard",
            Material::Ceramic => "ceramic",
            Material::Stone => "stone",
        }
    }

    /// The material named `s` (case and surrounding spaces ignored).
    pub fn parse(s: &str) -> Option<Material> {
        Material::ALL
            .into_iter()
            .find(|m| m.name() == s.trim().to_ascii_lowercase())
    }

    /// The material's row of the module table.
    pub fn props(self) -> MaterialProps {
        let p = |density, static_friction, dynamic_friction, restitution| MaterialProps {
            density,
            static_friction,
            dynamic_friction,
            restitution,
        };
        match self {
            Material::Wood => p(600.0, 0.50, 0.40, 0.30),
            Material::Metal => p(7850.0, 0.60, 0.45, 0.40),
            Material::Plastic => p(950.0, 0.40, 0.30, 0.40),
            Material::Upholstery => p(200.0, 0.80, 0.70, 0.10),
            Material::Glass => p(2500.0, 0.60, 0.50, 0.50),
            Material::Paper => p(800.0, 0.50, 0.40, 0.10),
            Material::Cardboard => p(700.0, 0.50, 0.40, 0.15),
            Material::Ceramic => p(2400.0, 0.60, 0.50, 0.30),
            Material::Stone => p(2600.0, 0.70, 0.60, 0.20),
        }
    }
}

/// One category rule: any of `keywords` (whole words of the label) selects `material`, with
/// the share of the mesh's enclosed volume that is actually material.
#[derive(Clone, Copy, Debug)]
pub struct Rule {
    /// Whole words of a label that select this rule.
    pub keywords: &'static [&'static str],
    /// The material chosen.
    pub material: Material,
    /// Share of the mesh's enclosed volume that is material (0..1).
    pub solid_fraction: f64,
}

const fn rule(keywords: &'static [&'static str], material: Material, solid_fraction: f64) -> Rule {
    Rule {
        keywords,
        material,
        solid_fraction,
    }
}

/// Category rules, most specific first (see the module docs for the matching order).
pub const RULES: &[Rule] = &[
    rule(&["lamp", "light", "lantern"], Material::Metal, 0.02),
    rule(
        &["trash", "bin", "wastebasket", "basket"],
        Material::Plastic,
        0.08,
    ),
    rule(
        &["plant", "houseplant", "pot", "flowerpot"],
        Material::Ceramic,
        0.35,
    ),
    rule(&["cup", "mug", "bowl"], Material::Ceramic, 0.25),
    rule(&["vase"], Material::Glass, 0.2),
    rule(&["bottle", "jar"], Material::Plastic, 0.15),
    rule(
        &["bookshelf", "bookcase", "shelf", "shelves", "rack"],
        Material::Wood,
        0.6,
    ),
    rule(
        &["book", "books", "notebook", "magazine"],
        Material::Paper,
        1.0,
    ),
    rule(&["box", "carton", "package"], Material::Cardboard, 0.1),
    rule(
        &[
            "painting",
            "picture",
            "artwork",
            "poster",
            "map",
            "board",
            "whiteboard",
            "frame",
            "mirror",
        ],
        Material::Wood,
        0.5,
    ),
    rule(&["window", "windowpane", "glass"], Material::Glass, 0.3),
    rule(&["door", "doorway"], Material::Wood, 0.5),
    rule(
        &[
            "sofa", "couch", "settee", "armchair", "bed", "mattress", "cushion", "pillow",
            "ottoman",
        ],
        Material::Upholstery,
        0.4,
    ),
    rule(&["chair", "stool", "bench"], Material::Wood, 1.0),
    rule(
        &[
            "cabinet",
            "cupboard",
            "sideboard",
            "dresser",
            "wardrobe",
            "drawer",
            "drawers",
        ],
        Material::Wood,
        0.25,
    ),
    rule(&["nightstand"], Material::Wood, 0.35),
    rule(&["table", "desk"], Material::Wood, 1.0),
    rule(
        &[
            "monitor",
            "tv",
            "television",
            "screen",
            "laptop",
            "computer",
            "speaker",
        ],
        Material::Plastic,
        0.3,
    ),
    rule(&["statue", "sculpture", "countertop"], Material::Stone, 1.0),
];

/// What a label no rule knows gets.
pub const DEFAULT_RULE: Rule = rule(&[], Material::Wood, 0.5);

/// The physical description chosen for one object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PhysicalSpec {
    /// The material.
    pub material: Material,
    /// Share of the enclosed volume that is material.
    pub solid_fraction: f64,
    /// Effective density of the enclosed volume: material density × solid fraction.
    pub density: f64,
    /// Static friction coefficient.
    pub static_friction: f64,
    /// Kinetic friction coefficient.
    pub dynamic_friction: f64,
    /// Coefficient of restitution.
    pub restitution: f64,
    /// `category` (a rule matched), `default` (none did) or `override` (given by the caller).
    pub source: &'static str,
}

fn words(label: &str) -> Vec<String> {
    label
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

/// The rule for a label, and whether one matched.
pub fn rule_for(label: &str) -> (Rule, bool) {
    let w = words(label);
    RULES
        .iter()
        .find(|r| r.keywords.iter().any(|k| w.iter().any(|x| x == k)))
        .map(|r| (*r, true))
        .unwrap_or((DEFAULT_RULE, false))
}

/// The physical description of an object with this label; `material` overrides the category's
/// material (its solid fraction stays the category's).
pub fn spec_for(label: &str, material: Option<Material>) -> PhysicalSpec {
    let (r, matched) = rule_for(label);
    let m = material.unwrap_or(r.material);
    let p = m.props();
    PhysicalSpec {
        material: m,
        solid_fraction: r.solid_fraction,
        density: p.density * r.solid_fraction,
        static_friction: p.static_friction,
        dynamic_friction: p.dynamic_friction,
        restitution: p.restitution,
        source: if material.is_some() {
            "override"
        } else if matched {
            "category"
        } else {
            "default"
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specific_rules_win_over_general_ones() {
        assert_eq!(spec_for("table lamp", None).material, Material::Metal);
        assert_eq!(spec_for("Coffee Table", None).material, Material::Wood);
        assert_eq!(spec_for("coffee table", None).solid_fraction, 1.0);
        assert_eq!(spec_for("bookshelf", None).solid_fraction, 0.6);
        assert_eq!(spec_for("books", None).material, Material::Paper);
        assert_eq!(spec_for("couch", None).material, Material::Upholstery);
        assert_eq!(spec_for("trash can", None).material, Material::Plastic);
    }

    #[test]
    fn unknown_labels_get_the_default_and_say_so() {
        let s = spec_for("zorblax", None);
        assert_eq!(s.source, "default");
        assert_eq!(s.material, DEFAULT_RULE.material);
        let o = spec_for("chair", Some(Material::Metal));
        assert_eq!(o.source, "override");
        assert_eq!(o.density, 7850.0);
    }

    #[test]
    fn every_material_has_sane_values_and_round_trips_its_name() {
        for m in Material::ALL {
            let p = m.props();
            assert!(p.density > 0.0 && p.static_friction >= p.dynamic_friction);
            assert!((0.0..=1.0).contains(&p.restitution));
            assert_eq!(Material::parse(m.name()), Some(m));
        }
    }
}
