//! Table 1/2-style error statistics of final TCP errors, printed in millimetres beside the
//! paper's numbers. (The full polars-based reports arrive with the harness issue; this module is
//! the statistics they share.)

use serde::Serialize;

/// Statistics of the final error over a set of episodes. Inputs in m, fields in mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Episodes.
    pub n: usize,
    /// Mean of e = ‖p_T − g‖ (mm).
    pub mean_mm: f64,
    /// Sample standard deviation of e (mm).
    pub std_mm: f64,
    /// Largest e (mm).
    pub max_mm: f64,
    /// Mean and std of |Δx|, |Δy|, |Δz| (mm).
    pub axis_mm: [(f64, f64); 3],
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

impl ErrorStats {
    /// From per-episode final offsets `p_T − g` (m). `None` for an empty set.
    pub fn from_offsets(d: &[[f64; 3]]) -> Option<Self> {
        if d.is_empty() {
            return None;
        }
        let e: Vec<f64> = d
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() * 1e3)
            .collect();
        let (mean_mm, std_mm) = mean_std(&e);
        let axis_mm = [0, 1, 2].map(|i| {
            let a: Vec<f64> = d.iter().map(|v| v[i].abs() * 1e3).collect();
            mean_std(&a)
        });
        Some(Self {
            n: d.len(),
            mean_mm,
            std_mm,
            max_mm: e.iter().cloned().fold(0.0, f64::max),
            axis_mm,
        })
    }
}

/// The paper's Table 1 (simulation, two agents, 50 episodes).
pub const PAPER_TABLE1: ErrorStats = ErrorStats {
    n: 50,
    mean_mm: 3.84,
    std_mm: 1.83,
    max_mm: 8.39,
    axis_mm: [(1.67, 1.32), (2.58, 1.73), (1.43, 1.12)],
};

/// One row of a printed table.
pub struct Row {
    /// Row label.
    pub label: String,
    /// Statistics.
    pub stats: ErrorStats,
    /// Extra columns: success rate, collisions.
    pub success: Option<f64>,
    /// Episodes with contact.
    pub collisions: Option<usize>,
}

/// Formats rows as a Markdown table, the paper's Table 1 first.
pub fn markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| controller | n | e mean ± σ (mm) | max e (mm) | \\|ex\\| (mm) | \\|ey\\| (mm) | \\|ez\\| (mm) | success e<10 mm | collisions |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let line = |label: &str, st: &ErrorStats, succ: Option<f64>, col: Option<usize>| {
        format!(
            "| {label} | {} | {:.2} ± {:.2} | {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.2} ± {:.2} | {} | {} |\n",
            st.n,
            st.mean_mm,
            st.std_mm,
            st.max_mm,
            st.axis_mm[0].0,
            st.axis_mm[0].1,
            st.axis_mm[1].0,
            st.axis_mm[1].1,
            st.axis_mm[2].0,
            st.axis_mm[2].1,
            succ.map_or("–".to_string(), |v| format!("{:.0} %", v * 100.0)),
            col.map_or("0 (reported)".to_string(), |v| v.to_string()),
        )
    };
    s.push_str(&line(
        "paper Table 1 (two agents, sim)",
        &PAPER_TABLE1,
        None,
        None,
    ));
    for r in rows {
        s.push_str(&line(&r.label, &r.stats, r.success, r.collisions));
    }
    s
}
