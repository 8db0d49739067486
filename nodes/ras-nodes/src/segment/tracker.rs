//! Linking per-frame detections into tracks by mask IoU.
//!
//! Public SAM3 exports cover the image path only, so tracking is ours: a detection joins the
//! same-category track whose last mask overlaps it most (IoU above a threshold), provided the
//! track was seen within `max_gap` frames; otherwise it starts a new track. Objects that leave
//! the view and come back therefore fragment into several tracks, as they do with SAM3's video
//! predictor — which is exactly what spatial deduplication (Stage 2) repairs.

use crate::data::{MaskCrop, Observation, Track};

/// Greedy IoU tracker (module docs): feed frames in order with [`Tracker::push`], then [`Tracker::finish`].
pub struct Tracker {
    /// Smallest mask IoU with a track's last mask that continues the track.
    pub iou_threshold: f64,
    /// Most frames a track may go unseen and still continue.
    pub max_gap: usize,
    tracks: Vec<Track>,
}

/// IoU of two cropped masks of the same frame size.
pub fn crop_iou(a: &MaskCrop, b: &MaskCrop) -> f64 {
    let x0 = a.x0.max(b.x0);
    let y0 = a.y0.max(b.y0);
    let x1 = (a.x0 + a.width).min(b.x0 + b.width);
    let y1 = (a.y0 + a.height).min(b.y0 + b.height);
    let mut inter = 0usize;
    if x0 < x1 && y0 < y1 {
        for y in y0..y1 {
            for x in x0..x1 {
                let av = a.data[((y - a.y0) * a.width + (x - a.x0)) as usize] != 0;
                let bv = b.data[((y - b.y0) * b.width + (x - b.x0)) as usize] != 0;
                inter += (av && bv) as usize;
            }
        }
    }
    let union = a.area() + b.area() - inter;
    if union == 0 {
        0.0
    } else {
        inter as f64 / union as f64
    }
}

impl Tracker {
    /// A tracker with no tracks yet.
    pub fn new(iou_threshold: f64, max_gap: usize) -> Self {
        Tracker {
            iou_threshold,
            max_gap,
            tracks: Vec::new(),
        }
    }

    /// Adds one frame's detections `(label, mask, score)`; frames must come in order.
    pub fn push(&mut self, frame: usize, detections: Vec<(String, MaskCrop, f32)>) {
        let mut taken = vec![false; self.tracks.len()];
        for (label, mask, score) in detections {
            let mut best: Option<(usize, f64)> = None;
            for (i, t) in self.tracks.iter().enumerate() {
                let last = t.observations.last().expect("tracks are never empty");
                if taken[i]
                    || t.label != label
                    || frame - last.frame > self.max_gap
                    || last.frame == frame
                {
                    continue;
                }
                let iou = crop_iou(&last.mask, &mask);
                if iou >= self.iou_threshold && best.is_none_or(|(_, b)| iou > b) {
                    best = Some((i, iou));
                }
            }
            let obs = Observation { frame, mask, score };
            match best {
                Some((i, _)) => {
                    taken[i] = true;
                    self.tracks[i].observations.push(obs);
                }
                None => {
                    let id = self.tracks.len();
                    self.tracks.push(Track {
                        id,
                        label,
                        observations: vec![obs],
                    });
                    taken.push(true);
                }
            }
        }
    }

    /// Every track, in creation order (ids are their positions).
    pub fn finish(self) -> Vec<Track> {
        self.tracks
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ras_scene::Mask;

    fn square(x: u32, y: u32, s: u32) -> MaskCrop {
        let mut m = Mask::new(64, 64);
        for yy in y..y + s {
            for xx in x..x + s {
                m.data[(yy * 64 + xx) as usize] = 1;
            }
        }
        MaskCrop::from_mask(&m).unwrap()
    }

    #[test]
    fn links_overlapping_masks_and_splits_after_a_gap() {
        let mut t = Tracker::new(0.3, 2);
        t.push(
            0,
            vec![
                ("cup".into(), square(10, 10, 10), 1.0),
                ("cup".into(), square(40, 40, 10), 1.0),
            ],
        );
        t.push(
            1,
            vec![
                ("cup".into(), square(12, 10, 10), 1.0),
                ("cup".into(), square(41, 40, 10), 1.0),
            ],
        );
        // Gone for frames 2..5, back at 6: a new track (fragmentation at re-entry).
        t.push(6, vec![("cup".into(), square(12, 10, 10), 1.0)]);
        let tracks = t.finish();
        assert_eq!(tracks.len(), 3);
        assert_eq!(tracks[0].observations.len(), 2);
        assert_eq!(tracks[1].observations.len(), 2);
        assert_eq!(tracks[2].observations[0].frame, 6);
        assert!((crop_iou(&square(0, 0, 10), &square(5, 0, 10)) - 50.0 / 150.0).abs() < 1e-12);
    }
}
