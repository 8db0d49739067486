//! Walkable floor space: a grid of cells where a person holding the camera can stand.
//!
//! Used twice: placement rejects furniture that would leave too little connected walking
//! space, and the camera path is planned inside the largest connected component, so the camera
//! can never end up inside (or brushing) furniture.

use crate::obb::Obb;
use crate::room::Room;
use std::collections::VecDeque;

/// Occupancy grid over the room footprint.
#[derive(Clone, Debug)]
pub struct FreeGrid {
    /// Cell side (metres).
    pub cell: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// World x of the grid's lower-left corner.
    pub x0: f64,
    /// World y of the grid's lower-left corner.
    pub y0: f64,
    /// Walkable flag per cell, row-major (`j * nx + i`).
    pub free: Vec<bool>,
}

impl FreeGrid {
    /// Cells whose centre is `wall_margin` from every wall and `clearance` from every obstacle
    /// footprint.
    pub fn new(
        room: &Room,
        obstacles: &[Obb],
        clearance: f64,
        wall_margin: f64,
        cell: f64,
    ) -> Self {
        let nx = (room.width / cell).floor() as usize;
        let ny = (room.depth / cell).floor() as usize;
        let x0 = -(nx as f64) * cell / 2.0;
        let y0 = -(ny as f64) * cell / 2.0;
        let mut free = vec![false; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let (x, y) = (x0 + (i as f64 + 0.5) * cell, y0 + (j as f64 + 0.5) * cell);
                free[j * nx + i] = room.contains_xy(x, y, wall_margin)
                    && obstacles
                        .iter()
                        .all(|o| o.footprint_distance(x, y) >= clearance);
            }
        }
        FreeGrid {
            cell,
            nx,
            ny,
            x0,
            y0,
            free,
        }
    }

    /// World xy of cell `idx`'s centre.
    pub fn center(&self, idx: usize) -> (f64, f64) {
        let (i, j) = (idx % self.nx, idx / self.nx);
        (
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        )
    }

    /// The cell containing world point `(x, y)`; `None` outside the grid.
    pub fn index_of(&self, x: f64, y: f64) -> Option<usize> {
        let i = ((x - self.x0) / self.cell).floor();
        let j = ((y - self.y0) / self.cell).floor();
        if i < 0.0 || j < 0.0 || i as usize >= self.nx || j as usize >= self.ny {
            return None;
        }
        Some(j as usize * self.nx + i as usize)
    }

    /// Whether the point lies in a free cell.
    pub fn is_free(&self, x: f64, y: f64) -> bool {
        self.index_of(x, y).is_some_and(|i| self.free[i])
    }

    fn neighbours(&self, idx: usize) -> impl Iterator<Item = usize> + '_ {
        let (i, j) = ((idx % self.nx) as i64, (idx / self.nx) as i64);
        [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .into_iter()
            .filter_map(move |(di, dj)| {
                let (a, b) = (i + di, j + dj);
                (a >= 0 && b >= 0 && (a as usize) < self.nx && (b as usize) < self.ny)
                    .then(|| b as usize * self.nx + a as usize)
            })
            .filter(|&n| self.free[n])
    }

    /// Cells of the largest 4-connected free component (ties: the one found first).
    pub fn largest_component(&self) -> Vec<usize> {
        let mut seen = vec![false; self.free.len()];
        let mut best: Vec<usize> = Vec::new();
        for start in 0..self.free.len() {
            if !self.free[start] || seen[start] {
                continue;
            }
            let mut comp = vec![start];
            seen[start] = true;
            let mut k = 0;
            while k < comp.len() {
                let c = comp[k];
                k += 1;
                for n in self.neighbours(c) {
                    if !seen[n] {
                        seen[n] = true;
                        comp.push(n);
                    }
                }
            }
            if comp.len() > best.len() {
                best = comp;
            }
        }
        best
    }

    /// Area (m^2) of the largest free component.
    pub fn largest_area(&self) -> f64 {
        self.largest_component().len() as f64 * self.cell * self.cell
    }

    /// Shortest 4-connected path of free cells from `a` to `b` (inclusive); `None` if
    /// unreachable.
    pub fn path(&self, a: usize, b: usize) -> Option<Vec<usize>> {
        let mut prev = vec![usize::MAX; self.free.len()];
        let mut q = VecDeque::from([a]);
        prev[a] = a;
        while let Some(c) = q.pop_front() {
            if c == b {
                let mut out = vec![b];
                let mut cur = b;
                while cur != a {
                    cur = prev[cur];
                    out.push(cur);
                }
                out.reverse();
                return Some(out);
            }
            for n in self.neighbours(c) {
                if prev[n] == usize::MAX {
                    prev[n] = c;
                    q.push_back(n);
                }
            }
        }
        None
    }
}
