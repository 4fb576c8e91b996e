//! Argument checks and parsers several commands share: the output's folder, directions, angles and sizes.

use std::path::Path;

use anyhow::{bail, Result};
use tt_core::Direction;

/// Errors unless the folder that will hold `path` exists (checked before any heavy work).
pub fn check_output_parent(path: &Path, arg: &str) -> Result<()> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !parent.is_dir() {
        bail!("output folder does not exist ({arg} {})", path.display());
    }
    if path.is_dir() {
        bail!("output is a folder, expected a file ({arg} {})", path.display());
    }
    Ok(())
}

/// A direction from `θ,φ` degrees, with the argument named in the error.
pub fn direction(arg: &str, (t, p): (f64, f64)) -> Result<Direction> {
    Direction::from_degrees(t, p).map_err(|e| anyhow::anyhow!("{e} ({arg} {t},{p})"))
}

/// Parses `θ,φ` in degrees.
pub fn parse_angles(s: &str) -> Result<(f64, f64), String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(format!("expected θ,φ in degrees (for example 30,90), got \"{s}\""));
    }
    let p = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite());
    match (p(parts[0]), p(parts[1])) {
        (Some(t), Some(f)) => Ok((t, f)),
        _ => Err(format!("angles must be numbers in degrees, got \"{s}\"")),
    }
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH (for example 512x512), got \"{s}\""))?;
    match (w.trim().parse::<usize>(), h.trim().parse::<usize>()) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 && w <= 16384 && h <= 16384 => Ok((w, h)),
        _ => Err(format!("width and height must be whole numbers in 1..=16384, got \"{s}\"")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_angles_and_sizes() {
        assert_eq!(parse_angles("30,90"), Ok((30.0, 90.0)));
        assert_eq!(parse_angles(" 0 , -45.5 "), Ok((0.0, -45.5)));
        assert!(parse_angles("30").is_err());
        assert!(parse_angles("a,b").is_err());
        assert!(parse_angles("nan,0").is_err());
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert!(parse_size("0x10").is_err());
        assert!(parse_size("10").is_err());
    }
}
