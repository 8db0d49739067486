//! Minimum-cost one-to-one assignment (Hungarian algorithm, Kuhn–Munkres with potentials).
//!
//! Instance F1 in the evaluation matches predicted objects to ground-truth objects one-to-one;
//! greedy matching is order dependent and can be arbitrarily worse, so the optimal assignment is
//! solved exactly in O(n² m) for an n×m matrix (n ≤ m; the matrix is transposed otherwise).

use serde::{Deserialize, Serialize};

use crate::error::{GeomError, Result};

/// An optimal assignment: `min(rows, cols)` pairs `(row, col)` sorted by row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    /// `(row, col)` pairs, one per row or column of the smaller side, sorted by row.
    pub pairs: Vec<(usize, usize)>,
    /// Sum of the costs of the pairs.
    pub total_cost: f64,
}

/// Solves min-cost assignment for a row-major `rows × cols` matrix of finite costs. Every row is
/// matched when `rows <= cols`, every column otherwise. To forbid a pairing use a large finite
/// cost and filter the result (keeps the arithmetic finite).
pub fn hungarian(cost: &[f64], rows: usize, cols: usize) -> Result<Assignment> {
    if cost.len() != rows * cols {
        return Err(GeomError::SizeMismatch {
            what: "cost length vs rows*cols",
            left: cost.len(),
            right: rows * cols,
        });
    }
    if cost.iter().any(|c| !c.is_finite()) {
        return Err(GeomError::NonFinite("cost matrix"));
    }
    if rows == 0 || cols == 0 {
        return Ok(Assignment {
            pairs: Vec::new(),
            total_cost: 0.0,
        });
    }
    let transpose = rows > cols;
    let (n, m) = if transpose {
        (cols, rows)
    } else {
        (rows, cols)
    };
    let at = |i: usize, j: usize| {
        if transpose {
            cost[j * cols + i]
        } else {
            cost[i * cols + j]
        }
    };
    // 1-based potentials formulation: u (rows), v (cols), p[j] = row matched to column j.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; m + 1];
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if !used[j] {
                    let cur = at(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut pairs: Vec<(usize, usize)> = (1..=m)
        .filter(|&j| p[j] != 0)
        .map(|j| {
            if transpose {
                (j - 1, p[j] - 1)
            } else {
                (p[j] - 1, j - 1)
            }
        })
        .collect();
    pairs.sort_unstable();
    let total_cost = pairs.iter().map(|&(r, c)| cost[r * cols + c]).sum();
    Ok(Assignment { pairs, total_cost })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Exhaustive minimum over injective maps from the smaller side.
    fn brute(cost: &[f64], rows: usize, cols: usize) -> f64 {
        fn rec(r: usize, rows: usize, cols: usize, used: &mut Vec<bool>, cost: &[f64]) -> f64 {
            if r == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for c in 0..cols {
                if !used[c] {
                    used[c] = true;
                    best = best.min(cost[r * cols + c] + rec(r + 1, rows, cols, used, cost));
                    used[c] = false;
                }
            }
            best
        }
        if rows <= cols {
            rec(0, rows, cols, &mut vec![false; cols], cost)
        } else {
            let t: Vec<f64> = (0..cols)
                .flat_map(|c| (0..rows).map(move |r| (r, c)))
                .map(|(r, c)| cost[r * cols + c])
                .collect();
            rec(0, cols, rows, &mut vec![false; rows], &t)
        }
    }

    #[test]
    fn known_square_example() {
        let cost = [4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0];
        let a = hungarian(&cost, 3, 3).unwrap();
        assert_eq!(a.pairs, vec![(0, 1), (1, 0), (2, 2)]);
        assert_eq!(a.total_cost, 5.0);
    }

    #[test]
    fn matches_brute_force_on_random_rectangular_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (rows, cols) in [(5, 5), (3, 6), (6, 3), (1, 4), (4, 1), (6, 6)] {
            for _ in 0..5 {
                let cost: Vec<f64> = (0..rows * cols)
                    .map(|_| rng.random_range(-5.0..10.0))
                    .collect();
                let a = hungarian(&cost, rows, cols).unwrap();
                assert_eq!(a.pairs.len(), rows.min(cols));
                let mut rs: Vec<_> = a.pairs.iter().map(|p| p.0).collect();
                let mut cs: Vec<_> = a.pairs.iter().map(|p| p.1).collect();
                rs.dedup();
                cs.sort_unstable();
                cs.dedup();
                assert_eq!(rs.len(), rows.min(cols));
                assert_eq!(cs.len(), rows.min(cols));
                assert!((a.total_cost - brute(&cost, rows, cols)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn bad_inputs() {
        assert!(hungarian(&[1.0, 2.0], 2, 2).is_err());
        assert!(hungarian(&[f64::NAN], 1, 1).is_err());
        assert!(hungarian(&[], 0, 3).unwrap().pairs.is_empty());
    }
}
