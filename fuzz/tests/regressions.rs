//! Inputs the fuzzers found, each checked for the error it must now give (the smoke test replays them too).

use std::path::Path;

#[global_allocator]
static ALLOC: tt_fuzz::LimitAlloc = tt_fuzz::LimitAlloc;

fn input(target: &str, name: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("regressions").join(target).join(name)).unwrap()
}

/// An OpenEXR header of 1 row × 10 million columns with ZIP (16-row) blocks: the image's values fit the budget,
/// but the exr crate sized one block buffer (1.9 GB) from the header. Found by the `image` target (mutation).
#[test]
fn exr_block_sized_by_width_is_over_budget() {
    tt_fuzz::init();
    let dir = tempfile_dir("wide");
    let p = dir.join("wide.exr");
    std::fs::write(&p, input("image", "crash-alloc-1")).unwrap();
    let e = tt_io::dataset::read_image(&p, false, &tt_io::budget::MemoryBudget::new(tt_fuzz::BUDGET)).unwrap_err();
    assert!(matches!(e, tt_io::dataset::DatasetError::Budget(_)), "{e}");
    assert!(e.to_string().contains("wide.exr"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    tt_fuzz::cleanup();
}

/// A 714-byte JPEG whose header says 65288 × 251 pixels: the decoder filled the missing blocks with grey and took
/// seconds to make 49 MB of made-up samples. Found by the `image` target (AFL++, a 2 s "hang"). It is now refused
/// from its length before decoding.
#[test]
fn jpeg_too_short_for_its_size_is_truncated() {
    tt_fuzz::init();
    let dir = tempfile_dir("short");
    let p = dir.join("short.jpg");
    std::fs::write(&p, input("image", "slow-truncated-jpeg-1")).unwrap();
    let e = tt_io::dataset::probe_image(&p, &tt_io::budget::MemoryBudget::new(tt_fuzz::BUDGET)).unwrap_err();
    assert!(matches!(e, tt_io::dataset::DatasetError::Corrupt { .. }), "{e}");
    assert!(e.to_string().contains("short.jpg") && e.to_string().contains("truncated"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
    tt_fuzz::cleanup();
}

/// A scratch folder of this process for one test (tests run in parallel, and each removes its own).
fn tempfile_dir(test: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tt-fuzz-regr-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}
