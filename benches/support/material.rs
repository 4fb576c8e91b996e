//! `.btf` files for the benches, the tests and the `make_btf` example: a `tt synth` material factorised at the
//! file's own directions as Bonn's DFMF encoder does ([`tt_synth::dfmf`]), or the random factors of earlier
//! benches, both written by the tests' independent writer (`crate::btf_writer`).
#![allow(dead_code)]

use crate::btf_writer::{quant, write_dfmf, Factor, Spec};
use tt_core::Direction;
use tt_synth::dfmf::{factorise, ColourModel, DfmfOptions};
use tt_synth::{Preset, Synth, SynthOptions};

/// `n` directions on a spiral over the dome, θ up to 75°, as (θ, φ) radians (UBO2014 samples 151).
pub fn dome(n: usize) -> Vec<(f32, f32)> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let z = 1.0 - (1.0 - 75f64.to_radians().cos()) * k as f64 / (n - 1).max(1) as f64;
            let phi = (golden * k as f64).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            (z.acos() as f32, phi as f32)
        })
        .collect()
}

fn directions(d: &[(f32, f32)]) -> Vec<Direction> {
    d.iter().map(|&(t, p)| Direction::new_unchecked(f64::from(t), f64::from(p))).collect()
}

/// A `!DFMF08FCR` file of `preset` (linear radiance) at `nv` views × `nl` lights on the dome, `res`² texels,
/// `c` half-float components per channel, colour model 0 or 11. `progress(done, total)` counts rendered rows.
pub fn material_dfmf(
    preset: Preset,
    colour_model: ColourModel,
    [nv, nl, res, c]: [usize; 4],
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<u8> {
    let synth = Synth::new(SynthOptions { preset, res, seed: 1 }).expect("synth options");
    let (views, lights) = (dome(nv), dome(nl));
    let opts = DfmfOptions::new(c, colour_model);
    let ch = factorise(&synth, &directions(&views), &directions(&lights), &opts, progress).expect("factorised");
    let factors = ch
        .into_iter()
        .map(|f| {
            // The file's U rows are `v·nL + l`; the factors' are the data tensor's `l·nV + v`.
            let mut u = vec![0f64; nv * nl * c];
            for l in 0..nl {
                for v in 0..nv {
                    for k in 0..c {
                        u[(v * nl + l) * c + k] = quant(f64::from(f.u[(l * nv + v) * c + k]), 2);
                    }
                }
            }
            Factor {
                s: f.sigma.iter().map(|&s| quant(f64::from(s), 2)).collect(),
                u,
                sxv: f.sxv.iter().map(|&x| quant(f64::from(x), 2)).collect(),
            }
        })
        .collect();
    let mut sp = Spec::dfmf(views, lights, res as u32, res as u32, factors);
    sp.colour_model = colour_model.code();
    write_dfmf(&sp)
}

/// The random-factor file of the earlier benches (`make_btf` before the materials): U rows smooth functions of
/// the directions plus a little noise, SxV rows random with singular values falling as 1/(k+1).
pub fn random_factor_dfmf([nv, nl, w, h, c]: [usize; 5]) -> Vec<u8> {
    let rnd = |state: &mut u64| {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let (views, lights) = (dome(nv), dome(nl));
    let mut st = 12345u64;
    let factors = (0..3)
        .map(|ch| {
            let s: Vec<f64> = (0..c).map(|k| quant(100.0 / (k + 1) as f64, 2)).collect();
            let mut u = Vec::with_capacity(nv * nl * c);
            for (tv, pv) in &views {
                for (tl, pl) in &lights {
                    for k in 0..c {
                        let (a, b) = (f64::from(*tl) * (k % 5 + 1) as f64, f64::from(*pl - *pv) * (k % 3) as f64);
                        let x = (a + b + ch as f64).cos() * (f64::from(*tv)).cos() + 0.05 * rnd(&mut st);
                        u.push(quant(x / (nv * nl) as f64 * 4.0, 2));
                    }
                }
            }
            let sxv = (0..w * h * c).map(|i| quant(rnd(&mut st) * s[i % c] * 0.01, 2)).collect();
            Factor { s, u, sxv }
        })
        .collect();
    write_dfmf(&Spec::dfmf(views, lights, w as u32, h as u32, factors))
}
