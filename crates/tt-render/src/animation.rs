//! Direction paths for animations (orbits of the camera or the light).

use std::f64::consts::TAU;

use tt_core::Direction;

/// `n` directions at the fixed θ of `start`, going once around in φ counter-clockwise from `start.phi`, in steps of
/// 360°/n (the end point is left out, so the frames loop seamlessly).
pub fn orbit(start: Direction, n: usize) -> Vec<Direction> {
    (0..n).map(|k| Direction::new_unchecked(start.theta, start.phi + TAU * k as f64 / n as f64)).collect()
}

/// `n` directions from `start` to `end` (both included), interpolating θ and φ linearly in their raw values (so
/// `end.phi` below `start.phi` turns clockwise). `n = 1` gives `[start]`, `n = 0` nothing.
pub fn sweep(start: Direction, end: Direction, n: usize) -> Vec<Direction> {
    match n {
        0 => Vec::new(),
        1 => vec![start],
        _ => (0..n)
            .map(|k| {
                let t = k as f64 / (n - 1) as f64;
                Direction::new_unchecked(
                    start.theta + t * (end.theta - start.theta),
                    start.phi + t * (end.phi - start.phi),
                )
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_goes_round_once() {
        let s = Direction::from_degrees(40.0, 30.0).unwrap();
        let o = orbit(s, 4);
        let phis: Vec<f64> = o.iter().map(|d| d.phi_deg()).collect();
        for (p, want) in phis.iter().zip([30.0, 120.0, 210.0, 300.0]) {
            assert!((p - want).abs() < 1e-9, "{phis:?}");
        }
        assert!(o.iter().all(|d| (d.theta - s.theta).abs() == 0.0));
        assert!(orbit(s, 0).is_empty());
    }

    #[test]
    fn sweep_hits_both_ends() {
        let a = Direction::from_degrees(10.0, 0.0).unwrap();
        let b = Direction::from_degrees(70.0, 90.0).unwrap();
        let s = sweep(a, b, 7);
        assert_eq!(s.len(), 7);
        assert!((s[0].theta - a.theta).abs() < 1e-12 && (s[6].theta - b.theta).abs() < 1e-12);
        assert!((s[6].phi - b.phi).abs() < 1e-12);
        assert!((s[3].theta_deg() - 40.0).abs() < 1e-9 && (s[3].phi_deg() - 45.0).abs() < 1e-9);
        assert_eq!(sweep(a, b, 1), vec![a]);
    }
}
