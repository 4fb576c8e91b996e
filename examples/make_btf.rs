//! Writes a `!DFMF08FCR` file (UBO2014 size by default: 151 views × 151 lights on the dome, 400 × 400 RGB texels,
//! C = 64 half-float components per channel) for measuring `tt fit`:
//!
//! ```text
//! cargo run --release --example make_btf -- OUT.btf [MATERIAL] [COLOUR_MODEL] [views lights res components]
//! ```
//!
//! MATERIAL is a `tt synth` preset (`coins`, the default, `corn`, `lacquer`), rendered as linear radiance at the
//! file's directions and factorised per channel as Bonn's encoder does (`tt_synth::dfmf`), or `random`: the
//! random factors of the earlier benches (smooth U rows plus noise, random SxV; it ignores the colour model).
//! COLOUR_MODEL is 0 (RGB, the default) or 11 (log Y, U/Y, V/Y). The full size renders for a few minutes.

#[path = "../crates/tt-io/tests/common/btf_writer.rs"]
mod btf_writer;
#[path = "../benches/support/material.rs"]
mod material;

use std::io::Write;

use tt_synth::dfmf::ColourModel;
use tt_synth::Preset;

fn fail(msg: String) -> ! {
    eprintln!("make_btf: {msg}");
    std::process::exit(2)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        fail("usage: make_btf OUT.btf [coins|corn|lacquer|random] [0|11] [views lights res components]".into())
    };
    let material = args.get(1).map_or("coins", String::as_str);
    let model = match args.get(2).map_or("0", String::as_str) {
        "0" => ColourModel::Rgb,
        "11" => ColourModel::LogYuv,
        m => fail(format!("colour model {m:?}: use 0 (RGB) or 11 (log Y, U/Y, V/Y)")),
    };
    let num = |k: usize, d: usize| -> usize {
        match args.get(k).map(|s| s.parse::<usize>()) {
            None => d,
            Some(Ok(n)) if n > 0 => n,
            Some(_) => fail(format!("argument {k} ({}) must be a positive integer", args[k])),
        }
    };
    let (nv, nl, res, c) = (num(3, 151), num(4, 151), num(5, 400), num(6, 64));
    let start = std::time::Instant::now();
    let bytes = if material == "random" {
        material::random_factor_dfmf([nv, nl, res, res, c])
    } else {
        let preset = Preset::all()
            .into_iter()
            .find(|p| p.name() == material)
            .unwrap_or_else(|| fail(format!("material {material:?}: use coins, corn, lacquer or random")));
        let last = std::sync::atomic::AtomicUsize::new(0);
        material::material_dfmf(preset, model, [nv, nl, res, c], &|done, total| {
            let pct = done * 100 / total.max(1);
            if pct / 5 > last.fetch_max(pct / 5, std::sync::atomic::Ordering::Relaxed) {
                eprint!("\rrendering {pct:3} % ({:.0} s)", start.elapsed().as_secs_f64());
                let _ = std::io::stderr().flush();
            }
        })
    };
    let tmp = format!("{out}.part");
    if let Err(e) = std::fs::write(&tmp, &bytes).and_then(|_| std::fs::rename(&tmp, out)) {
        let _ = std::fs::remove_file(&tmp);
        fail(format!("cannot write {out}: {e}"));
    }
    eprintln!();
    println!(
        "wrote {out}: {material}, colour model {}, {nv} views × {nl} lights, {res}² RGB, C = {c}, {:.1} MB in {:.1} s",
        model.code(),
        bytes.len() as f64 / 1e6,
        start.elapsed().as_secs_f64()
    );
}
