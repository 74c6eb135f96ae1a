//! `harness check`: a run's statistics against a baseline's, under the regression rules the
//! run's job records carry.

use serde::Serialize;
use std::path::Path;

use super::{stats::summarize, ReportError};
use crate::results::record::{Direction, RegressRule};
use crate::results::summary::{read_summary, GroupKey, GroupStats};

/// One line of a check.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    /// Group.
    pub key: GroupKey,
    /// `metric.stat`.
    pub metric: String,
    /// Baseline value.
    pub baseline: f64,
    /// Current value.
    pub now: f64,
    /// Allowed change in the bad direction.
    pub allowed: f64,
    /// Passed.
    pub ok: bool,
}

/// The statistic a rule's (metric, stat) names, where the group has it.
pub fn value(g: &GroupStats, metric: &str, stat: &str) -> Option<f64> {
    Some(match (metric, stat) {
        ("e_mm", "mean") => g.e_mean_mm,
        ("e_mm", "std") => g.e_std_mm,
        ("e_mm", "max") => g.e_max_mm,
        ("ex_mm", "mean") => g.ex_mean_mm,
        ("ey_mm", "mean") => g.ey_mean_mm,
        ("ez_mm", "mean") => g.ez_mean_mm,
        ("ex_mm", "std") => g.ex_std_mm,
        ("ey_mm", "std") => g.ey_std_mm,
        ("ez_mm", "std") => g.ez_std_mm,
        ("success", "mean") => g.success_rate?,
        ("reached", "mean") => g.reached_rate,
        ("collision", "mean") => g.collision_rate,
        ("min_clearance_mm", "min") => g.min_clearance_mm?,
        _ => return None,
    })
}

/// Compares a run with a baseline under the `[[regress]]` rules its job records hold; a run
/// without rules is an error (nothing would be checked).
pub fn check_run(run_dir: &Path, baseline_dir: &Path) -> Result<Vec<Verdict>, String> {
    let rules = crate::results::record::rules_of_run(run_dir)
        .map_err(|e| format!("reading the job records of {}: {e}", run_dir.display()))?;
    if rules.is_empty() {
        return Err(format!(
            "{}: no [[regress]] rules in the run's job records",
            run_dir.display()
        ));
    }
    check(run_dir, baseline_dir, &rules).map_err(|e| e.to_string())
}

/// Compares a run with a baseline under the given rules (each rule applies to every group of
/// its controller). Groups missing from the baseline fail.
pub fn check(
    run_dir: &Path,
    baseline_dir: &Path,
    rules: &[RegressRule],
) -> Result<Vec<Verdict>, ReportError> {
    let now = summarize(run_dir)?;
    let base = read_summary(&baseline_dir.join("summary.json"))?;
    let mut out = Vec::new();
    for r in rules {
        for g in now.iter().filter(|g| g.key.controller == r.controller) {
            let metric = format!("{}.{}", r.metric, r.stat);
            let Some(v) = value(g, &r.metric, &r.stat) else {
                continue;
            };
            let b = base
                .iter()
                .find(|b| b.key == g.key)
                .and_then(|b| value(b, &r.metric, &r.stat));
            let Some(bv) = b else {
                out.push(Verdict {
                    key: g.key.clone(),
                    metric,
                    baseline: f64::NAN,
                    now: v,
                    allowed: 0.0,
                    ok: false,
                });
                continue;
            };
            let allowed = r.tolerance.abs + r.tolerance.rel * bv.abs();
            let worse = match r.direction {
                Direction::LowerIsBetter => v - bv,
                Direction::HigherIsBetter => bv - v,
            };
            out.push(Verdict {
                key: g.key.clone(),
                metric,
                baseline: bv,
                now: v,
                allowed,
                ok: worse <= allowed || (v.is_nan() && bv.is_nan()),
            });
        }
    }
    Ok(out)
}
