//! A suite's leaderboard: per cell and controller, the success rate and the contact rate of the
//! episodes with the obstacle, each with its Wilson 95 % interval, side by side.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{err, CAPTION_PX, FONT, LABEL_PX, OKABE_ITO, TITLE_PX};
use crate::results::summary::GroupStats;
use crate::stats::wilson95;

/// One row: a (cell, controller) group's two rates with their intervals (fractions, 0–1).
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderRow {
    /// Row label: cell and controller names.
    pub label: String,
    /// Palette index (by controller).
    pub color: usize,
    /// Success rate (e < 10 mm and no contact) and its Wilson 95 % interval.
    pub success: (f64, f64, f64),
    /// Contact rate and its Wilson 95 % interval.
    pub contact: (f64, f64, f64),
    /// Episodes.
    pub episodes: usize,
}

impl LeaderRow {
    /// The row of `g` (episodes with the obstacle), labelled `label`; `None` without a success
    /// rate.
    pub fn of(g: &GroupStats, label: String, color: usize) -> Option<Self> {
        let s = g.success_rate?;
        let k = (s * g.episodes as f64).round() as usize;
        let (lo, hi) = wilson95(k, g.episodes);
        Some(LeaderRow {
            label,
            color,
            success: (s, lo, hi),
            contact: (g.collision_rate, g.collision_ci95_lo, g.collision_ci95_hi),
            episodes: g.episodes,
        })
    }
}

/// Two panels, success and contacts, sharing the rows (labels on the left, no legend: each
/// row names its group).
#[derive(Debug, Clone, PartialEq)]
pub struct LeaderboardFigure {
    /// Title.
    pub title: String,
    /// Rows, drawn top to bottom.
    pub rows: Vec<LeaderRow>,
}

impl LeaderboardFigure {
    fn label_area_px(&self) -> u32 {
        super::label_area_px(self.rows.iter().map(|r| r.label.as_str()), 160)
    }
}

impl super::Plot for LeaderboardFigure {
    fn size(&self) -> (u32, u32) {
        (
            self.label_area_px() + 900,
            150 + 30 * self.rows.len().max(1) as u32,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let n = self.rows.len().max(1);
        let labels: Vec<String> = self.rows.iter().map(|r| r.label.clone()).collect();
        let (w, _) = root.dim_in_pixel();
        let split = self.label_area_px() + (w.saturating_sub(self.label_area_px())) / 2;
        let (left, right) = root.split_horizontally(split);
        let panels: [(&DrawingArea<DB, Shift>, &str, bool); 2] = [
            (&left, "success (e < 10 mm, no contact), %", true),
            (&right, "episodes with a contact, %", false),
        ];
        for (area, desc, first) in panels {
            let mut chart = ChartBuilder::on(area)
                .caption(
                    if first {
                        "success with its Wilson 95 % interval"
                    } else {
                        "contacts with their Wilson 95 % interval"
                    },
                    (FONT, CAPTION_PX),
                )
                .margin(14)
                .margin_right(34)
                .x_label_area_size(45)
                .y_label_area_size(if first { self.label_area_px() } else { 10 })
                .build_cartesian_2d(0.0..100.0, -0.5..(n as f64 - 0.5))
                .map_err(err)?;
            // Labels on the left panel only.
            let row_label = |v: &f64| match first {
                true => super::row_label(&labels, *v),
                false => String::new(),
            };
            chart
                .configure_mesh()
                .x_desc(desc)
                .y_labels(n)
                .y_label_formatter(&row_label)
                .x_labels(6)
                .label_style((FONT, LABEL_PX))
                .axis_desc_style((FONT, LABEL_PX))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(err)?;
            for (i, r) in self.rows.iter().enumerate() {
                let y = (n - 1 - i) as f64;
                let color = OKABE_ITO[r.color % OKABE_ITO.len()];
                let (v, lo, hi) = if first { r.success } else { r.contact };
                let pct = |x: f64| 100.0 * x;
                chart
                    .draw_series([
                        PathElement::new([(pct(lo), y), (pct(hi), y)], BLACK.stroke_width(2)),
                        PathElement::new(
                            [(pct(lo), y - 0.2), (pct(lo), y + 0.2)],
                            BLACK.stroke_width(1),
                        ),
                        PathElement::new(
                            [(pct(hi), y - 0.2), (pct(hi), y + 0.2)],
                            BLACK.stroke_width(1),
                        ),
                    ])
                    .map_err(err)?;
                chart
                    .draw_series([Circle::new((pct(v), y), 6, color.filled())])
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}
