//! Loads an image folder N times with `tt_io::dataset::load` and prints each load's time: a driver for `perf record -g`
//! (`cargo run --release -p tt-io --example load_probe -- FOLDER [N]`). Speed figures come from `cargo bench --bench load`.
fn main() {
    let mut a = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(a.next().expect("folder"));
    let n: usize = a.next().map_or(3, |s| s.parse().expect("count"));
    for _ in 0..n {
        let t = std::time::Instant::now();
        let ds = tt_io::dataset::load(&dir, &tt_io::dataset::LoadOptions::default()).expect("loads");
        println!("{:?}: {:.3} s ({} values)", dir, t.elapsed().as_secs_f64(), ds.tensor.as_slice().len());
    }
}
