//! Ranks by mode name: a request checked against the modes' sizes.

use tt_core::Ranks;

use crate::error::{ReportError, Result};
use crate::{ILLUM, VIEW};

/// Per-mode ranks in `modes`' order: the rank `requested` names for a mode, else `full[k]`; each at least 1 and at
/// most `full[k]`, which `limit(mode, max)` describes in errors.
pub fn ranks_by_name(
    modes: &[&str],
    full: &[usize],
    requested: &[(String, usize)],
    limit: impl Fn(&str, usize) -> String,
) -> Result<Vec<usize>> {
    for (name, _) in requested {
        if !modes.contains(&name.as_str()) {
            return Err(ReportError::UnknownMode { mode: name.clone(), modes: modes.join(", ") });
        }
    }
    modes
        .iter()
        .zip(full)
        .map(|(&mode, &max)| match requested.iter().find(|(n, _)| n == mode).map(|&(_, r)| r) {
            None => Ok(max),
            Some(0) => Err(ReportError::RankZero { mode: mode.to_string() }),
            Some(r) if r > max => {
                Err(ReportError::RankTooLarge { mode: mode.to_string(), rank: r, limit: limit(mode, max) })
            }
            Some(r) => Ok(r),
        })
        .collect()
}

/// The ranks a fit of data with factor modes `names` (sizes `dims`) asks for: `requested` checked by
/// [`ranks_by_name`], a mode not named at full rank; errors name the data's directions.
pub(crate) fn data_ranks(names: &[&str], dims: &[usize], requested: &[(String, usize)]) -> Result<Ranks> {
    let ranks =
        ranks_by_name(names, dims, requested, |mode, max| format!("the {max} {} of the data", directions_word(mode)))?;
    Ok(names.iter().zip(ranks).map(|(&n, r)| (n, r)).collect())
}

/// "light directions" / "view directions" / "`mode` directions".
fn directions_word(mode: &str) -> String {
    match mode {
        ILLUM => "light directions".to_string(),
        VIEW => "view directions".to_string(),
        m => format!("{m} directions"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_matched_by_name_not_position() {
        let limit = |m: &str, max: usize| format!("{m} {max}");
        let req = vec![(ILLUM.to_string(), 4)];
        // The same request against the two stored orders.
        assert_eq!(ranks_by_name(&[ILLUM, VIEW], &[21, 37], &req, limit).unwrap(), vec![4, 37]);
        assert_eq!(ranks_by_name(&[VIEW, ILLUM], &[37, 21], &req, limit).unwrap(), vec![37, 4]);
        let e = ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[(VIEW.into(), 38)], limit).unwrap_err();
        assert!(matches!(e, ReportError::RankTooLarge { ref mode, rank: 38, .. } if mode == VIEW), "{e}");
        let e = ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[(ILLUM.into(), 0)], limit).unwrap_err();
        assert!(matches!(e, ReportError::RankZero { .. }), "{e}");
        assert!(ranks_by_name(&[ILLUM, VIEW], &[21, 37], &[("time".into(), 1)], limit).is_err());
    }
}
