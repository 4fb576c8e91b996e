//! Loader throughput with 1 and 2 threads (prints, does not assert; speed belongs to benches).
//!
//! `cargo test --release -p tt-io --test dataset_speed -- --ignored --nocapture`

use std::path::Path;
use std::time::Instant;

use image::{Rgb, RgbImage};
use rayon::prelude::*;
use tt_io::dataset::{load, LoadOptions};

const SIDE: u32 = 128;
const VIEWS: usize = 20;
const LIGHTS: usize = 20;

/// A textured, slightly noisy image so the codecs do realistic work.
fn texture(seed: usize) -> RgbImage {
    let mut s = (seed as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    RgbImage::from_fn(SIDE, SIDE, |x, y| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let n = (s % 24) as u32;
        let base = ((x / 8 + y / 8 + seed as u32) % 2) * 100 + (x * 3 + y * 2) % 60;
        Rgb([(base + n) as u8, (base / 2 + n) as u8, (255 - base - n) as u8])
    })
}

fn write_set(dir: &Path, ext: &str) {
    (0..VIEWS * LIGHTS).into_par_iter().for_each(|k| {
        let (iv, il) = (k % VIEWS, k / VIEWS);
        let name = format!(
            "tl{:03}_pl{:03}_tv{:03}_pv{:03}.{ext}",
            10 + 15 * (il % 5),
            90 * (il / 5),
            10 + 15 * (iv % 5),
            90 * (iv / 5)
        );
        texture(k).save(dir.join(name)).unwrap();
    });
}

/// Per-thread (on-CPU ns, run-queue wait ns) from /proc/self/task/*/schedstat (Linux; empty elsewhere).
fn schedstat() -> std::collections::HashMap<String, (u64, u64)> {
    let mut m = std::collections::HashMap::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return m };
    for e in dir.flatten() {
        if let Ok(s) = std::fs::read_to_string(e.path().join("schedstat")) {
            let v: Vec<u64> = s.split_whitespace().filter_map(|x| x.parse().ok()).collect();
            if v.len() >= 2 {
                m.insert(e.file_name().to_string_lossy().into_owned(), (v[0], v[1]));
            }
        }
    }
    m
}

fn measure(dir: &Path, label: &str) {
    const REPS: usize = 5;
    let images = tt_io::dataset::scan(dir).unwrap().samples.len();
    let n = (images * REPS) as f64;
    let mut base = (0.0, 0.0);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| load(dir, &LoadOptions::default())).unwrap(); // warm page cache and threads
        let before = schedstat();
        let t = Instant::now();
        for _ in 0..REPS {
            let ds = pool.install(|| load(dir, &LoadOptions::default())).unwrap();
            assert_eq!(ds.tensor.images(), images);
        }
        let wall = t.elapsed().as_secs_f64();
        let after = schedstat();
        // CPU time and run-queue wait of every thread that ran during the measurement.
        let mut per_thread: Vec<(f64, f64)> = after
            .iter()
            .map(|(k, a)| {
                let b = before.get(k).copied().unwrap_or((0, 0));
                ((a.0 - b.0) as f64 * 1e-9, (a.1 - b.1) as f64 * 1e-9)
            })
            .filter(|(c, _)| *c > 0.01 * wall)
            .collect();
        per_thread.sort_by(|a, b| b.0.total_cmp(&a.0));
        let cpu: f64 = per_thread.iter().map(|x| x.0).sum();
        let wait: f64 = per_thread.iter().map(|x| x.1).sum();
        let busiest = per_thread.first().map_or(wall, |x| x.0);
        println!(
            "{label}: {threads} thread(s): {:.0} images/s wall; CPU {:.1} ms/image; busiest thread {:.3} s \
             (idle-machine estimate {:.0} images/s); run-queue wait {:.3} s of {:.3} s wall (other processes)",
            n / wall,
            cpu / n * 1e3,
            busiest,
            n / busiest,
            wait,
            wall
        );
        if threads == 1 {
            base = (n / wall, n / busiest);
        } else {
            println!(
                "{label}: speed-up 2 vs 1 threads: wall {:.2}x, CPU-bound estimate (busiest thread) {:.2}x",
                (n / wall) / base.0,
                (n / busiest) / base.1
            );
        }
    }
}

#[test]
#[ignore = "throughput report; run with --ignored --nocapture"]
fn load_throughput_png_and_jpeg() {
    for ext in ["png", "jpg"] {
        let tmp = tempfile::tempdir().unwrap();
        write_set(tmp.path(), ext);
        measure(tmp.path(), &format!("{} {}x{} RGB {ext}", VIEWS * LIGHTS, SIDE, SIDE));
    }
}

/// The same report for an existing folder, e.g. one written by `tt synth coins DIR --format jpg --no-manifest`:
/// `TT_SPEED_DIR=DIR cargo test --release -p tt-io --test dataset_speed -- --ignored --nocapture folder`.
#[test]
#[ignore = "throughput report; run with --ignored --nocapture and TT_SPEED_DIR set"]
fn load_throughput_folder() {
    let Some(dir) = std::env::var_os("TT_SPEED_DIR") else {
        println!("TT_SPEED_DIR not set; nothing measured");
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    measure(&dir, &dir.display().to_string());
}

/// Where the time goes: the serial part (discovery, grid) against the parallel parts (header probe, decode).
#[test]
#[ignore = "throughput report; run with --ignored --nocapture"]
fn load_stage_breakdown() {
    use tt_io::dataset::{grid, probe_image, read_image_into, scan};
    let tmp = tempfile::tempdir().unwrap();
    write_set(tmp.path(), "png");
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            for _ in 0..2 {
                let t0 = Instant::now();
                let s = scan(tmp.path()).unwrap();
                let g = grid(&s).unwrap();
                let t1 = Instant::now();
                let infos: Vec<_> = g.files.par_iter().map(|p| probe_image(p, &Default::default()).unwrap()).collect();
                let t2 = Instant::now();
                let info = infos[0];
                let mut buf = vec![0.0f32; info.texels() * g.files.len()];
                buf.par_chunks_mut(info.texels())
                    .zip(g.files.par_iter())
                    .for_each(|(c, f)| read_image_into(f, &info, false, &Default::default(), c).unwrap());
                let t3 = Instant::now();
                println!(
                    "{threads} thread(s): scan+grid {:.1} ms, probe {:.1} ms, decode {:.1} ms",
                    (t1 - t0).as_secs_f64() * 1e3,
                    (t2 - t1).as_secs_f64() * 1e3,
                    (t3 - t2).as_secs_f64() * 1e3
                );
            }
        });
    }
}
