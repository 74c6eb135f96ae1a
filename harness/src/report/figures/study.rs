//! A hyperparameter study (`harness tune`) as Optuna's dashboard shows it: the objective of
//! every trial in trial order with the best so far, and the objective against each parameter.
//! The figures take plain data (the caller reads the study's journal), so they know nothing of
//! the tuner.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{draw_legend, err, padded, Plot, CAPTION_PX, FONT, LABEL_PX, OKABE_ITO, TITLE_PX};

/// How a trial ended, as drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrialMark {
    /// Trained its full budget; its value is the objective.
    Complete,
    /// Stopped by the pruner; it has no objective (its recorded value is its last
    /// intermediate value, another scale), so it is marked below the objective's axis and shown
    /// by its intermediate values.
    Pruned,
}

/// One trial of a study figure.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialPoint {
    /// Trial number.
    pub number: usize,
    /// Its value.
    pub value: f64,
    /// How it ended.
    pub mark: TrialMark,
    /// Parameter values in the order of [`StudyFigure::params`], in their own units.
    pub params: Vec<f64>,
    /// Its intermediate values (training step, value), in step order.
    pub intermediate: Vec<(i64, f64)>,
}

/// A study's trials.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyFigure {
    /// Title.
    pub title: String,
    /// The objective's label (metric and controller).
    pub objective: String,
    /// Whether larger values are better.
    pub maximize: bool,
    /// Parameter names (their scenario paths) and whether each is searched on a log scale.
    pub params: Vec<(String, bool)>,
    /// Trials with a value.
    pub trials: Vec<TrialPoint>,
    /// What the intermediate values are (the pruner's metric), if any.
    pub intermediate: Option<String>,
}

/// Objective against trial number ([`StudyFigure::history`]).
pub struct History<'a>(&'a StudyFigure);
/// Objective against each parameter ([`StudyFigure::slices`]).
pub struct Slices<'a>(&'a StudyFigure);

impl StudyFigure {
    /// The history figure.
    pub fn history(&self) -> History<'_> {
        History(self)
    }

    /// The parameter slices figure.
    pub fn slices(&self) -> Slices<'_> {
        Slices(self)
    }

    /// The objective's axis: complete trials only (a pruned trial's value is on another scale).
    fn value_range(&self) -> std::ops::Range<f64> {
        padded(
            self.trials
                .iter()
                .filter(|t| t.mark == TrialMark::Complete)
                .map(|t| t.value),
            1e-3,
        )
    }
}

impl Plot for History<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let f = self.0;
        let root = root.titled(&f.title, (FONT, TITLE_PX)).map_err(err)?;
        let with_steps = f.trials.iter().any(|t| !t.intermediate.is_empty());
        let (left, right) = if with_steps {
            let (l, r) = root.split_horizontally(700);
            (l, Some(r))
        } else {
            (root.clone(), None)
        };
        history_values(f, &left)?;
        match right {
            Some(right) => history_steps(f, &right),
            None => Ok(()),
        }
    }
}

/// The objective of each trial against its number, with the best so far.
fn history_values<DB: DrawingBackend>(
    f: &StudyFigure,
    left: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let n = f.trials.iter().map(|t| t.number).max().unwrap_or(0) as f64;
    let yr = f.value_range();
    let floor = yr.start;
    let mut chart = ChartBuilder::on(left)
        .caption(
            "objective per trial, and the best so far",
            (FONT, CAPTION_PX),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(-0.5..n + 0.5, yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("trial")
        .y_desc(f.objective.as_str())
        .x_label_formatter(&|x| format!("{x:.0}"))
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, LABEL_PX))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    let (done, pruned) = (OKABE_ITO[3], OKABE_ITO[4]);
    let complete: Vec<&TrialPoint> = f
        .trials
        .iter()
        .filter(|t| t.mark == TrialMark::Complete)
        .collect();
    let mut best = Vec::new();
    for t in &complete {
        let b = match best.last() {
            Some(&(_, b)) if (f.maximize && b >= t.value) || (!f.maximize && b <= t.value) => b,
            _ => t.value,
        };
        best.push((t.number as f64, b));
    }
    if let Some(&(_, b)) = best.last() {
        best.push((n + 0.5, b));
    }
    chart
        .draw_series(LineSeries::new(best, BLACK.stroke_width(2)))
        .map_err(err)?
        .label("best complete trial so far")
        .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(
            complete
                .iter()
                .map(|t| Circle::new((t.number as f64, t.value), 5, done.filled())),
        )
        .map_err(err)?
        .label("complete")
        .legend(move |(x, y)| Circle::new((x, y), 5, done.filled()));
    if f.trials.iter().any(|t| t.mark == TrialMark::Pruned) {
        chart
            .draw_series(
                f.trials
                    .iter()
                    .filter(|t| t.mark == TrialMark::Pruned)
                    .map(|t| Cross::new((t.number as f64, floor), 6, pruned.stroke_width(2))),
            )
            .map_err(err)?
            .label("pruned (no objective)")
            .legend(move |(x, y)| Cross::new((x, y), 6, pruned.stroke_width(2)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight)
}

/// The intermediate values each trial reported during training, the pruner's input.
fn history_steps<DB: DrawingBackend>(
    f: &StudyFigure,
    right: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let (done, pruned) = (OKABE_ITO[3], OKABE_ITO[4]);
    let steps = f
        .trials
        .iter()
        .flat_map(|t| t.intermediate.iter().map(|p| p.0 as f64));
    let vals = f
        .trials
        .iter()
        .flat_map(|t| t.intermediate.iter().map(|p| p.1));
    let mut chart = ChartBuilder::on(right)
        .caption(
            "intermediate values during training (the pruner's input)",
            (FONT, CAPTION_PX),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(padded(steps, 1.0), padded(vals, 1e-3))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("training step")
        .y_desc(f.intermediate.as_deref().unwrap_or("intermediate value"))
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, LABEL_PX))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    for mark in [TrialMark::Pruned, TrialMark::Complete] {
        let color = if mark == TrialMark::Complete {
            done
        } else {
            pruned
        };
        for t in f.trials.iter().filter(|t| t.mark == mark) {
            let pts: Vec<(f64, f64)> = t.intermediate.iter().map(|&(s, v)| (s as f64, v)).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.mix(0.8).stroke_width(2)))
                .map_err(err)?;
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(err)?;
        }
    }
    Ok(())
}

impl Plot for Slices<'_> {
    fn size(&self) -> (u32, u32) {
        let rows = self.0.params.len().div_ceil(3).max(1) as u32;
        (1400, 60 + 380 * rows)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let f = self.0;
        let root = root.titled(&f.title, (FONT, TITLE_PX)).map_err(err)?;
        let rows = f.params.len().div_ceil(3).max(1);
        let panels = root.split_evenly((rows, 3));
        let complete: Vec<&TrialPoint> = f
            .trials
            .iter()
            .filter(|t| t.mark == TrialMark::Complete)
            .collect();
        let color = OKABE_ITO[3];
        for (i, ((name, log), panel)) in f.params.iter().zip(panels.iter()).enumerate() {
            let x = |t: &TrialPoint| {
                let v = t.params.get(i).copied().unwrap_or(f64::NAN);
                if *log {
                    v.log10()
                } else {
                    v
                }
            };
            let short = name.rsplit('.').take(2).collect::<Vec<_>>();
            let short = short.into_iter().rev().collect::<Vec<_>>().join(".");
            let desc = if *log {
                format!("log10 {short}")
            } else {
                short.clone()
            };
            let mut chart = ChartBuilder::on(panel)
                .caption(&short, (FONT, CAPTION_PX))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(padded(complete.iter().map(|t| x(t)), 1e-6), f.value_range())
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(desc.as_str())
                .y_desc(if i % 3 == 0 { f.objective.as_str() } else { "" })
                .x_labels(5)
                .label_style((FONT, LABEL_PX))
                .axis_desc_style((FONT, LABEL_PX))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(err)?;
            chart
                .draw_series(
                    complete
                        .iter()
                        .filter(|t| x(t).is_finite())
                        .map(|t| Circle::new((x(t), t.value), 4, color.filled())),
                )
                .map_err(err)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slices_figure_grows_a_row_per_three_parameters() {
        let f = |n: usize| StudyFigure {
            title: "t".into(),
            objective: "o".into(),
            maximize: true,
            params: (0..n).map(|i| (format!("p{i}"), i % 2 == 0)).collect(),
            trials: vec![],
            intermediate: None,
        };
        assert_eq!(f(3).slices().size().1, 440);
        assert_eq!(f(7).slices().size().1, 60 + 3 * 380);
    }
}
