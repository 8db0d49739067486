//! Frame selection (`frames.*`): which frames of the video the later stages look at.
pub mod close_views;
pub mod space_aware_sample;

use ras_engine::{NodeContext, NodeError};

use crate::data::Geometry;

/// A cell of the voxel grid the frame selectors count surfaces on.
pub type Voxel = (i64, i64, i64);

/// A point lifted from a frame's depth map: world position, its depth in that frame and the
/// model's confidence in it.
type Lifted = ([f64; 3], f32, f32);

/// What both frame selectors see of the scene: each frame's points on a pixel grid, and one
/// voxel grid over the *trusted* points (confidence at least the global median and above 0.1),
/// anchored at their bounds' minimum with a side of the bounds' smallest extent / `divisions`.
/// One piece of code, so that `frames.close_views` looks closer at exactly the surfaces
/// `frames.space_aware_sample` covered.
pub(crate) struct SurfaceGrid {
    per_frame: Vec<Vec<Lifted>>,
    median: f32,
    lo: [f64; 3],
    voxel: f64,
}

impl SurfaceGrid {
    /// Lifts every `stride`-th pixel of each of `slots` (geometry slots, in order).
    pub(crate) fn lift(
        ctx: &NodeContext<'_>,
        g: &Geometry,
        slots: &[usize],
        stride: usize,
        divisions: f64,
    ) -> Result<Self, NodeError> {
        let mut per_frame: Vec<Vec<Lifted>> = Vec::new();
        let mut confs = Vec::new();
        for &s in slots {
            ctx.check_cancelled()?;
            let (w, h) = (g.depth[s].width, g.depth[s].height);
            let mut pts = Vec::new();
            for y in (0..h).step_by(stride) {
                for x in (0..w).step_by(stride) {
                    if let Some(p) = g.lift(s, x, y) {
                        let c = g.confidence[s].get(x, y);
                        pts.push(([p.x, p.y, p.z], g.depth[s].get(x, y), c));
                        confs.push(c);
                    }
                }
            }
            per_frame.push(pts);
        }
        if confs.is_empty() {
            return Err(NodeError::input("geometry", "no valid depth in any frame"));
        }
        confs.sort_by(f32::total_cmp);
        let median = confs[confs.len() / 2];
        let mut grid = SurfaceGrid {
            per_frame,
            median,
            lo: [f64::MAX; 3],
            voxel: 0.0,
        };
        let mut hi = [f64::MIN; 3];
        for (p, _, c) in grid.per_frame.iter().flatten() {
            if grid.trusted(*c) {
                for k in 0..3 {
                    grid.lo[k] = grid.lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
        let extent = (0..3).map(|k| hi[k] - grid.lo[k]).fold(f64::MAX, f64::min);
        grid.voxel = (extent / divisions).max(1e-9);
        Ok(grid)
    }

    fn trusted(&self, c: f32) -> bool {
        c >= self.median && c > 0.1
    }

    /// The frames lifted, in the order of the slots given to [`SurfaceGrid::lift`].
    pub(crate) fn frames(&self) -> usize {
        self.per_frame.len()
    }

    /// Frame `i`'s trusted points: the voxel each falls in, with its depth in that frame.
    pub(crate) fn voxels(&self, i: usize) -> impl Iterator<Item = (Voxel, f32)> + '_ {
        self.per_frame[i]
            .iter()
            .filter(|(_, _, c)| self.trusted(*c))
            .map(|(p, d, _)| {
                let (lo, voxel) = (self.lo, self.voxel);
                (
                    (
                        ((p[0] - lo[0]) / voxel) as i64,
                        ((p[1] - lo[1]) / voxel) as i64,
                        ((p[2] - lo[2]) / voxel) as i64,
                    ),
                    *d,
                )
            })
    }
}
