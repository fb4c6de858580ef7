//! Point labels that never overlap: label boxes, greedy placement around their anchors,
//! and which points of a sweep get labels (the Pareto front, in priority order).

/// A text label's box in pixels: top-left corner (`x`, `y`, y downwards), width, height.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelBox {
    /// Left edge, px from the image's left.
    pub x: i32,
    /// Top edge, px from the image's top.
    pub y: i32,
    /// Width, px.
    pub w: i32,
    /// Height, px.
    pub h: i32,
}

impl LabelBox {
    /// Whether the two boxes share interior area (touching edges do not count).
    pub fn intersects(&self, o: &LabelBox) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
    /// Whether `self` lies wholly inside `o`.
    pub fn inside(&self, o: &LabelBox) -> bool {
        self.x >= o.x && self.y >= o.y && self.x + self.w <= o.x + o.w && self.y + self.h <= o.y + o.h
    }
}

/// Greedy label placement (the usual first-fit scheme of point labelling): labels are
/// taken in priority order (`anchors[0]` first) and each gets the first of eight candidate
/// positions around its anchor — above right, above left, below right, below left, right,
/// left, above, below, each `gap` px clear of the anchor — whose box lies inside `area` and
/// intersects neither a label placed before nor an `obstacle` (markers, legend). A label
/// with no free position is dropped, as is every label after `max` have been placed.
/// Returns one entry per anchor; the placed boxes never intersect each other.
pub fn place_labels(anchors: &[(i32, i32)], sizes: &[(i32, i32)], gap: i32, area: LabelBox, obstacles: &[LabelBox], max: usize) -> Vec<Option<LabelBox>> {
    let mut placed: Vec<LabelBox> = vec![];
    let mut out = vec![None; anchors.len()];
    for (i, (&(ax, ay), &(w, h))) in anchors.iter().zip(sizes).enumerate() {
        if placed.len() >= max {
            break;
        }
        let tries = [
            (ax + gap, ay - gap - h),
            (ax - gap - w, ay - gap - h),
            (ax + gap, ay + gap),
            (ax - gap - w, ay + gap),
            (ax + gap, ay - h / 2),
            (ax - gap - w, ay - h / 2),
            (ax - w / 2, ay - gap - h),
            (ax - w / 2, ay + gap),
        ];
        let free = tries.into_iter().map(|(x, y)| LabelBox { x, y, w, h }).find(|b| b.inside(&area) && !placed.iter().chain(obstacles).any(|o| o.intersects(b)));
        if let Some(b) = free {
            placed.push(b);
            out[i] = Some(b);
        }
    }
    out
}

/// Order in which the points of a Pareto front get labels: the two ends (largest saving,
/// thickest film) first, then the rest by saving, largest first — so that, when space runs
/// out, the labels that survive span the front instead of crowding its best end.
pub(super) fn label_priority(front: &[usize], pts: &[(f64, f64)]) -> Vec<usize> {
    let mut by_saving = front.to_vec();
    by_saving.sort_by(|&a, &b| pts[b].1.total_cmp(&pts[a].1).then(pts[b].0.total_cmp(&pts[a].0)));
    let mut out: Vec<usize> = vec![];
    let thickest = front.iter().copied().max_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
    for i in by_saving.first().copied().into_iter().chain(thickest).chain(by_saving.iter().copied()) {
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

/// Indices of the Pareto-optimal points (maximising both coordinates), sorted by the first.
pub(super) fn pareto_front(pts: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len()).filter(|&i| pts[i].0.is_finite() && pts[i].1.is_finite()).collect();
    idx.sort_by(|&a, &b| pts[b].0.total_cmp(&pts[a].0).then(pts[b].1.total_cmp(&pts[a].1)));
    let mut front = vec![];
    let mut best = f64::NEG_INFINITY;
    for i in idx {
        if pts[i].1 > best {
            best = pts[i].1;
            front.push(i);
        }
    }
    front.reverse();
    front
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_non_dominated_points() {
        let pts = [(1.0, 5.0), (2.0, 4.0), (1.5, 3.0), (3.0, 1.0), (0.5, 5.5), (2.5, 0.5)];
        let f = pareto_front(&pts);
        assert_eq!(f, vec![4, 0, 1, 3]);
    }
}
