//! The memory budget: every allocation sized by input data is checked against it before it is made.
//!
//! Sizes in headers come from strangers: four small PNGs whose headers claim 40000 × 40000 pixels ask for a
//! 71.5 GiB data tensor. Two lines of defence stand before any such allocation:
//!
//! 1. what the input itself can justify: the image decoders run under [`image::Limits`] (built by
//!    [`MemoryBudget::image_limits`]) and the exr crate's own header checks; a model file's tensors cannot need
//!    more bytes than the (memory-mapped) file holds, which the safetensors header check enforces;
//! 2. the memory budget ([`MemoryBudget`]): the bytes an input asks for are compared with it *before* the
//!    allocation, and an input over budget gets one [`BudgetError`] saying what needs how much, how much the
//!    budget is, and that `--memory` raises it.
//!
//! A budget is a value passed to whatever allocates by it (the loaders' options, the jobs): `tt --memory SIZE`
//! builds one, and [`MemoryBudget::default`] is the machine's available memory (`MemAvailable` in
//! `/proc/meminfo`), read when the value is made, so that memory a long job fills does not shrink its own budget.
//! The whole available memory, not half of it, is the default because every check compares a *peak* estimate with
//! it (the fit's peak is its data tensor and more, [`crate::fit_plan::FitNeed::peak`]), so a half budget would
//! refuse fits that run today. Where `/proc/meminfo` cannot be read, the budget is unlimited and only the
//! decoders' own checks apply. There is no process-wide budget: two calls may use two budgets.
//!
//! ```
//! use tt_io::budget::{parse_size, MemoryBudget};
//! assert_eq!(parse_size("1.5GiB").unwrap(), 3 << 29);
//! let b = MemoryBudget::new(parse_size("512M").unwrap());
//! assert!(b.check(100 << 20, || "a small tensor".into()).is_ok());
//! let e = b.check(4 << 30, || "a 4 GiB tensor".into()).unwrap_err();
//! assert!(e.to_string().contains("--memory"), "{e}");
//! ```

/// Where a budget's size came from (said in the error message).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Given with `--memory`.
    Flag,
    /// The machine's available memory (`MemAvailable`).
    Available,
    /// Unknown (no `/proc/meminfo`): no limit.
    Unlimited,
}

/// A memory budget in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryBudget {
    bytes: u64,
    origin: Origin,
}

/// An input needs more memory than the budget allows.
#[derive(thiserror::Error, Debug, Clone, PartialEq)]
#[error(
    "{what} needs {}, but the memory budget is {} ({}); --memory SIZE raises the budget",
    human(*need),
    human(*budget),
    origin_text(*origin)
)]
pub struct BudgetError {
    /// What needs the memory (names the file or folder).
    pub what: String,
    /// Bytes needed.
    pub need: u64,
    /// Bytes the budget allows.
    pub budget: u64,
    /// Where the budget came from.
    pub origin: Origin,
}

pub(crate) fn origin_text(o: Origin) -> &'static str {
    match o {
        Origin::Flag => "set by --memory",
        Origin::Available => "the machine's available memory",
        Origin::Unlimited => "unlimited",
    }
}

/// A byte count for messages: `812 B`, `3.5 KiB`, `71.5 GiB`.
pub fn human(bytes: u64) -> String {
    const UNITS: [&str; 6] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// Parses a memory size: a number (decimals allowed) and an optional unit `K`, `M`, `G`, `T`, each optionally
/// followed by `i` and/or `B` (any case). All units are binary: `512M`, `512MB` and `512MiB` are 512 × 2²⁰ bytes;
/// a bare number or `B` is bytes. Zero, negative, non-finite and overflowing sizes are errors.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let unit = unit.trim().to_ascii_lowercase();
    let shift = match unit.as_str() {
        "" | "b" => 0,
        "k" | "kb" | "kib" | "ki" => 10,
        "m" | "mb" | "mib" | "mi" => 20,
        "g" | "gb" | "gib" | "gi" => 30,
        "t" | "tb" | "tib" | "ti" => 40,
        _ => return Err(format!("unknown unit in \"{s}\" (expected a size such as 512M, 4G or 1.5GiB)")),
    };
    let v: f64 = num.parse().map_err(|_| format!("\"{s}\" is not a size (expected e.g. 512M, 4G or 1.5GiB)"))?;
    let bytes = v * (1u64 << shift) as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("size \"{s}\" must be at least 1 byte and below 16 EiB"));
    }
    Ok(bytes.round() as u64)
}

impl MemoryBudget {
    /// A budget of `bytes`, as given by the user.
    pub fn new(bytes: u64) -> Self {
        Self { bytes, origin: Origin::Flag }
    }

    /// No limit.
    pub fn unlimited() -> Self {
        Self { bytes: u64::MAX, origin: Origin::Unlimited }
    }

    /// The machine's available memory (`MemAvailable` in `/proc/meminfo`), or [`MemoryBudget::unlimited`] where
    /// it cannot be read.
    pub fn available() -> Self {
        std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| mem_available(&s))
            .map_or_else(Self::unlimited, |bytes| Self { bytes, origin: Origin::Available })
    }

    /// The budget in bytes.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Where the budget came from.
    pub fn origin(&self) -> Origin {
        self.origin
    }

    /// `Ok` when `need` bytes fit the budget; else a [`BudgetError`] naming `what()`.
    pub fn check(&self, need: u64, what: impl FnOnce() -> String) -> Result<(), BudgetError> {
        if need <= self.bytes {
            Ok(())
        } else {
            Err(BudgetError { what: what(), need, budget: self.bytes, origin: self.origin })
        }
    }

    /// The image crate's decoder limits under this budget: one decoder may allocate at most the budget (the
    /// crate's own default is 512 MiB, too small for a 16k × 16k RGB image).
    pub fn image_limits(&self) -> image::Limits {
        let mut l = image::Limits::default();
        l.max_alloc = Some(self.bytes);
        l
    }
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

impl Default for MemoryBudget {
    /// The machine's available memory ([`MemoryBudget::available`]).
    fn default() -> Self {
        Self::available()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("4G"), Ok(4 << 30));
        assert_eq!(parse_size("4gb"), Ok(4 << 30));
        assert_eq!(parse_size("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_size(" 2 KiB "), Ok(2048));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert_eq!(parse_size("1T"), Ok(1 << 40));
        for bad in ["", "G", "4X", "-1G", "0", "0.0001", "1e3", "nanG", "1.2.3M", "99999999999T"] {
            assert!(parse_size(bad).is_err(), "{bad:?} parsed");
        }
    }

    #[test]
    fn meminfo_available_line() {
        let s = "MemTotal:       32768000 kB\nMemFree:  100 kB\nMemAvailable:   16000000 kB\n";
        assert_eq!(mem_available(s), Some(16_000_000 * 1024));
        assert_eq!(mem_available("MemTotal: 5 kB\n"), None);
    }

    #[test]
    fn check_compares_need_with_budget() {
        let b = MemoryBudget::new(1000);
        assert!(b.check(1000, String::new).is_ok());
        let e = b.check(1001, || "x.png".into()).unwrap_err();
        assert_eq!((e.need, e.budget), (1001, 1000));
        let msg = e.to_string();
        assert!(msg.starts_with("x.png needs 1001 B, but the memory budget is 1000 B (set by --memory)"), "{msg}");
        assert_eq!(human(3 << 29), "1.5 GiB");
    }
}
