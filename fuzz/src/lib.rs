//! # tt-fuzz: fuzz harnesses for every parser `tt` feeds with files from strangers (issue 19)
//!
//! Each harness takes arbitrary bytes, hands them to `tt-io` the way `tt` does, and must return without
//! panicking, aborting, hanging or allocating more than [`MAX_ALLOC`] bytes at once ([`LimitAlloc`] turns such
//! an allocation into an abort, which the fuzzer records as a crash). Errors are the expected outcome.
//!
//! - [`names`]: the image-folder name grammar ([`tt_io::dataset::parse_angles_from_name`]);
//! - [`manifest`]: `manifest.csv` discovery and the grid check ([`tt_io::dataset::scan`], [`tt_io::dataset::grid`]);
//! - [`model_file`]: the model loader (safetensors header, metadata, shapes, checksum: [`tt_io::model_file::load_model`]);
//! - [`image`]: PNG/JPEG/EXR probing and decoding ([`tt_io::dataset::probe_image`], [`tt_io::dataset::read_image`]).
//! - [`btf`]: the Bonn `.btf` reader ([`tt_io::btf::BtfFile::open`], then a block and an image decoded).
//!
//! The AFL binaries (`src/bin/fuzz_*.rs`, feature `afl`) wrap these; `tests/smoke.rs` replays the committed
//! corpus and regressions and a few thousand mutations of them through each harness in plain `cargo test`.
//!
//! ```
//! tt_fuzz::init();
//! tt_fuzz::names(b"tl000_pl000_tv030_pv090");
//! tt_fuzz::model_file(b"\x08\0\0\0\0\0\0\0{}      ");
//! tt_fuzz::image(b"\x89PNG\r\n\x1a\n");
//! tt_fuzz::cleanup();
//! ```
#![deny(missing_docs)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use tt_io::dataset;

/// The memory budget the harnesses run under (each passes it to the reader it drives).
pub const BUDGET: u64 = 256 << 20;

/// The largest single allocation a harness may make: a little over [`BUDGET`]. Anything larger means an input
/// sized an allocation without a budget check.
pub const MAX_ALLOC: usize = (BUDGET as usize) + (64 << 20);

/// A global allocator that aborts on any single allocation over [`MAX_ALLOC`] (the fuzzers record the abort as a
/// crash with the input that caused it).
pub struct LimitAlloc;

// SAFETY: forwards to the system allocator; only adds a size check before it.
unsafe impl GlobalAlloc for LimitAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check(layout.size());
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check(new_size);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

fn check(size: usize) {
    if size > MAX_ALLOC {
        // No allocation (and so no formatting) is possible here: write a fixed message and abort.
        let msg = b"tt-fuzz: single allocation over MAX_ALLOC\n";
        // SAFETY: writes a static buffer to stderr.
        unsafe { libc_write(2, msg.as_ptr(), msg.len()) };
        std::process::abort();
    }
}

extern "C" {
    #[link_name = "write"]
    fn libc_write(fd: i32, buf: *const u8, count: usize) -> isize;
}

thread_local! {
    /// The scratch folder (one per thread): the harnesses write their input there, as `tt` reads files.
    static SCRATCH: PathBuf = {
        let base = if Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = base.join(format!("tt-fuzz-{}-{n}", std::process::id()));
        let _ = std::fs::create_dir_all(dir.join("manifest"));
        for i in 0..16 {
            let _ = std::fs::write(dir.join("manifest").join(format!("i{i}.png")), b"");
        }
        dir
    };
}

static NEXT: AtomicUsize = AtomicUsize::new(0);

/// [`BUDGET`] as the readers take it.
fn budget() -> tt_io::budget::MemoryBudget {
    tt_io::budget::MemoryBudget::new(BUDGET)
}

fn scratch() -> PathBuf {
    SCRATCH.with(PathBuf::clone)
}

/// Creates this thread's scratch folder; call once before the harnesses.
pub fn init() {
    scratch();
}

/// Removes this thread's scratch folder (the smoke test calls it at the end).
pub fn cleanup() {
    let _ = std::fs::remove_dir_all(scratch());
}

fn write_input(name: &str, data: &[u8]) -> Option<PathBuf> {
    let p = scratch().join(name);
    std::fs::write(&p, data).ok().map(|_| p)
}

/// The name grammar: any text as a file stem. A parsed name's directions must lie on the upper hemisphere.
pub fn names(data: &[u8]) {
    let stem = String::from_utf8_lossy(data);
    if let Ok(Some((v, l))) = dataset::parse_angles_from_name(&stem) {
        for d in [v, l] {
            assert!((0.0..90.0).contains(&d.theta_deg()), "θ {} from {stem:?}", d.theta_deg());
        }
    }
}

/// The manifest reader and the grid check, on `manifest.csv` = `data` beside empty files `i0.png` … `i15.png`.
pub fn manifest(data: &[u8]) {
    let dir = scratch().join("manifest");
    if std::fs::write(dir.join(dataset::MANIFEST_NAME), data).is_err() {
        return;
    }
    if let Ok(scan) = dataset::scan(&dir) {
        assert!(scan.from_manifest);
        if let Ok(g) = dataset::grid(&scan) {
            assert_eq!(g.files.len(), g.lights.len() * g.views.len());
        }
    }
}

/// The model loader on a file holding `data`. A model that loads must also validate.
pub fn model_file(data: &[u8]) {
    let Some(p) = write_input("model.safetensors", data) else { return };
    if let Ok(m) = tt_io::model_file::load_model_within(&p, &budget()) {
        assert!(m.model.validate().is_ok());
    }
}

/// Probing and decoding of one image file holding `data`, as `tt fit` (probe, then decode) and `tt eval`
/// (decode) do. A decoded image holds exactly the values its header promises.
pub fn image(data: &[u8]) {
    let Some(p) = write_input("image", data) else { return };
    let probed = dataset::probe_image(&p, &budget());
    for linearize in [false, true] {
        if let Ok((info, values)) = dataset::read_image(&p, linearize, &budget()) {
            assert_eq!(values.len(), info.texels());
            if let Ok(pi) = &probed {
                assert_eq!(*pi, info);
            }
        }
    }
}

/// The `.btf` reader on a file holding `data`, as `tt info`, `tt fit` and `tt eval` use it: the header and every
/// size are validated on opening, then a block of texels and one image are decoded. A file that opens holds the
/// sizes it declares, so decoding them must succeed.
pub fn btf(data: &[u8]) {
    let Some(p) = write_input("m.btf", data) else { return };
    let Ok(f) = tt_io::btf::BtfFile::open(&p) else { return };
    let info = f.info();
    let (texels, images) = (info.texels(), info.factor_dims().iter().product::<usize>());
    let cols = texels.min(64);
    // Budget-sized: a file that opened can still declare a grid too large to decode here.
    if images.saturating_mul(cols) > (BUDGET as usize) / 8 || texels > (BUDGET as usize) / 8 {
        return;
    }
    let mut block = vec![0f32; images * cols];
    assert!(f.decode_block(0, cols, &mut block).is_ok(), "a block of an opened file did not decode");
    let mut image = vec![0f32; texels];
    assert!(f.decode_image(0, 0, &mut image).is_ok(), "an image of an opened file did not decode");
}
