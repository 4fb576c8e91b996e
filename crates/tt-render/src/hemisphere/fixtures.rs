//! The sampled directions the hemisphere tests share.

use tt_core::Direction;

pub(super) fn deg(t: f64, p: f64) -> Direction {
    Direction::from_degrees(t, p).unwrap()
}

pub(super) fn rings() -> Vec<Direction> {
    let mut d = vec![deg(0.0, 0.0)];
    for k in 0..6 {
        d.push(deg(30.0, 60.0 * k as f64));
    }
    for k in 0..8 {
        d.push(deg(60.0, 45.0 * k as f64 + 10.0));
    }
    d
}
