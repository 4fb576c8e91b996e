//! Held-out accuracy of the hemisphere interpolants on `tt synth` data: for each preset (coins, corn), each kind of
//! data (8-bit sRGB as in PNG files, linear HDR radiance rounded to half floats as in EXR files) and each rank
//! (full, 11 × 37), a model is fitted to the paper's 37 views × 21 lights and rendered at the 20 held-out pairs
//! `tt synth --heldout 20` writes, with every interpolant. Prints one markdown table (PSNR with peak 1.0, and the
//! relative RMS error ‖d − d̂‖/‖d‖), the table of docs/interpolation.md.
//!
//! ```text
//! cargo run --release -p tt-render --example interp_study [-- RES [HELDOUT]]
//! ```

use half::f16;
use tt_core::fit::{compress, fit, FitOptions};
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{ImageFormat, Ranks, TensorTexture, ValueEncoding};
use tt_render::{Interp, Renderer};
use tt_synth::{heldout_pairs, paper_directions, Preset, Radiance, Synth, SynthOptions, DEFAULT_SEED};

/// The stored values of a file format: 8-bit quantisation of display values, or half-float rounding.
fn store(values: &mut [f32], radiance: Radiance) {
    for v in values {
        *v = match radiance {
            Radiance::Display => (v.clamp(0.0, 1.0) * 255.0).round() / 255.0,
            Radiance::Linear => f16::from_f32(*v).to_f32(),
        };
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let res: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(128);
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let interps = Interp::ALL;
    let (views, lights) = paper_directions();
    print!("| preset | data | ranks |");
    for i in interps {
        print!(" {} |", i.name());
    }
    println!(" default − barycentric | auto: view / light |");
    print!("|---|---|---|");
    for _ in interps {
        print!("---|");
    }
    println!("---|---|");
    for preset in [Preset::Coins, Preset::Corn] {
        let synth = Synth::new(SynthOptions { preset, res, seed: DEFAULT_SEED })?;
        let held = heldout_pairs(DEFAULT_SEED, &views, &lights, count);
        for (radiance, data) in [(Radiance::Display, "sRGB 8-bit"), (Radiance::Linear, "linear half EXR")] {
            let mut d = synth.tensor_as(&views, &lights, radiance)?;
            store(d.as_mut_slice(), radiance);
            let refs: Vec<Vec<f32>> = held
                .iter()
                .map(|&(v, l)| {
                    let mut img = synth.render_as(v, l, radiance);
                    store(&mut img, radiance);
                    img
                })
                .collect();
            let format = ImageFormat {
                width: res,
                height: res,
                channels: 3,
                encoding: if radiance == Radiance::Display { ValueEncoding::Unorm8 } else { ValueEncoding::Float },
                linearized: false,
            };
            let full = fit(&d, &[ILLUM, VIEW], &FitOptions::default())?
                .into_model(format, vec![(ILLUM.into(), lights.clone()), (VIEW.into(), views.clone())])?;
            drop(d);
            let small = compress(&full, &Ranks::from([(ILLUM, 11), (VIEW, 37)]), &HooiOptions::default(), &|_| {})?;
            for (model, ranks) in [(&full, "full"), (&small, "11 × 37")] {
                print!("| {} | {data} | {ranks} |", preset.name());
                let mut psnr = Vec::new();
                for &interp in interps {
                    let (p, rel) = score(model, interp, &held, &refs)?;
                    psnr.push(p);
                    print!(" {p:.2} ({rel:.4}) |");
                }
                let at = |i: Interp| interps.iter().position(|&x| x == i).map(|k| psnr[k]).unwrap_or(f64::NAN);
                let chosen = Renderer::new(model, Interp::Auto)?.resolve(Interp::Auto);
                println!(" {:+.2} | {chosen} |", at(Interp::default()) - at(Interp::Barycentric));
            }
        }
    }
    Ok(())
}

/// PSNR (peak 1.0) and relative RMS error over the held-out renders.
fn score(
    model: &TensorTexture,
    interp: Interp,
    held: &[(tt_core::Direction, tt_core::Direction)],
    refs: &[Vec<f32>],
) -> Result<(f64, f64), Box<dyn std::error::Error>> {
    let r = Renderer::new(model, interp)?;
    let (mut se, mut ss, mut n) = (0f64, 0f64, 0usize);
    for (&(v, l), reference) in held.iter().zip(refs) {
        let out = r.render_plane(v, l)?;
        for (&x, &y) in out.iter().zip(reference) {
            se += (f64::from(x) - f64::from(y)).powi(2);
            ss += f64::from(y).powi(2);
        }
        n += out.len();
    }
    let rms = (se / n as f64).sqrt();
    Ok((-20.0 * rms.log10(), (se / ss).sqrt()))
}
