//! Disjoint-set forest (union by size, path halving).
//!
//! Deduplication merges fragment pairs independently; "A overlaps B" and "B overlaps C" must put
//! A and C in one object even if A and C do not overlap. Union-find gives that transitive closure
//! in near-linear time.

/// A union-find structure over `0..n`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl UnionFind {
    /// `n` singleton sets, `{0} .. {n - 1}`.
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    /// Number of elements (not of sets).
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// Representative of `x`'s set; `None` when `x` is out of range.
    pub fn find(&mut self, mut x: usize) -> Option<usize> {
        if x >= self.parent.len() {
            return None;
        }
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        Some(x)
    }

    /// Merges the sets of `a` and `b`; returns whether they were separate (false also when out of
    /// range).
    pub fn union(&mut self, a: usize, b: usize) -> bool {
        let (Some(ra), Some(rb)) = (self.find(a), self.find(b)) else {
            return false;
        };
        if ra == rb {
            return false;
        }
        let (big, small) = if self.size[ra] >= self.size[rb] {
            (ra, rb)
        } else {
            (rb, ra)
        };
        self.parent[small] = big;
        self.size[big] += self.size[small];
        true
    }

    /// Whether `a` and `b` are in one set (false when either is out of range).
    pub fn connected(&mut self, a: usize, b: usize) -> bool {
        matches!((self.find(a), self.find(b)), (Some(x), Some(y)) if x == y)
    }

    /// Dense component labels `0..k`, numbered in order of each component's smallest element,
    /// so the labelling is stable regardless of union order.
    pub fn labels(&mut self) -> Vec<usize> {
        let n = self.parent.len();
        let mut label_of_root = vec![usize::MAX; n];
        let mut next = 0;
        let mut out = Vec::with_capacity(n);
        for x in 0..n {
            let r = self.find(x).unwrap_or(x);
            if label_of_root[r] == usize::MAX {
                label_of_root[r] = next;
                next += 1;
            }
            out.push(label_of_root[r]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transitive_merges_and_stable_labels() {
        let mut uf = UnionFind::new(6);
        assert!(uf.union(4, 2));
        assert!(uf.union(2, 5));
        assert!(!uf.union(5, 4));
        assert!(uf.connected(4, 5));
        assert!(!uf.connected(0, 4));
        assert_eq!(uf.labels(), vec![0, 1, 2, 3, 2, 2]);
        assert_eq!(uf.find(9), None);
        assert!(!uf.union(0, 9));
    }
}
