//! Held-out accuracy of the interpolants at novel (view, light) pairs on `tt synth` data: for each preset (coins,
//! corn, lacquer), each kind of data (8-bit sRGB as in PNG files, linear HDR radiance rounded to half floats as in
//! EXR files) and each rank (full, 11 × 37), a model is fitted to the paper's 37 views × 21 lights and rendered at
//! the held-out pairs `tt synth --heldout N` writes, with every interpolant, and with today's separable per-mode
//! leave-one-out choice (`sep-loo`). Prints one markdown table — PSNR (peak 1.0), relative RMS ‖d − d̂‖/‖d‖ and
//! mean ꟻLIP of the displayed images — the table of docs/interpolation.md.
//!
//! ```text
//! cargo run --release -p tt-report --example interp_study [-- RES [HELDOUT]]
//! ```

use half::f16;
use tt_core::fit::{compress, fit, FitOptions};
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{ImageFormat, Ranks, ValueEncoding};
use tt_render::{Interp, Renderer, Resolved};
use tt_report::metrics::{mean, perceptual};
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

/// A column of the table: a named interpolant, or today's separable per-mode choice.
#[derive(Clone, Copy)]
enum Column {
    Interp(Interp),
    SeparableLoo,
}

impl Column {
    fn name(self) -> &'static str {
        match self {
            Column::Interp(i) => i.name(),
            Column::SeparableLoo => "sep-loo",
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let res: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(128);
    let count: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let columns = [
        Column::Interp(Interp::Barycentric),
        Column::Interp(Interp::NaturalNeighbor),
        Column::Interp(Interp::ThinPlate),
        Column::SeparableLoo,
        Column::Interp(Interp::HalfVector),
        Column::Interp(Interp::Auto),
    ];
    let (views, lights) = paper_directions();
    print!("| preset | data | ranks |");
    for c in columns {
        print!(" {} |", c.name());
    }
    println!(" auto − barycentric | auto − sep-loo | auto chose |");
    print!("|---|---|---|");
    for _ in columns {
        print!("---|");
    }
    println!("---|---|---|");
    for preset in Preset::all() {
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
                let base = Renderer::new(model, Interp::Auto)?;
                let sep_loo = Resolved::Separable {
                    view: base.view_hemisphere().choose(base.view_mode()),
                    light: base.light_hemisphere().choose(base.illum_mode()),
                };
                let mut psnr = Vec::new();
                for c in columns {
                    let r = match c {
                        Column::Interp(i) => Renderer::new(model, i)?,
                        Column::SeparableLoo => Renderer::with_resolved(model, sep_loo)?,
                    };
                    let (p, rel, flip) = score(&r, &held, &refs, &format)?;
                    psnr.push(p);
                    print!(" {p:.2} ({rel:.4}, {flip:.4}) |");
                }
                let (bary, sep, auto) = (psnr[0], psnr[3], psnr[5]);
                println!(" {:+.2} | {:+.2} | {} |", auto - bary, auto - sep, base.resolve(Interp::Auto));
            }
        }
    }
    Ok(())
}

/// PSNR (peak 1.0), relative RMS error and mean ꟻLIP over the held-out renders.
fn score(
    r: &Renderer<'_>,
    held: &[(tt_core::Direction, tt_core::Direction)],
    refs: &[Vec<f32>],
    format: &ImageFormat,
) -> Result<(f64, f64, f64), Box<dyn std::error::Error>> {
    let (mut se, mut ss, mut n) = (0f64, 0f64, 0usize);
    let mut flips = Vec::new();
    for (&(v, l), reference) in held.iter().zip(refs) {
        let out = r.render_plane(v, l)?;
        for (&x, &y) in out.iter().zip(reference) {
            se += (f64::from(x) - f64::from(y)).powi(2);
            ss += f64::from(y).powi(2);
        }
        n += out.len();
        flips.push(perceptual(reference, &out, format).flip);
    }
    let rms = (se / n as f64).sqrt();
    Ok((-20.0 * rms.log10(), (se / ss).sqrt(), mean(flips)))
}
