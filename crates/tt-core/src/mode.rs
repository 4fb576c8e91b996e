//! Factor modes by name: the names of a BTF's two modes, and ranks keyed by mode name.
//!
//! The order of the factor modes in a data tensor or a model is a storage detail (a model file may hold them as
//! `[view, illum]`, and the renderer accepts it), so the public fitting and compression entry points take their
//! ranks by name ([`Ranks`]) and resolve them against the names of the modes they are given. The positional
//! vectors of [`crate::hooi`] and [`crate::basis`] stay the internal form.
//!
//! ```
//! use tt_core::mode::{Ranks, ILLUM, VIEW};
//! let ranks = Ranks::new().with(VIEW, 9).with(ILLUM, 5);
//! // Resolved against modes stored as [illum, view] of sizes 21 and 37…
//! assert_eq!(ranks.resolve(&[ILLUM, VIEW], &[21, 37]).unwrap(), vec![5, 9]);
//! // …and against the same modes stored the other way round.
//! assert_eq!(ranks.resolve(&[VIEW, ILLUM], &[37, 21]).unwrap(), vec![9, 5]);
//! // A mode left out keeps its full size.
//! assert_eq!(Ranks::new().with(VIEW, 9).resolve(&[ILLUM, VIEW], &[21, 37]).unwrap(), vec![21, 9]);
//! ```

use crate::error::{Result, TtError};

/// The illumination mode of a BTF: its rows are the sampled **light** directions (from the surface to the light),
/// and its mode matrix is Û_illum (paper §3).
pub const ILLUM: &str = "illum";

/// The view mode of a BTF: its rows are the sampled **view** directions (from the surface to the camera), and its
/// mode matrix is Û_view (paper §3).
pub const VIEW: &str = "view";

/// Separates the merged modes' names in a joint mode's name: `illum*view` ([`joint_name`]).
pub const JOINT_SEPARATOR: char = '*';

/// The name of the joint mode merging the modes `names` (in data-tensor order): their names joined by
/// [`JOINT_SEPARATOR`].
///
/// ```
/// use tt_core::mode::{joint_name, ILLUM, VIEW};
/// assert_eq!(joint_name(&[ILLUM, VIEW]), "illum*view");
/// ```
pub fn joint_name<S: AsRef<str>>(names: &[S]) -> String {
    names.iter().map(|n| n.as_ref()).collect::<Vec<_>>().join(&JOINT_SEPARATOR.to_string())
}

/// Per-mode ranks R_n keyed by mode name, in the order given. Modes not named keep their full size (no
/// truncation). Resolving checks the names: an unknown or repeated name is a typed error, never a silent
/// positional match.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Ranks {
    pairs: Vec<(String, usize)>,
}

impl Ranks {
    /// No rank given: every mode at full rank.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds the rank of the mode `name` (builder style). Repeating a name is reported by [`Ranks::resolve`].
    pub fn with(mut self, name: impl Into<String>, rank: usize) -> Self {
        self.pairs.push((name.into(), rank));
        self
    }

    /// The `(mode name, rank)` pairs, in the order given.
    pub fn pairs(&self) -> &[(String, usize)] {
        &self.pairs
    }

    /// The rank given for `name` (the first one, if it was given twice).
    pub fn get(&self, name: &str) -> Option<usize> {
        self.pairs.iter().find(|(n, _)| n == name).map(|&(_, r)| r)
    }

    /// True when no rank is given.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The positional ranks for modes named `names` (in storage order) of sizes `dims`: the rank given for each
    /// mode, or its size when none is. Errors with [`TtError::UnknownMode`] for a name that is not one of `names`,
    /// [`TtError::DuplicateMode`] for a name given twice (here or in `names`), and [`TtError::Rank`] (naming the
    /// mode) for a rank of 0 or above the mode's size.
    pub fn resolve<S: AsRef<str>>(&self, names: &[S], dims: &[usize]) -> Result<Vec<usize>> {
        if names.len() != dims.len() {
            return Err(TtError::Shape {
                arg: "modes",
                detail: format!("{} mode names for {} factor modes", names.len(), dims.len()),
            });
        }
        check_names(names)?;
        let mut ranks = dims.to_vec();
        let mut seen: Vec<&str> = Vec::with_capacity(self.pairs.len());
        for (name, r) in &self.pairs {
            if seen.contains(&name.as_str()) {
                return Err(TtError::DuplicateMode { name: name.clone() });
            }
            seen.push(name);
            let n = names.iter().position(|m| m.as_ref() == name).ok_or_else(|| TtError::UnknownMode {
                name: name.clone(),
                known: names.iter().map(|m| m.as_ref().to_string()).collect(),
            })?;
            ranks[n] = *r;
        }
        for (n, (&r, &d)) in ranks.iter().zip(dims).enumerate() {
            if r == 0 || r > d {
                return Err(TtError::Rank { mode: n, name: names[n].as_ref().to_string(), rank: r, max: d });
            }
        }
        Ok(ranks)
    }
}

impl<S: Into<String>> FromIterator<(S, usize)> for Ranks {
    fn from_iter<I: IntoIterator<Item = (S, usize)>>(iter: I) -> Self {
        Self { pairs: iter.into_iter().map(|(n, r)| (n.into(), r)).collect() }
    }
}

impl<S: Into<String>, const N: usize> From<[(S, usize); N]> for Ranks {
    fn from(pairs: [(S, usize); N]) -> Self {
        pairs.into_iter().collect()
    }
}

/// Errors with [`TtError::DuplicateMode`] when two modes share a name, and [`TtError::Invalid`] for an empty name.
pub fn check_names<S: AsRef<str>>(names: &[S]) -> Result<()> {
    for (k, name) in names.iter().enumerate() {
        let name = name.as_ref();
        if name.is_empty() {
            return Err(TtError::Invalid { arg: "modes", detail: format!("factor mode {k} has an empty name") });
        }
        if names[..k].iter().any(|m| m.as_ref() == name) {
            return Err(TtError::DuplicateMode { name: name.to_string() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_checked() {
        let r = Ranks::from([(ILLUM, 2), ("time", 3)]);
        match r.resolve(&[ILLUM, VIEW], &[4, 5]) {
            Err(TtError::UnknownMode { name, known }) => {
                assert_eq!(name, "time");
                assert_eq!(known, vec![ILLUM.to_string(), VIEW.to_string()]);
            }
            other => panic!("expected UnknownMode, got {other:?}"),
        }
        let r = Ranks::new().with(VIEW, 2).with(VIEW, 3);
        assert_eq!(r.resolve(&[ILLUM, VIEW], &[4, 5]), Err(TtError::DuplicateMode { name: VIEW.into() }));
        assert_eq!(Ranks::new().resolve(&[VIEW, VIEW], &[4, 5]), Err(TtError::DuplicateMode { name: VIEW.into() }));
        assert!(matches!(
            Ranks::from([(VIEW, 6)]).resolve(&[ILLUM, VIEW], &[4, 5]),
            Err(TtError::Rank { mode: 1, rank: 6, max: 5, ref name }) if name == VIEW
        ));
        assert!(matches!(Ranks::from([(ILLUM, 0)]).resolve(&[ILLUM, VIEW], &[4, 5]), Err(TtError::Rank { .. })));
        assert!(matches!(Ranks::new().resolve(&[ILLUM], &[4, 5]), Err(TtError::Shape { .. })));
        assert_eq!(Ranks::new().resolve(&[ILLUM, VIEW], &[4, 5]).unwrap(), vec![4, 5]);
    }
}
