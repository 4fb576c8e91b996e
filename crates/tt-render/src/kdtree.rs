//! A static k-d tree over points of R^D for k-nearest-neighbour queries (the joint interpolant's sampled pairs).
//!
//! Built once by median splits along the axis of largest spread; the points are kept in tree order in one array,
//! so a node is a range of it and needs no pointers. A query keeps the k best candidates in a sorted array (k is
//! small: tens) and visits the far side of a split only when the split plane is closer than the k-th best.

/// A k-d tree over `D`-dimensional points, each carrying its original index.
#[derive(Debug, Clone)]
pub(crate) struct KdTree<const D: usize> {
    /// The points in tree order.
    points: Vec<[f64; D]>,
    /// The original index of each point in tree order.
    index: Vec<usize>,
    /// The tree-order position of each original index (the inverse of `index`).
    position: Vec<usize>,
    /// Per node of the implicit tree over `points[lo..hi]` (median at `(lo + hi) / 2`): the split axis.
    axis: Vec<u8>,
}

/// Leaves hold at most this many points and are scanned linearly.
const LEAF: usize = 8;

/// The squared Euclidean distance.
pub(crate) fn dist2<const D: usize>(a: &[f64; D], b: &[f64; D]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

impl<const D: usize> KdTree<D> {
    /// Builds the tree over `points` (their positions in the slice are the indices queries return).
    pub(crate) fn new(points: &[[f64; D]]) -> Self {
        let n = points.len();
        let mut order: Vec<usize> = (0..n).collect();
        let mut axis = vec![0u8; n];
        Self::build(points, &mut order, 0, &mut axis);
        let points = order.iter().map(|&i| points[i]).collect();
        let mut position = vec![0; n];
        for (t, &i) in order.iter().enumerate() {
            position[i] = t;
        }
        Self { points, index: order, position, axis }
    }

    /// Splits `order` (a node's range, starting at `offset` of the tree array) at its median along the axis of
    /// largest spread, and recurses into both halves.
    fn build(points: &[[f64; D]], order: &mut [usize], offset: usize, axis: &mut [u8]) {
        if order.len() <= LEAF {
            return;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; D], [f64::NEG_INFINITY; D]);
        for &i in order.iter() {
            for ((l, h), &x) in lo.iter_mut().zip(hi.iter_mut()).zip(&points[i]) {
                *l = l.min(x);
                *h = h.max(x);
            }
        }
        let mut best = (0usize, -1.0f64);
        for (a, (l, h)) in lo.iter().zip(&hi).enumerate() {
            if h - l > best.1 {
                best = (a, h - l);
            }
        }
        let a = best.0;
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&i, &j| points[i][a].total_cmp(&points[j][a]));
        axis[offset + mid] = a as u8;
        let (left, right) = order.split_at_mut(mid);
        Self::build(points, left, offset, axis);
        Self::build(points, &mut right[1..], offset + mid + 1, axis);
    }

    /// The `best.len()` nearest points to `q` among those `keep` accepts, as `(squared distance, index)` sorted
    /// by distance (ties by index), written into `best`; returns how many were found (fewer than `best.len()` only
    /// when fewer points are accepted).
    pub(crate) fn nearest(&self, q: &[f64; D], keep: &impl Fn(usize) -> bool, best: &mut [(f64, usize)]) -> usize {
        let mut found = 0usize;
        if !best.is_empty() {
            self.search(q, keep, false, 0, self.points.len(), best, &mut found);
        }
        found
    }

    /// [`KdTree::nearest`] over all points, for `best.len()` neighbours, searched with `best`'s current entries (a
    /// nearby query's neighbours) as the starting candidates: their distances to `q` bound the search from the
    /// start, so a query close to the previous one visits few nodes. The result is the same as `nearest`'s. Seeds
    /// that are not distinct valid indices fall back to a plain search.
    pub(crate) fn nearest_from(&self, q: &[f64; D], best: &mut [(f64, usize)]) -> usize {
        let (n, k) = (self.points.len(), best.len());
        let valid =
            k <= n && best.iter().enumerate().all(|(t, &(_, i))| i < n && best[..t].iter().all(|&(_, j)| j != i));
        if k == 0 || !valid {
            return self.nearest(q, &|_| true, best);
        }
        for e in best.iter_mut() {
            e.0 = dist2(q, &self.points[self.position[e.1]]);
        }
        best.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut found = k;
        self.search(q, &|_| true, true, 0, n, best, &mut found);
        found
    }

    /// Appends to `out` the original index of every point within distance² `r2` of `q` (inclusive), in tree order.
    pub(crate) fn within(&self, q: &[f64; D], r2: f64, out: &mut Vec<usize>) {
        self.within_range(q, r2, 0, self.points.len(), out);
    }

    fn within_range(&self, q: &[f64; D], r2: f64, lo: usize, hi: usize, out: &mut Vec<usize>) {
        if hi - lo <= LEAF {
            out.extend((lo..hi).filter(|&t| dist2(q, &self.points[t]) <= r2).map(|t| self.index[t]));
            return;
        }
        let mid = (lo + hi) / 2;
        let a = self.axis[mid] as usize;
        let delta = q[a] - self.points[mid][a];
        if delta <= 0.0 || delta * delta <= r2 {
            self.within_range(q, r2, lo, mid, out);
        }
        if dist2(q, &self.points[mid]) <= r2 {
            out.push(self.index[mid]);
        }
        if delta >= 0.0 || delta * delta <= r2 {
            self.within_range(q, r2, mid + 1, hi, out);
        }
    }

    /// Inserts `cand` into the sorted `best` (holding `found` entries) if it is among the `best.len()` best.
    pub(crate) fn offer(best: &mut [(f64, usize)], found: &mut usize, cand: (f64, usize)) {
        let k = best.len();
        if *found == k && !lt(cand, best[k - 1]) {
            return;
        }
        let mut at = (*found).min(k - 1);
        while at > 0 && lt(cand, best[at - 1]) {
            best[at] = best[at - 1];
            at -= 1;
        }
        best[at] = cand;
        *found = (*found + 1).min(k);
    }

    /// Offers every point of the node `lo..hi` that `keep` accepts, visiting the far side of a split only when the
    /// split plane is closer than the current k-th best. `seeded`: `best` starts with candidates of its own, so a
    /// point already among them is not offered again.
    #[allow(clippy::too_many_arguments)]
    fn search(
        &self,
        q: &[f64; D],
        keep: &impl Fn(usize) -> bool,
        seeded: bool,
        lo: usize,
        hi: usize,
        best: &mut [(f64, usize)],
        found: &mut usize,
    ) {
        let consider = |t: usize, best: &mut [(f64, usize)], found: &mut usize| {
            let i = self.index[t];
            if !keep(i) {
                return;
            }
            let cand = (dist2(q, &self.points[t]), i);
            let better = *found < best.len() || lt(cand, best[best.len() - 1]);
            if better && !(seeded && best[..*found].iter().any(|&(_, j)| j == i)) {
                Self::offer(best, found, cand);
            }
        };
        if hi - lo <= LEAF {
            for t in lo..hi {
                consider(t, best, found);
            }
            return;
        }
        let mid = (lo + hi) / 2;
        let a = self.axis[mid] as usize;
        let delta = q[a] - self.points[mid][a];
        let (near, far) = if delta < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
        self.search(q, keep, seeded, near.0, near.1, best, found);
        consider(mid, best, found);
        if *found < best.len() || delta * delta <= best[best.len() - 1].0 {
            self.search(q, keep, seeded, far.0, far.1, best, found);
        }
    }
}

/// Order by distance, then index (so results are deterministic under ties).
fn lt(a: (f64, usize), b: (f64, usize)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(n: usize, seed: u64) -> Vec<[f64; 4]> {
        let mut s = seed | 1;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n).map(|_| [next(), next(), next() * 0.1, next() * 3.0]).collect()
    }

    #[test]
    fn nearest_matches_a_brute_force_scan() {
        let pts = points(500, 7);
        let tree = KdTree::new(&pts);
        for (qi, q) in points(50, 99).iter().enumerate() {
            for k in [1usize, 5, 17] {
                let keep = |i: usize| i % 3 != qi % 3;
                let mut want: Vec<(f64, usize)> =
                    (0..pts.len()).filter(|&i| keep(i)).map(|i| (dist2(q, &pts[i]), i)).collect();
                want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                want.truncate(k);
                let mut got = vec![(0.0, 0); k];
                assert_eq!(tree.nearest(q, &keep, &mut got), k);
                assert_eq!(got, want, "query {qi}, k = {k}");
            }
        }
    }

    #[test]
    fn a_seeded_search_matches_the_plain_one() {
        let pts = points(500, 11);
        let tree = KdTree::new(&pts);
        let queries = points(60, 5);
        for k in [1usize, 7, 17] {
            let mut seeded = vec![(0.0, 0); k];
            tree.nearest(&queries[0], &|_| true, &mut seeded);
            for (qi, q) in queries.iter().enumerate() {
                let mut want = vec![(0.0, 0); k];
                tree.nearest(q, &|_| true, &mut want);
                // Seeded by the previous query's neighbours (far from this one: the queries are independent).
                assert_eq!(tree.nearest_from(q, &mut seeded), k);
                assert_eq!(seeded, want, "query {qi}, k = {k}");
            }
            // An invalid seed (repeated or out-of-range indices) falls back to the plain search.
            let mut bad = vec![(0.0, 3); k];
            bad[0].1 = 9999;
            assert_eq!(tree.nearest_from(&queries[1], &mut bad), k);
            let mut want = vec![(0.0, 0); k];
            tree.nearest(&queries[1], &|_| true, &mut want);
            assert_eq!(bad, want);
        }
    }

    #[test]
    fn within_matches_a_brute_force_scan() {
        let pts = points(500, 13);
        let tree = KdTree::new(&pts);
        for q in points(30, 17) {
            for r2 in [0.0, 0.01, 0.2, 5.0] {
                let mut got = Vec::new();
                tree.within(&q, r2, &mut got);
                got.sort_unstable();
                let want: Vec<usize> = (0..pts.len()).filter(|&i| dist2(&q, &pts[i]) <= r2).collect();
                assert_eq!(got, want, "r² = {r2}");
            }
        }
        // A point's own position is within radius 0 of it.
        let mut got = Vec::new();
        tree.within(&pts[42], 0.0, &mut got);
        assert_eq!(got, vec![42]);
    }

    #[test]
    fn fewer_points_than_asked() {
        let pts = points(5, 3);
        let tree = KdTree::new(&pts);
        let mut got = vec![(0.0, 0); 8];
        assert_eq!(tree.nearest(&[0.5; 4], &|i| i != 2, &mut got), 4);
        assert!(got[..4].iter().all(|&(_, i)| i != 2));
    }
}
