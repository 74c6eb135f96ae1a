//! Learning curves per agent: episode reward and final TCP–goal distance against environment
//! steps, mean across seeds with a ±1 σ band (the paper chose its step budget where "the reward
//! reaches a plateau").

use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::BTreeMap;

use super::{
    draw_legend, err, padded, Chart, Plot, CAPTION_PX, FONT, LABEL_PX, OKABE_ITO, TITLE_PX,
};
use crate::report::read::{CurvePoint, TrainCurves};

/// Mean and σ across seeds at each logged step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Band {
    /// (step, mean, σ).
    pub points: Vec<(f64, f64, f64)>,
}

impl Band {
    /// Aggregates `f` of the curves selected by `pick` across seeds, step by step.
    pub fn across(
        seeds: &[TrainCurves],
        pick: impl Fn(&TrainCurves) -> &[CurvePoint],
        f: impl Fn(&CurvePoint) -> f64,
    ) -> Self {
        let mut at: BTreeMap<i64, Vec<f64>> = BTreeMap::new();
        for s in seeds {
            for p in pick(s) {
                at.entry(p.step.round() as i64).or_default().push(f(p));
            }
        }
        let points = at
            .into_iter()
            .map(|(step, v)| {
                let (m, sd) = crate::stats::mean_std(&v);
                (step as f64, m, sd)
            })
            .collect();
        Band { points }
    }
}

/// One agent's curves.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentCurves {
    /// Agent name.
    pub agent: String,
    /// Seeds aggregated.
    pub seeds: usize,
    /// Training episodes: reward.
    pub train_reward: Band,
    /// Training episodes: final distance (mm).
    pub train_distance_mm: Band,
    /// Deterministic evaluations: reward.
    pub eval_reward: Band,
    /// Deterministic evaluations: final distance (mm).
    pub eval_distance_mm: Band,
}

impl AgentCurves {
    /// Aggregates one agent's seeds.
    pub fn new(agent: &str, seeds: &[TrainCurves]) -> Self {
        Self {
            agent: agent.into(),
            seeds: seeds.len(),
            train_reward: Band::across(seeds, |s| &s.intervals, |p| p.episode_reward),
            train_distance_mm: Band::across(seeds, |s| &s.intervals, |p| p.final_distance_m * 1e3),
            eval_reward: Band::across(seeds, |s| &s.evals, |p| p.episode_reward),
            eval_distance_mm: Band::across(seeds, |s| &s.evals, |p| p.final_distance_m * 1e3),
        }
    }
}

/// The learning curves of the agents of one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvesFigure {
    /// Title.
    pub title: String,
    /// One row per agent.
    pub agents: Vec<AgentCurves>,
}

impl Plot for CurvesFigure {
    fn size(&self) -> (u32, u32) {
        (1400, 80 + 420 * self.agents.len().max(1) as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let panels = root.split_evenly((self.agents.len().max(1), 2));
        for (i, a) in self.agents.iter().enumerate() {
            let panel_specs = [
                (
                    "episode reward",
                    &a.train_reward,
                    &a.eval_reward,
                    "reward per episode",
                ),
                (
                    "final distance to the goal",
                    &a.train_distance_mm,
                    &a.eval_distance_mm,
                    "final distance (mm)",
                ),
            ];
            for (j, (what, train, eval, ydesc)) in panel_specs.iter().enumerate() {
                let title = format!(
                    "{}: {what} ({} seed{})",
                    a.agent,
                    a.seeds,
                    if a.seeds == 1 { "" } else { "s" }
                );
                let corner = if j == 0 {
                    SeriesLabelPosition::LowerRight
                } else {
                    SeriesLabelPosition::UpperRight
                };
                panel(&panels[i * 2 + j], &title, (train, eval), ydesc, corner)?;
            }
        }
        Ok(())
    }
}

/// One panel: a quantity's training and evaluation curves (mean ± σ over seeds) against
/// environment steps, the legend in `corner`.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    (train, eval): (&Band, &Band),
    ydesc: &str,
    corner: SeriesLabelPosition,
) -> Result<(), String> {
    let all = train.points.iter().chain(&eval.points);
    let xr = 0.0..all.clone().map(|p| p.0).fold(1.0, f64::max) * 1.02;
    let yr = padded(all.flat_map(|p| [p.1 - p.2, p.1 + p.2]), 1e-6);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, CAPTION_PX))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(75)
        .build_cartesian_2d(xr, yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc(ydesc)
        .x_label_formatter(&|v| format!("{:.0}k", v / 1e3))
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, LABEL_PX))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for (band, color, label, marker) in [
        (
            train,
            OKABE_ITO[3],
            "training episodes (mean ± σ over seeds)",
            false,
        ),
        (
            eval,
            OKABE_ITO[0],
            "deterministic evaluation (mean ± σ)",
            true,
        ),
    ] {
        if band.points.is_empty() {
            continue;
        }
        draw_band(&mut chart, band, color, label, marker)?;
    }
    draw_legend(&mut chart, corner)
}

/// One curve: its ±σ band, its mean line (on the legend as `label`), and dots at the points
/// when `marker`.
fn draw_band<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    band: &Band,
    color: RGBColor,
    label: &str,
    marker: bool,
) -> Result<(), String> {
    let upper = band.points.iter().map(|p| (p.0, p.1 + p.2));
    let lower = band.points.iter().rev().map(|p| (p.0, p.1 - p.2));
    chart
        .draw_series(std::iter::once(Polygon::new(
            upper.chain(lower).collect::<Vec<_>>(),
            color.mix(0.2).filled(),
        )))
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            band.points.iter().map(|p| (p.0, p.1)),
            color.stroke_width(2),
        ))
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], color.stroke_width(2)));
    if marker {
        chart
            .draw_series(
                band.points
                    .iter()
                    .map(|p| Circle::new((p.0, p.1), 4, color.filled())),
            )
            .map_err(err)?;
    }
    Ok(())
}
