//! Helpers shared by the end-to-end tests of the `tt` binary: run it, check a success or a clean failure, read its
//! `--json` output, and make a small `tt synth` set.

// Each test binary uses its own subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `tt` with `args`.
pub fn tt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tt")).args(args).output().expect("run tt")
}

/// The stdout of a run of `tt args` that must have succeeded.
pub fn succeeded(args: &[&str], o: Output) -> String {
    assert!(o.status.success(), "tt {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Runs `tt args`, which must succeed; returns its stdout.
pub fn ok(args: &[&str]) -> String {
    succeeded(args, tt(args))
}

/// Runs a command that must fail with one leading `error` line naming `must_name` and no panic; returns stderr.
pub fn fails(args: &[&str], must_name: &str) -> String {
    let o = tt(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "tt {args:?} should fail");
    assert!(!err.contains("panicked"), "panic for {args:?}: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(lines.first().is_some_and(|l| l.starts_with("error")), "no error line for {args:?}: {err}");
    assert!(err.contains(must_name), "error for {args:?} does not name {must_name:?}: {err}");
    err
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small coins set in `dir/set` (12² texels, the paper's 37 × 21 directions = 777 images) with 4 held-out pairs
/// in `dir/set-heldout`; `extra` are more `tt synth` arguments.
pub fn coins_set(dir: &Path, extra: &[&str]) -> PathBuf {
    let set = dir.join("set");
    let mut args = vec!["synth", "coins", s(&set), "--res", "12", "--heldout", "4"];
    args.extend_from_slice(extra);
    ok(&args);
    set
}

/// The number after `"key":` in a line of `--json` output.
pub fn json_num(json: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\":");
    let i = json.find(&pat).unwrap_or_else(|| panic!("{key} missing in {json}")) + pat.len();
    let rest = &json[i..];
    let end = rest.find([',', '}']).unwrap();
    rest[..end].parse().unwrap_or(f64::NAN)
}
