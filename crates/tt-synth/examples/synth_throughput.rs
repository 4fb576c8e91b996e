//! Measures render throughput (texel-samples per second, one sample = one RGB pixel of one image) for a
//! 128² coins set under the paper's 37 × 21 directions, in memory (no disk), and optionally writes the set.
//!
//! `cargo run --release -p tt-synth --example synth_throughput [-- OUT_DIR]`
use std::time::Instant;

use tt_synth::{paper_directions, write_set, Preset, Synth, SynthOptions, WriteOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (views, lights) = paper_directions();
    for preset in Preset::all() {
        let t0 = Instant::now();
        let synth = Synth::new(SynthOptions { preset, res: 128, ..Default::default() })?;
        let setup = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let d = synth.tensor(&views, &lights)?;
        let secs = t1.elapsed().as_secs_f64();
        let samples = (d.texels() / 3 * d.images()) as f64;
        println!(
            "{preset}: surface {setup:.3} s, {} images of 128² in {secs:.2} s: {:.2} M texel-samples/s ({} threads)",
            d.images(),
            samples / secs / 1e6,
            rayon::current_num_threads()
        );
    }
    if let Some(out) = std::env::args().nth(1) {
        let synth = Synth::new(SynthOptions::default())?;
        let s = write_set(&synth, std::path::Path::new(&out), &WriteOptions::new(views, lights))?;
        println!("wrote {} images to {} in {:.2} s", s.images, s.out_dir.display(), s.seconds);
    }
    Ok(())
}
