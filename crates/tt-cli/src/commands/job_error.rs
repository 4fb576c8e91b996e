//! A job's error as the command line tells it: rank errors in terms of their flags.

use tt_report::{ReportError, ILLUM};

/// The flag that sets a mode's rank.
fn rank_flag(mode: &str) -> String {
    match mode {
        ILLUM => "--illum-rank".to_string(),
        m => format!("--{m}-rank"),
    }
}

/// A job's error, with a rank error told in terms of its flag (`rank 22 is larger than … (--illum-rank 22)`).
pub fn job_error(e: ReportError) -> anyhow::Error {
    match e {
        // A joint mode (PCA) has one basis count, --basis.
        ReportError::RankZero { mode } if mode.contains(tt_core::mode::JOINT_SEPARATOR) => {
            anyhow::anyhow!("the basis count must be at least 1 (--basis 0)")
        }
        ReportError::RankTooLarge { mode, rank, limit } if mode.contains(tt_core::mode::JOINT_SEPARATOR) => {
            anyhow::anyhow!("basis count {rank} is larger than {limit} (--basis {rank})")
        }
        ReportError::RankZero { mode } => anyhow::anyhow!("rank must be at least 1 ({} 0)", rank_flag(&mode)),
        ReportError::RankTooLarge { mode, rank, limit } => {
            anyhow::anyhow!("rank {rank} is larger than {limit} ({} {rank})", rank_flag(&mode))
        }
        e => e.into(),
    }
}

#[cfg(test)]
mod tests {
    use tt_report::VIEW;

    use super::*;

    #[test]
    fn rank_errors_name_their_flag() {
        let e = job_error(ReportError::RankTooLarge {
            mode: VIEW.into(),
            rank: 10,
            limit: "the model's view rank 9".into(),
        });
        assert_eq!(e.to_string(), "rank 10 is larger than the model's view rank 9 (--view-rank 10)");
        let e = job_error(ReportError::RankZero { mode: ILLUM.into() });
        assert_eq!(e.to_string(), "rank must be at least 1 (--illum-rank 0)");
    }
}
