//! Ordering the poses: a short open tour on the largest joint difference.

/// 2-opt passes over the tour at most (each pass is O(n²); the tour converges in a few).
const MAX_TWO_OPT_PASSES: usize = 50;

/// Length of the tour `order` through `poses`, from `start` if given, radians.
pub fn tour_length(poses: &[Vec<f64>], order: &[usize], start: Option<&[f64]>) -> f64 {
    let mut total = 0.0;
    if let (Some(s), Some(&first)) = (start, order.first()) {
        total += joint_distance(s, &poses[first]);
    }
    for w in order.windows(2) {
        total += joint_distance(&poses[w[0]], &poses[w[1]]);
    }
    total
}

/// The largest joint difference (the duration of a move when all joints share one top speed).
pub fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// A short open tour through `poses`: nearest neighbour from `start` (or the first pose), then 2-opt.
pub fn order_poses(poses: &[Vec<f64>], start: Option<&[f64]>) -> Vec<usize> {
    let n = poses.len();
    if n == 0 {
        return Vec::new();
    }
    let mut left: Vec<usize> = (0..n).collect();
    let mut order = Vec::with_capacity(n);
    let mut here: Vec<f64> = match start {
        Some(s) => s.to_vec(),
        None => poses[0].clone(),
    };
    while !left.is_empty() {
        let mut best = 0;
        for i in 1..left.len() {
            if joint_distance(&here, &poses[left[i]]) < joint_distance(&here, &poses[left[best]]) {
                best = i;
            }
        }
        let next = left.swap_remove(best);
        here.clone_from(&poses[next]);
        order.push(next);
    }
    // 2-opt on the open path: reverse order[i..=j] when that shortens it. With a start, the path's first
    // edge runs from the start; without one, either end may move.
    let d = |a: Option<usize>, b: Option<usize>| -> f64 {
        match (a, b) {
            (Some(a), Some(b)) => joint_distance(&poses[a], &poses[b]),
            (None, Some(b)) => start.map_or(0.0, |s| joint_distance(s, &poses[b])),
            _ => 0.0,
        }
    };
    for _ in 0..MAX_TWO_OPT_PASSES {
        let mut improved = false;
        for i in 0..n {
            for j in (i + 1)..n {
                let before = if i == 0 { None } else { Some(order[i - 1]) };
                let after = order.get(j + 1).copied();
                let old =
                    d(before, Some(order[i])) + after.map_or(0.0, |a| d(Some(order[j]), Some(a)));
                let new =
                    d(before, Some(order[j])) + after.map_or(0.0, |a| d(Some(order[i]), Some(a)));
                if new + 1e-12 < old {
                    order[i..=j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_opt_untangles_a_crossed_tour() {
        let poses: Vec<Vec<f64>> = [0.0, 3.0, 1.0, 2.0, 4.0]
            .iter()
            .map(|&v| vec![v, 0.0])
            .collect();
        let order = order_poses(&poses, Some(&[0.0, 0.0]));
        assert_eq!(tour_length(&poses, &order, Some(&[0.0, 0.0])), 4.0);
    }
}
