//! The stages of a fit as its progress display and its model file see them.

use std::time::Instant;

use tt_core::fit::FitStage;

use super::job::FitJob;
use crate::error::Result;
use crate::progress::Progress;

/// The progress message for a fit stage.
pub(crate) fn stage_message(s: FitStage) -> String {
    match s {
        FitStage::NModeSvd => "HOOI".to_string(),
        FitStage::Truncated { iterations, .. } => format!("basis (after {iterations} HOOI sweeps)"),
        FitStage::Basis => "saving".to_string(),
    }
}

/// The `x.fit_seconds` entry (the seconds since `start`) when `job.record_time` asks for it, else none.
pub(crate) fn fit_seconds(job: &FitJob, start: Instant) -> Vec<(String, String)> {
    if job.record_time {
        vec![("fit_seconds".into(), format!("{:.3}", start.elapsed().as_secs_f64()))]
    } else {
        Vec::new()
    }
}

/// A stage's result, with the progress display ended first when it failed.
pub(crate) fn ended<T>(progress: &dyn Progress, r: tt_core::Result<T>) -> Result<T> {
    r.map_err(|e| {
        progress.end();
        e.into()
    })
}
