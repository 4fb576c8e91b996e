//! The CI smoke pass of the fuzz harnesses: every committed seed (`corpus/<target>/`) and every input a fuzzer
//! found (`regressions/<target>/`) is replayed through its harness, then a few thousand mutations of the seeds
//! (bit flips, interesting values, cuts, splices: what AFL's havoc stage does, without coverage feedback) for
//! [`SMOKE_SECS`] seconds per target (30 s in all). A harness that panics fails the test, after writing its input
//! to `$TMPDIR/tt-fuzz-crash-<target>`; one that allocates over `tt_fuzz::MAX_ALLOC` aborts it.

use std::path::Path;

#[global_allocator]
static ALLOC: tt_fuzz::LimitAlloc = tt_fuzz::LimitAlloc;

/// Seconds of mutations per target in CI; `TT_FUZZ_SMOKE_SECS` overrides (a long run).
const SMOKE_SECS: u64 = 6;

/// Mutations per target at least, however slow the machine; `TT_FUZZ_SMOKE_ITERS` runs exactly this many instead.
const MIN_ITERS: u64 = 1000;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().is_file() && !e.file_name().to_string_lossy().starts_with('.'))
        .filter(|e| e.file_name() != "README.md")
        .map(|e| (e.path().display().to_string(), std::fs::read(e.path()).unwrap()))
        .collect();
    out.sort();
    out
}

fn mutate(rng: &mut Rng, seeds: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut d = seeds[rng.below(seeds.len())].1.clone();
    for _ in 0..1 + rng.below(4) {
        let n = d.len();
        match rng.below(8) {
            0 if n > 0 => {
                let i = rng.below(n);
                d[i] ^= 1 << rng.below(8);
            }
            1 if n > 0 => {
                let i = rng.below(n);
                d[i] = rng.next() as u8;
            }
            2 if n > 0 => {
                let i = rng.below(n);
                d[i] = [0u8, 0xff, 0x7f, 0x80, b'0', b'9', b',', b'"'][rng.below(8)];
            }
            3 if n >= 4 => {
                let i = rng.below(n - 3);
                let v: u32 = [0, u32::MAX, 0x7fff_ffff, 0x8000_0000, 40000, 65535, 1 << 20][rng.below(7)];
                let v = if rng.below(2) == 0 { v.to_le_bytes() } else { v.to_be_bytes() };
                d[i..i + 4].copy_from_slice(&v);
            }
            4 if n > 0 => d.truncate(rng.below(n)),
            5 if n > 1 => {
                let i = rng.below(n);
                let len = rng.below(n - i).min(64);
                d.drain(i..i + len);
            }
            6 if n > 0 => {
                let i = rng.below(n);
                let len = rng.below(n - i).min(64);
                let chunk = d[i..i + len].to_vec();
                let at = rng.below(n);
                d.splice(at..at, chunk);
            }
            _ => {
                let other = &seeds[rng.below(seeds.len())].1;
                if !other.is_empty() {
                    let cut = rng.below(d.len() + 1);
                    let from = rng.below(other.len());
                    d.truncate(cut);
                    d.extend_from_slice(&other[from..]);
                }
            }
        }
    }
    d
}

fn smoke(target: &str, harness: fn(&[u8])) {
    tt_fuzz::init();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let seeds = files(&root.join("corpus").join(target));
    assert!(!seeds.is_empty(), "no seeds for {target}");
    for (name, data) in seeds.iter().chain(files(&root.join("regressions").join(target)).iter()) {
        eprintln!("{target}: {name}");
        harness(data);
    }
    let iters: Option<u64> = std::env::var("TT_FUZZ_SMOKE_ITERS").ok().and_then(|s| s.parse().ok());
    // A long run (docs/fuzzing.md): TT_FUZZ_SMOKE_SECS seconds, seeded by TT_FUZZ_SEED.
    let long: Option<u64> = std::env::var("TT_FUZZ_SMOKE_SECS").ok().and_then(|s| s.parse().ok());
    let secs = long.unwrap_or(SMOKE_SECS);
    let seed: u64 = std::env::var("TT_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15 ^ target.len() as u64 ^ seed.wrapping_mul(0x1000_0001));
    let start = std::time::Instant::now();
    let mut done = 0u64;
    let more = |done: u64| match iters {
        Some(n) => done < n,
        None => done < MIN_ITERS || start.elapsed().as_secs() < secs,
    };
    while more(done) {
        let input = mutate(&mut rng, &seeds);
        if long.is_some() {
            // An abort (an over-budget allocation) cannot be caught: a long run keeps every input until the next.
            let _ = std::fs::write(std::env::temp_dir().join(format!("tt-fuzz-last-{target}")), &input);
        }
        if let Err(panic) = std::panic::catch_unwind(|| harness(&input)) {
            let path = std::env::temp_dir().join(format!("tt-fuzz-crash-{target}"));
            let _ = std::fs::write(&path, &input);
            eprintln!("{target}: mutation {done} panicked; its input is in {}", path.display());
            std::panic::resume_unwind(panic);
        }
        done += 1;
    }
    eprintln!("{target}: {done} executions in {:.1} s", start.elapsed().as_secs_f64());
    tt_fuzz::cleanup();
}

#[test]
fn names() {
    smoke("names", tt_fuzz::names);
}

#[test]
fn manifest() {
    smoke("manifest", tt_fuzz::manifest);
}

#[test]
fn model_file() {
    smoke("model_file", tt_fuzz::model_file);
}

#[test]
fn image() {
    smoke("image", tt_fuzz::image);
}

#[test]
fn btf() {
    smoke("btf", tt_fuzz::btf);
}
