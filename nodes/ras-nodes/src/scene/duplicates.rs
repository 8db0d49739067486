//! One object reconstructed twice, found after alignment, in the room frame.
//!
//! Stage 2's deduplication decides on 2D tracks and their lifted points, before any asset
//! exists. Two tracks it keeps apart with good reason (each seen beside the other in the same
//! frame, as separate masks: a chair's back and its seat split by the segmenter) can still be
//! one object, and then Stage 4 fits two assets onto it. Measured on held-out hard synthetic
//! scenes (main `dd1f127`): four same-category pairs whose aligned boxes overlapped by 36-100%
//! of the smaller box (two chairs, a chair onto the other reconstruction of itself after the
//! lifted-points move, a book in a stack of books), each a duplicate of one ground-truth
//! object; the refiner then pushed the copies apart (4-7 cm deep interpenetration left, the
//! simulators throwing them 15-30 cm). The largest overlap of two *different* objects of one
//! category on the same scenes was 4% (neighbouring chairs, books side by side).
//!
//! So two objects of the same concept ([`crate::dedup::labels::concept`]: synonyms and
//! modifiers folded) whose room-frame boxes share at least [`MIN_OVERLAP`] of the smaller
//! box's volume are one object: the copy with the better alignment (its best mask IoU) is
//! kept, the other dropped, and the scene graph follows (the dropped object's own edges go,
//! edges onto it are moved onto the kept one). Stacked or side-by-side objects of one kind
//! touch, they do not share volume, so they stay.

use std::collections::HashMap;

use crate::data::{Object, Relation};
use crate::dedup::labels::concept;
use crate::refine::apply_rules::posed_bounds;

/// Least share of the smaller box's volume two same-concept boxes must share to be one object.
pub const MIN_OVERLAP: f64 = 0.3;

/// One duplicate dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct Merged {
    /// The id of the copy kept.
    pub kept: usize,
    /// The id of the copy dropped.
    pub dropped: usize,
    /// Their boxes' shared volume over the smaller box's.
    pub overlap: f64,
}

/// Drops from `objects` (room frame) every copy of an object reconstructed twice (module docs)
/// and carries `relations` over to the copies kept.
pub fn merge_duplicates(objects: &mut Vec<Object>, relations: &mut Vec<Relation>) -> Vec<Merged> {
    let n = objects.len();
    let boxes: Vec<([f64; 3], [f64; 3])> = objects
        .iter()
        .map(|o| posed_bounds(&o.mesh, &o.pose))
        .collect();
    let concepts: Vec<String> = objects.iter().map(|o| concept(&o.label)).collect();
    let confidence: Vec<f64> = objects
        .iter()
        .map(|o| o.iou_history.iter().copied().fold(0.0, f64::max))
        .collect();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            if concepts[a] != concepts[b] {
                continue;
            }
            let ov = overlap(&boxes[a], &boxes[b]);
            if ov >= MIN_OVERLAP {
                pairs.push((ov, a, b));
            }
        }
    }
    // Largest overlaps first, so a triple resolves onto its best-aligned copy.
    pairs.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut gone = vec![false; n];
    let mut merged = Vec::new();
    for (ov, a, b) in pairs {
        if gone[a] || gone[b] {
            continue;
        }
        let (keep, drop) = if confidence[a] >= confidence[b] {
            (a, b)
        } else {
            (b, a)
        };
        gone[drop] = true;
        tracing::info!(
            kept = objects[keep].id,
            dropped = objects[drop].id,
            label = %objects[drop].label,
            "boxes share {:.0}% of the smaller one: one object reconstructed twice, the copy with the lower alignment IoU ({:.2} vs {:.2}) dropped",
            100.0 * ov,
            confidence[drop],
            confidence[keep]
        );
        merged.push(Merged {
            kept: objects[keep].id,
            dropped: objects[drop].id,
            overlap: ov,
        });
    }
    if merged.is_empty() {
        return merged;
    }
    let onto: HashMap<usize, usize> = merged.iter().map(|m| (m.dropped, m.kept)).collect();
    let last = |mut id: usize| {
        while let Some(&k) = onto.get(&id) {
            id = k;
        }
        id
    };
    relations.retain(|r| !onto.contains_key(&r.object));
    for r in relations.iter_mut() {
        if let Some(t) = r.target_object {
            r.target_object = Some(last(t));
        }
    }
    let mut k = 0;
    objects.retain(|_| {
        k += 1;
        !gone[k - 1]
    });
    merged
}

/// Shared volume of two boxes over the smaller box's volume (extents floored at 1 cm, so a
/// flat object's box still has a volume).
fn overlap(a: &([f64; 3], [f64; 3]), b: &([f64; 3], [f64; 3])) -> f64 {
    let vol =
        |x: &([f64; 3], [f64; 3])| (0..3).map(|k| (x.1[k] - x.0[k]).max(0.01)).product::<f64>();
    let shared: f64 = (0..3)
        .map(|k| (a.1[k].min(b.1[k]) - a.0[k].max(b.0[k])).max(0.0))
        .product();
    shared / vol(a).min(vol(b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::RelationKind;
    use crate::refine::contact::test_meshes::cuboid;
    use nalgebra::{UnitQuaternion, Vector3};
    use ras_scene::Sim3;

    fn object(id: usize, label: &str, x: f64, iou: f64) -> Object {
        // A 50 cm chair-sized box, canonical z up here (the pose is a plain translation).
        let mesh = cuboid([-0.25, -0.25, 0.0], [0.25, 0.25, 0.9]);
        let pose = Sim3::new(1.0, UnitQuaternion::identity(), Vector3::new(x, 0.0, 0.0));
        Object {
            id,
            label: label.into(),
            mesh,
            pose,
            initial_pose: pose,
            view_frame: 0,
            iou_history: vec![0.2, iou],
            alignment: "visual".into(),
        }
    }

    fn on(object: usize, target: usize) -> Relation {
        Relation {
            object,
            relation: RelationKind::SupportedBy,
            target_object: Some(target),
            target: "chair".into(),
            reason: String::new(),
        }
    }

    #[test]
    fn a_copy_sharing_most_of_its_box_is_dropped_and_edges_follow_the_kept_one() {
        // Chairs 1 and 2 overlap by 80% (12 cm apart): one chair twice, 2 aligned better.
        // Chair 3 stands 52 cm away, touching neither: a chair of its own.
        let mut objects = vec![
            object(1, "chair", 0.0, 0.4),
            object(2, "side chair", 0.1, 0.6),
            object(3, "chair", 0.62, 0.3),
        ];
        let mut relations = vec![on(1, 3), on(4, 1), on(2, 3)];
        let merged = merge_duplicates(&mut objects, &mut relations);
        assert_eq!(merged.len(), 1, "{merged:?}");
        assert_eq!((merged[0].kept, merged[0].dropped), (2, 1));
        assert!((merged[0].overlap - 0.8).abs() < 1e-9, "{merged:?}");
        let ids: Vec<usize> = objects.iter().map(|o| o.id).collect();
        assert_eq!(ids, [2, 3]);
        // Chair 1's own edge is gone; what rested on it rests on chair 2.
        let edges: Vec<(usize, Option<usize>)> = relations
            .iter()
            .map(|r| (r.object, r.target_object))
            .collect();
        assert_eq!(edges, [(4, Some(2)), (2, Some(3))]);
    }

    #[test]
    fn touching_or_different_objects_stay() {
        // Two chairs side by side (boxes touching), a box stacked on a box, and a cup inside
        // a chair's box (another concept).
        let mut objects = vec![
            object(1, "chair", 0.0, 0.5),
            object(2, "chair", 0.5, 0.5),
            object(3, "cup", 0.0, 0.5),
        ];
        let mut stacked = object(4, "box", 3.0, 0.5);
        stacked.pose.translation.z = 0.9;
        objects.push(object(5, "box", 3.0, 0.5));
        objects.push(stacked);
        let before = objects.len();
        let merged = merge_duplicates(&mut objects, &mut Vec::new());
        assert!(merged.is_empty(), "{merged:?}");
        assert_eq!(objects.len(), before);
    }
}
