//! Held-out PSNR against the `auto` rule's cross-validation error, candidate by candidate, on one `tt synth` set:
//! how well the rule ranks the separable blends and joint parameter sets. Joint candidates are given in `CANDS`
//! as `α,β,m,k,kernel,linear` separated by `;` (kernel `r`, `tps` or `cubic`; linear `1` adds linear terms);
//! `NOCV=1` skips the cross-validation.
//!
//! ```text
//! CANDS="0.75,0.5,48,6,r,0;1,0,48,6,r,0" cargo run --release -p tt-render --example joint_probe -- 64 coins hdr [small]
//! ```
use half::f16;
use tt_core::fit::{compress, fit, FitOptions};
use tt_core::hooi::HooiOptions;
use tt_core::mode::{ILLUM, VIEW};
use tt_core::{ImageFormat, Ranks, ValueEncoding};
use tt_render::{Interp, JointParams, Kernel, Renderer, Resolved};
use tt_synth::{heldout_pairs, paper_directions, Preset, Radiance, Synth, SynthOptions, DEFAULT_SEED};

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
    let res: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(64);
    let preset: Preset = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(Preset::Coins);
    let radiance = if args.get(3).map(|s| s == "hdr").unwrap_or(false) { Radiance::Linear } else { Radiance::Display };
    let compressed = args.get(4).map(|s| s == "small").unwrap_or(false);
    let (views, lights) = paper_directions();
    let synth = Synth::new(SynthOptions { preset, res, seed: DEFAULT_SEED })?;
    let held = heldout_pairs(DEFAULT_SEED, &views, &lights, 20);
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
    let format =
        ImageFormat { width: res, height: res, channels: 3, encoding: ValueEncoding::Float, linearized: false };
    let mut model = fit(&d, &[ILLUM, VIEW], &FitOptions::default())?
        .into_model(format, vec![(ILLUM.into(), lights.clone()), (VIEW.into(), views.clone())])?;
    if compressed {
        model = compress(&model, &Ranks::from([(ILLUM, 11), (VIEW, 37)]), &HooiOptions::default(), &|_| {})?;
    }
    let base = Renderer::new(&model, Interp::Barycentric)?;
    let mut cands =
        vec![base.resolve(Interp::Barycentric), base.resolve(Interp::ThinPlate), base.resolve(Interp::NaturalNeighbor)];
    for &i in Interp::AUTO_CANDIDATES {
        eprintln!(
            "  per-mode loo {i}: view {:.6e} light {:.6e}",
            base.view_hemisphere().loo_error(base.view_mode(), i),
            base.light_hemisphere().loo_error(base.illum_mode(), i)
        );
    }
    let t = std::time::Instant::now();
    let auto = base.resolve(Interp::Auto);
    eprintln!("auto: {auto} in {:.2} s", t.elapsed().as_secs_f64());
    for (r, e) in base.scores() {
        eprintln!("  score {r}: {e:.5e}");
    }
    if let Some((r, _)) = base.scores().first() {
        cands.push(*r);
    }
    let spec = std::env::var("CANDS").unwrap_or_else(|_| "0.5,0,32,6,r,0;0.75,0.5,32,6,r,0".into());
    for c in spec.split(';') {
        let f: Vec<&str> = c.split(',').collect();
        let kernel = match f[4] {
            "r" => Kernel::Linear,
            "tps" => Kernel::ThinPlate,
            _ => Kernel::Cubic,
        };
        cands.push(Resolved::Joint(JointParams {
            view_weight: f[0].parse()?,
            light_weight: f[1].parse()?,
            local: f[2].parse()?,
            blend: f[3].parse()?,
            kernel,
            linear: f[5] == "1",
        }));
    }
    let cv = if std::env::var("NOCV").is_ok() {
        cands.iter().map(|&c| (c, 0.0)).collect()
    } else {
        base.cross_validate(&cands)
    };
    for (&c, (_, e)) in cands.iter().zip(&cv) {
        let r = Renderer::with_resolved(&model, c)?;
        let (mut se, mut ss, mut n) = (0f64, 0f64, 0usize);
        for (&(v, l), reference) in held.iter().zip(&refs) {
            let out = r.render_plane(v, l)?;
            for (&x, &y) in out.iter().zip(reference) {
                se += (f64::from(x) - f64::from(y)).powi(2);
                ss += f64::from(y).powi(2);
            }
            n += out.len();
        }
        let rms = (se / n as f64).sqrt();
        println!("{:<55} psnr {:6.2}  rel {:.4}  cv {:.4e}", c.to_string(), -20.0 * rms.log10(), (se / ss).sqrt(), e);
    }
    Ok(())
}
