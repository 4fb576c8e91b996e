//! A small deterministic random number generator (SplitMix64) and periodic value noise.
//!
//! Kept in-crate so the generated surfaces depend on nothing but the seed: no external RNG crate whose stream
//! could change between versions.

/// SplitMix64: a fast, well-mixed 64-bit generator; the same seed always gives the same stream.
#[derive(Debug, Clone)]
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.0)
    }

    /// Uniform in [0, 1).
    pub(crate) fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b).
    pub(crate) fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f64()
    }

    /// Uniform integer in [0, n) (n > 0).
    pub(crate) fn below(&mut self, n: usize) -> usize {
        ((self.f64() * n as f64) as usize).min(n.saturating_sub(1))
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash of a lattice point to [0, 1).
pub(crate) fn lattice(seed: u64, ix: i64, iy: i64) -> f64 {
    let h = mix(seed ^ mix((ix as u64).wrapping_mul(0x9E37_79B9) ^ (iy as u64).wrapping_mul(0x85EB_CA6B) << 1));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Value noise with period 1 in both coordinates: a `cells × cells` lattice, smoothly interpolated, in [0, 1).
pub(crate) fn periodic_noise(seed: u64, cells: i64, x: f64, y: f64) -> f64 {
    let (u, v) = (x * cells as f64, y * cells as f64);
    let (i0, j0) = (u.floor(), v.floor());
    let (fu, fv) = (u - i0, v - j0);
    let (i0, j0) = (i0 as i64, j0 as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (su, sv) = (s(fu), s(fv));
    let at = |i: i64, j: i64| lattice(seed, i.rem_euclid(cells), j.rem_euclid(cells));
    let a = at(i0, j0) + (at(i0 + 1, j0) - at(i0, j0)) * su;
    let b = at(i0, j0 + 1) + (at(i0 + 1, j0 + 1) - at(i0, j0 + 1)) * su;
    a + (b - a) * sv
}

/// Fractal (3-octave) periodic noise in [0, 1).
pub(crate) fn fbm(seed: u64, cells: i64, x: f64, y: f64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut c = cells;
    let mut total = 0.0;
    for k in 0..3u64 {
        sum += amp * periodic_noise(seed.wrapping_add(k * 7919), c, x, y);
        total += amp;
        amp *= 0.5;
        c *= 2;
    }
    sum / total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_uniform() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..1000).map(|_| a.f64()).collect();
        assert!(xs.iter().zip((0..1000).map(|_| b.f64())).all(|(x, y)| *x == y));
        let mean = xs.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.05, "{mean}");
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
        assert_ne!(Rng::new(8).f64(), Rng::new(7).f64());
    }

    #[test]
    fn noise_is_periodic() {
        for &(x, y) in &[(0.1, 0.2), (0.73, 0.05), (0.999, 0.5)] {
            let a = periodic_noise(3, 8, x, y);
            let b = periodic_noise(3, 8, x + 1.0, y - 2.0);
            assert!((a - b).abs() < 1e-9);
            assert!((0.0..1.0).contains(&a));
        }
    }
}
