//! Direction sets: the paper-like 37 × 21 grid, the Bonn (UBO2003) 81-direction grid, and custom lists.
//!
//! Every built-in direction has integer-degree angles, so file names carrying `tv/pv/tl/pl` in whole degrees are
//! lossless for them.

use std::path::Path;

use tt_core::Direction;

use crate::SynthError;

/// Directions on θ rings: `rings` lists (θ in degrees, count); each ring's directions start at φ = 0 and are
/// evenly spaced (count 1 means the pole).
fn rings(rings: &[(u32, u32)]) -> Vec<Direction> {
    let mut out = Vec::new();
    for &(theta, count) in rings {
        for k in 0..count {
            let phi = f64::from(k * 360 / count.max(1));
            // The angles are constants below 90°, so `new_unchecked` cannot produce an out-of-range direction.
            out.push(Direction::new_unchecked(f64::from(theta).to_radians(), phi.to_radians()));
        }
    }
    out
}

/// A grid like the paper's coins acquisition (37 views × 21 illuminations, §4):
///
/// - views: θ = 0° ×1, 15° ×6 (φ every 60°), 30° ×12 (every 30°), 50° ×18 (every 20°) — 37 directions;
/// - lights: θ = 0° ×1, 30° ×8 (every 45°), 60° ×12 (every 30°) — 21 directions.
///
/// Each ring starts at φ = 0; all angles are whole degrees.
pub fn paper_directions() -> (Vec<Direction>, Vec<Direction>) {
    (rings(&[(0, 1), (15, 6), (30, 12), (50, 18)]), rings(&[(0, 1), (30, 8), (60, 12)]))
}

/// The 81 directions of the Bonn BTF database (UBO2003), used for both views and lights: θ = 0°, 15°, 30°, 45°,
/// 60°, 75° with 1, 6, 12, 18, 20, 24 directions (φ every 60°, 30°, 20°, 18°, 15°), each ring starting at φ = 0.
pub fn bonn_directions() -> Vec<Direction> {
    rings(&[(0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75, 24)])
}

/// Reads a custom direction list: one direction per line, `view θ φ` or `light θ φ` (degrees, θ in [0, 90),
/// separated by spaces, tabs or commas), `both θ φ` for a direction used in both sets; `#` starts a comment, blank
/// lines are ignored. Returns (views, lights), each in file order; both must be non-empty.
///
/// ```text
/// # a tiny grid
/// view 0 0
/// view 30 90
/// light 45 0
/// both 60 180
/// ```
///
/// Fractional angles are accepted; file names written for them round to whole degrees, so only the manifest
/// (always written by default) keeps them exact.
pub fn read_direction_file(path: &Path) -> Result<(Vec<Direction>, Vec<Direction>), SynthError> {
    let text = std::fs::read_to_string(path).map_err(|e| SynthError::Io {
        path: path.to_path_buf(),
        what: "reading the direction file",
        source: e,
    })?;
    parse_directions(&text, path)
}

pub(crate) fn parse_directions(text: &str, path: &Path) -> Result<(Vec<Direction>, Vec<Direction>), SynthError> {
    let err = |line: usize, detail: String| SynthError::DirectionFile { path: path.to_path_buf(), line, detail };
    let (mut views, mut lights) = (Vec::new(), Vec::new());
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let fields: Vec<&str> = body.split(|c: char| c.is_whitespace() || c == ',').filter(|f| !f.is_empty()).collect();
        let [kind, theta, phi] = fields.as_slice() else {
            return Err(err(
                line,
                format!("expected `view|light|both θ φ`, found {} fields in {body:?}", fields.len()),
            ));
        };
        let num = |s: &str, what: &str| -> Result<f64, SynthError> {
            s.parse::<f64>().map_err(|_| err(line, format!("{what} {s:?} is not a number")))
        };
        let (t, p) = (num(theta, "θ")?, num(phi, "φ")?);
        let d = Direction::from_degrees(t, p).map_err(|e| err(line, e.to_string()))?;
        match kind.to_ascii_lowercase().as_str() {
            "view" | "v" => views.push(d),
            "light" | "l" => lights.push(d),
            "both" => {
                views.push(d);
                lights.push(d);
            }
            other => return Err(err(line, format!("unknown kind {other:?} (expected view, light or both)"))),
        }
    }
    if views.is_empty() || lights.is_empty() {
        return Err(err(
            0,
            format!("the file lists {} views and {} lights; both sets need at least one", views.len(), lights.len()),
        ));
    }
    Ok((views, lights))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_integer_deg(d: &Direction) -> bool {
        let (t, p) = (d.theta_deg(), d.phi_deg());
        (t - t.round()).abs() < 1e-9 && (p - p.round()).abs() < 1e-9
    }

    #[test]
    fn grids_have_the_documented_sizes_and_integer_angles() {
        let (v, l) = paper_directions();
        assert_eq!((v.len(), l.len()), (37, 21));
        let b = bonn_directions();
        assert_eq!(b.len(), 81);
        for d in v.iter().chain(&l).chain(&b) {
            assert!(is_integer_deg(d), "{d:?}");
            assert!(d.theta < std::f64::consts::FRAC_PI_2);
        }
        // All distinct.
        for set in [&v, &l, &b] {
            for (i, a) in set.iter().enumerate() {
                for c in &set[i + 1..] {
                    assert!(a.angle_to(*c) > 0.1, "{a:?} {c:?}");
                }
            }
        }
        let ring75 = b.iter().filter(|d| (d.theta_deg() - 75.0).abs() < 1e-9).count();
        assert_eq!(ring75, 24);
    }

    #[test]
    fn parses_files_and_reports_line_numbers() {
        let p = Path::new("dirs.txt");
        let (v, l) = parse_directions("# c\nview 0 0\n\nlight 45, 90 # x\nboth 30.5 -10\n", p).unwrap();
        assert_eq!((v.len(), l.len()), (2, 2));
        assert!((l[0].phi_deg() - 90.0).abs() < 1e-9 && (v[1].theta_deg() - 30.5).abs() < 1e-9);
        assert!((v[1].phi_deg() - 350.0).abs() < 1e-9);
        for (text, line, needle) in [
            ("view 0 0\nlight 95 0\n", 2, "θ"),
            ("view 0 0\nlight x 0\n", 2, "not a number"),
            ("view 0 0\n\nlamp 1 0\n", 3, "unknown kind"),
            ("view 0\n", 1, "fields"),
            ("view 0 0\n", 0, "lights"),
        ] {
            let e = parse_directions(text, p).unwrap_err();
            match &e {
                SynthError::DirectionFile { line: got, detail, .. } => {
                    assert_eq!(*got, line, "{text:?}: {e}");
                    assert!(detail.contains(needle), "{text:?}: {e}");
                }
                other => panic!("{other}"),
            }
            assert!(e.to_string().contains("dirs.txt"));
        }
        assert!(matches!(read_direction_file(Path::new("/nonexistent/d.txt")), Err(SynthError::Io { .. })));
    }
}
