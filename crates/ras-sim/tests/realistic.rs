//! The `realistic` preset is harder than `easy` in the ways it claims: the asset generator's
//! mesh is not the ground truth (but still close to it), and the VLM's answers leave the scene's
//! vocabulary at the stated rate.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use ras_sim::asset::SimAssetConfig;
use ras_sim::shape::degrade;
use ras_sim::vocabulary::{names_object, out_of_vocabulary_names};
use ras_sim::{Presets, WithPreset};
use ras_synth::furniture::{build, Category};

/// Chamfer distance (mean of both directions) between two meshes' surface samples, metres.
fn chamfer(a: &ras_scene::Mesh, b: &ras_scene::Mesh) -> f64 {
    let (pa, na) = ras_geometry::sampling::sample_surface(a, 20_000, 1).unwrap();
    let (pb, nb) = ras_geometry::sampling::sample_surface(b, 20_000, 2).unwrap();
    ras_geometry::metrics::geometry_metrics(&pa, &na, &pb, &nb, 0.05)
        .unwrap()
        .chamfer
}

#[test]
fn a_realistic_asset_is_not_the_ground_truth_mesh_but_close_to_it() {
    let cfg = SimAssetConfig::realistic();
    let cats = [
        Category::Chair,
        Category::Table,
        Category::Shelf,
        Category::FloorLamp,
        Category::Cabinet,
        Category::Plant,
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for cat in cats {
        let gt = build(cat, &mut rng, 0.03);
        let diag = gt.bbox_diagonal();
        let errors = cfg.shape_errors(&gt, 1.0);
        let mut shape_rng = ChaCha8Rng::seed_from_u64(9);
        let (m, axes) = degrade(&gt, &errors, &mut shape_rng);
        // Another mesh: different vertex count and topology.
        assert_ne!(m.positions.len(), gt.positions.len(), "{cat:?}");
        // Undo the canonical-axis error (the layout would) before comparing shapes.
        let mut back = m.clone();
        back.transform(&ras_scene::Sim3::new(
            1.0,
            axes.inverse(),
            nalgebra::Vector3::zeros(),
        ));
        let cd = chamfer(&back, &gt);
        eprintln!(
            "{cat:?}: {} -> {} vertices, Chamfer {:.4} m = {:.2}% of the {diag:.2} m diagonal",
            gt.positions.len(),
            m.positions.len(),
            cd,
            100.0 * cd / diag
        );
        // Stated band: not zero (at least 0.3% of the diagonal, about 3 mm on a 1 m object)
        // and no more than 5% of the diagonal (a recognisable, placeable object).
        assert!(
            cd > 0.003 * diag && cd < 0.05 * diag,
            "{cat:?}: Chamfer {cd:.4} m for a {diag:.2} m object"
        );
        // The easy preset leaves the shape alone.
        let easy = SimAssetConfig::default().shape_errors(&gt, 1.0);
        let (same, r) = degrade(&gt, &easy, &mut shape_rng);
        assert_eq!(same, gt);
        assert_eq!(r, nalgebra::UnitQuaternion::identity());
    }
}

#[test]
fn thin_parts_below_the_thickness_are_lost() {
    // A floor lamp is a base, a thin pole and a shade: the pole (2 cm or less) goes.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let gt = build(Category::FloorLamp, &mut rng, 0.03);
    let mut cfg = SimAssetConfig::realistic();
    cfg.thin_part_thickness = 0.05;
    let errors = ras_sim::shape::ShapeErrors {
        thin_part_thickness: cfg.thin_part_thickness,
        ..Default::default()
    };
    let (m, _) = degrade(&gt, &errors, &mut ChaCha8Rng::seed_from_u64(1));
    assert!(
        m.area() < gt.area(),
        "area {} vs ground truth {}",
        m.area(),
        gt.area()
    );
    assert!(m.area() > 0.2 * gt.area(), "most of the lamp remains");
}

#[test]
fn the_realistic_preset_is_chosen_by_name_and_fields_still_override_it() {
    let v =
        serde_json::json!({ "ground_truth": "/x", "preset": "realistic", "proportion_error": 0.0 });
    let c: WithPreset<SimAssetConfig> = serde_json::from_value(v).unwrap();
    assert_eq!(
        c.0.remesh_resolution,
        SimAssetConfig::realistic().remesh_resolution
    );
    assert_eq!(c.0.proportion_error, 0.0);
    let easy: WithPreset<SimAssetConfig> =
        serde_json::from_value(serde_json::json!({ "ground_truth": "/x" })).unwrap();
    assert_eq!(easy.0.remesh_resolution, 0);
    let bad = serde_json::from_value::<WithPreset<SimAssetConfig>>(
        serde_json::json!({ "preset": "hard" }),
    )
    .unwrap_err();
    assert!(bad.to_string().contains("unknown preset `hard`"), "{bad}");
    let unknown = serde_json::from_value::<WithPreset<SimAssetConfig>>(
        serde_json::json!({ "preset": "realistic", "shape_nois": 1 }),
    )
    .unwrap_err();
    assert!(unknown.to_string().contains("shape_nois"), "{unknown}");
}

/// Over many namings, the share of names outside the scene's vocabulary (neither the label
/// nor a listed synonym) is the stated `out_of_vocabulary_rate`, every such name still names
/// the object (an open-vocabulary segmenter finds it), and they are varied.
#[test]
fn the_realistic_vlm_names_things_outside_the_vocabulary_at_the_stated_rate() {
    let cfg = ras_sim::vlm::SimVlmConfig::realistic();
    let rate = cfg.out_of_vocabulary_rate;
    assert!(rate > 0.0);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for cat in [
        Category::Chair,
        Category::Cabinet,
        Category::Book,
        Category::Window,
    ] {
        let syn: Vec<String> = cat.synonyms().iter().map(|s| s.to_string()).collect();
        let n = 4000;
        let mut distinct = std::collections::BTreeSet::new();
        let mut oov = 0;
        for _ in 0..n {
            let name = ras_sim::vlm::name_object(&cfg, cat.label(), &syn, &mut rng);
            let listed = name == cat.label() || syn.contains(&name);
            if !listed {
                oov += 1;
                distinct.insert(name.clone());
                assert!(names_object(&name, cat.label(), &syn), "`{name}`");
            }
        }
        let got = oov as f64 / n as f64;
        let sd = (rate * (1.0 - rate) / n as f64).sqrt();
        assert!(
            (got - rate).abs() < 3.0 * sd,
            "{cat:?}: out-of-vocabulary share {got:.3}, stated {rate}"
        );
        assert!(distinct.len() >= 4, "{cat:?}: {distinct:?}");
    }
    // The easy preset never leaves the vocabulary.
    let easy = ras_sim::vlm::SimVlmConfig::default();
    let syn = vec!["mug".to_string()];
    for _ in 0..1000 {
        let name = ras_sim::vlm::name_object(&easy, "cup", &syn, &mut rng);
        assert!(name == "cup" || name == "mug", "{name}");
    }
    assert!(out_of_vocabulary_names("chair").len() >= 4);
}

/// `ras config show` prints what a section resolves to: the preset's values, not the defaults.
#[test]
fn a_section_resolves_to_its_presets_values() {
    let reg = ras_sim::registry_with_simulation();
    let section = serde_json::json!({ "backend": "sim", "preset": "realistic" });
    let entry = reg
        .entry_for(ras_backends::registry::Role::Asset, &section)
        .unwrap();
    let r = entry.resolved(&section).unwrap();
    assert_eq!(r["remesh_resolution"], serde_json::json!(64));
    assert_eq!(entry.defaults["remesh_resolution"], serde_json::json!(0));
}
