//! Error distributions (one horizontal box per group) and, for sweeps, metrics against each
//! swept numeric parameter.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{err, padded, Chart, Plot, CAPTION_PX, FONT, LABEL_PX, OKABE_ITO, TITLE_PX};

/// One box: label, colour index and the final errors (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxGroup {
    /// Row label.
    pub label: String,
    /// Palette index (by controller).
    pub color: usize,
    /// Final errors e (mm).
    pub e_mm: Vec<f64>,
}

/// Box plot of e per group, on a log axis (errors span 0.1 mm to metres).
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorBoxFigure {
    /// Title.
    pub title: String,
    /// Groups, drawn top to bottom.
    pub groups: Vec<BoxGroup>,
}

/// Smallest e drawn (mm): the log axis needs a floor.
pub const E_FLOOR_MM: f64 = 0.05;

/// Box statistics of `v`: (q1, median, q3, low whisker, high whisker, outliers); whiskers at the
/// most extreme values within 1.5 IQR of the box (Tukey).
pub fn box_stats(v: &[f64]) -> (f64, f64, f64, f64, f64, Vec<f64>) {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    let (q1, med, q3) = (
        crate::stats::quantile(&s, 0.25),
        crate::stats::quantile(&s, 0.5),
        crate::stats::quantile(&s, 0.75),
    );
    let iqr = q3 - q1;
    let (lo_f, hi_f) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
    let lo = s.iter().copied().find(|&x| x >= lo_f).unwrap_or(q1);
    let hi = s.iter().rev().copied().find(|&x| x <= hi_f).unwrap_or(q3);
    let out = s
        .iter()
        .copied()
        .filter(|&x| x < lo_f || x > hi_f)
        .collect();
    (q1, med, q3, lo, hi, out)
}

fn log_label(v: &f64) -> String {
    let x = 10f64.powf(*v);
    if x >= 10.0 {
        format!("{x:.0}")
    } else if x >= 1.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.2}")
    }
}

impl ErrorBoxFigure {
    /// Width of the row-label column (px): the longest label at ~0.55 em per character, so
    /// long cell labels are not cut at the left edge.
    fn label_area_px(&self) -> u32 {
        super::label_area_px(self.groups.iter().map(|g| g.label.as_str()), 200)
    }
}

impl Plot for ErrorBoxFigure {
    fn size(&self) -> (u32, u32) {
        (
            self.label_area_px() + 780,
            150 + 44 * self.groups.len().max(1) as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let n = self.groups.len().max(1);
        let max = self
            .groups
            .iter()
            .flat_map(|g| g.e_mm.iter().copied())
            .fold(1.0, f64::max);
        let xr = E_FLOOR_MM.log10()..(max * 1.5).log10();
        let labels: Vec<String> = self.groups.iter().map(|g| g.label.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "final error e per group (box: quartiles; whiskers: 1.5 IQR; dots: outliers)",
                (FONT, CAPTION_PX),
            )
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(self.label_area_px())
            .build_cartesian_2d(xr, -0.5..(n as f64 - 0.5))
            .map_err(err)?;
        let row_label = |v: &f64| super::row_label(&labels, *v);
        chart
            .configure_mesh()
            .x_desc(format!(
                "final error e (mm, log scale; below {E_FLOOR_MM} mm drawn at {E_FLOOR_MM})"
            ))
            .y_labels(n)
            .y_label_formatter(&row_label)
            .x_label_formatter(&log_label)
            .x_labels(((max * 1.5).log10() - E_FLOOR_MM.log10()).ceil() as usize + 1)
            .label_style((FONT, LABEL_PX))
            .axis_desc_style((FONT, LABEL_PX))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(err)?;
        for (i, g) in self.groups.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            draw_box(&mut chart, g, y)?;
        }
        Ok(())
    }
}

/// One point of a sweep figure: (parameter value, mean e (mm), 95 % CI (mm), collision rate).
pub type SweepPoint = (f64, f64, (f64, f64), f64);

/// One series of a sweep figure.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSeries {
    /// Legend label.
    pub label: String,
    /// Points sorted by parameter value.
    pub points: Vec<SweepPoint>,
}

/// Metrics against one swept parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepFigure {
    /// Title.
    pub title: String,
    /// The parameter (its scenario path).
    pub parameter: String,
    /// Series (at most eight are drawn, one per palette colour).
    pub series: Vec<SweepSeries>,
}

impl Plot for SweepFigure {
    fn size(&self) -> (u32, u32) {
        (1400 + LEGEND_PX, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let (w, _) = root.dim_in_pixel();
        // The legend has a column of its own, beside the panels, so it never covers a point.
        let (plots, legend) = root.split_horizontally(w.saturating_sub(LEGEND_PX));
        let panels = plots.split_evenly((1, 2));
        let series: Vec<&SweepSeries> = self.series.iter().take(OKABE_ITO.len()).collect();
        sweep_legend(&legend, &series)?;
        let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
        let xr = padded(xs, 1e-9);
        for (j, panel) in panels.iter().enumerate() {
            self.sweep_panel(panel, j, &series, xr.clone())?;
        }
        Ok(())
    }
}

/// The box of group `g` at height `y`: quartiles, median, whiskers at 1.5 IQR, outliers.
fn draw_box<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    g: &BoxGroup,
    y: f64,
) -> Result<(), String> {
    let color = OKABE_ITO[g.color % OKABE_ITO.len()];
    let lg = |v: f64| v.max(E_FLOOR_MM).log10();
    let (q1, med, q3, lo, hi, out) = box_stats(&g.e_mm);
    if !q1.is_finite() {
        return Ok(());
    }
    chart
        .draw_series([
            Rectangle::new(
                [(lg(q1), y - 0.3), (lg(q3), y + 0.3)],
                color.mix(0.5).filled(),
            ),
            Rectangle::new(
                [(lg(q1), y - 0.3), (lg(q3), y + 0.3)],
                BLACK.stroke_width(1),
            ),
        ])
        .map_err(err)?;
    chart
        .draw_series([
            PathElement::new(
                [(lg(med), y - 0.3), (lg(med), y + 0.3)],
                BLACK.stroke_width(3),
            ),
            PathElement::new([(lg(lo), y), (lg(q1), y)], BLACK.stroke_width(1)),
            PathElement::new([(lg(q3), y), (lg(hi), y)], BLACK.stroke_width(1)),
            PathElement::new(
                [(lg(lo), y - 0.15), (lg(lo), y + 0.15)],
                BLACK.stroke_width(1),
            ),
            PathElement::new(
                [(lg(hi), y - 0.15), (lg(hi), y + 0.15)],
                BLACK.stroke_width(1),
            ),
        ])
        .map_err(err)?;
    chart
        .draw_series(
            out.iter()
                .map(|&v| Circle::new((lg(v), y), 3, BLACK.filled())),
        )
        .map_err(err)?;
    Ok(())
}

/// The legend column of a sweep figure: one line per series.
fn sweep_legend<DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    series: &[&SweepSeries],
) -> Result<(), String> {
    for (k, s) in series.iter().enumerate() {
        let y = 60 + 28 * k as i32;
        let color = OKABE_ITO[k];
        legend
            .draw(&PathElement::new([(10, y), (40, y)], color.stroke_width(3)))
            .map_err(err)?;
        legend
            .draw(&Circle::new((25, y), 5, color.filled()))
            .map_err(err)?;
        legend
            .draw(&Text::new(
                s.label.clone(),
                (50, y - LABEL_PX as i32 / 2),
                (FONT, LABEL_PX),
            ))
            .map_err(err)?;
    }
    Ok(())
}

impl SweepFigure {
    /// Panel `j` (0: mean e with its 95 % CI; 1: collision rate) against the parameter.
    fn sweep_panel<DB: DrawingBackend>(
        &self,
        panel: &DrawingArea<DB, Shift>,
        j: usize,
        series: &[&SweepSeries],
        xr: std::ops::Range<f64>,
    ) -> Result<(), String> {
        let ys: Vec<f64> = series
            .iter()
            .flat_map(|s| s.points.iter())
            .flat_map(|p| {
                if j == 0 {
                    vec![p.2 .0, p.2 .1]
                } else {
                    vec![p.3 * 100.0]
                }
            })
            .collect();
        let yr = if j == 0 {
            padded(ys.iter().copied().chain([0.0]), 1.0)
        } else {
            padded(ys.iter().copied().chain([0.0]), 5.0)
        };
        let (cap, ydesc) = if j == 0 {
            ("mean final error e with 95 % CI", "mean e (mm)")
        } else {
            ("episodes with a collision", "collision episodes (%)")
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(cap, (FONT, CAPTION_PX))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(self.parameter.as_str())
            .y_desc(ydesc)
            .label_style((FONT, LABEL_PX))
            .axis_desc_style((FONT, LABEL_PX))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(err)?;
        for (k, s) in series.iter().enumerate() {
            let color = OKABE_ITO[k];
            let y = |p: &SweepPoint| if j == 0 { p.1 } else { p.3 * 100.0 };
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().map(|p| (p.0, y(p))),
                    color.stroke_width(2),
                ))
                .map_err(err)?;
            chart
                .draw_series(
                    s.points
                        .iter()
                        .map(|p| Circle::new((p.0, y(p)), 5, color.filled())),
                )
                .map_err(err)?;
            if j == 0 {
                chart
                    .draw_series(s.points.iter().map(|p| {
                        PathElement::new([(p.0, p.2 .0), (p.0, p.2 .1)], color.stroke_width(2))
                    }))
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}

/// Width of a sweep figure's legend column (px).
const LEGEND_PX: u32 = 360;

#[cfg(test)]
mod tests {
    use super::*;

    fn fig(label_chars: usize) -> ErrorBoxFigure {
        ErrorBoxFigure {
            title: "t".into(),
            groups: vec![BoxGroup {
                label: "x".repeat(label_chars),
                color: 0,
                e_mm: vec![1.0, 2.0],
            }],
        }
    }

    #[test]
    fn the_label_column_grows_with_the_longest_label_and_the_plot_keeps_its_width() {
        // Regression: a fixed 620 px column cut the zoo's cell labels (~130 characters) at the
        // left edge.
        let (short, long) = (fig(20), fig(130));
        assert!(
            long.label_area_px() >= 130 * LABEL_PX / 2,
            "{}",
            long.label_area_px()
        );
        assert_eq!(
            long.size().0 - long.label_area_px(),
            short.size().0 - short.label_area_px(),
            "the plotting area keeps its width"
        );
    }
}
