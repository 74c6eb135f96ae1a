//! One episode's TCP trajectory in the paper's style (Figures 8–16): "with obstacle" and
//! "without obstacle" columns for the same start and goal; each point coloured by the agent
//! that acted.
//!
//! Layout (chosen to read best): the top row is the x–y top view at equal scale, where the
//! avoidance manoeuvre and the obstacle's outline are visible at once (the obstacles are
//! vertical pillars and a standing person, so the top view shows their true footprint); the
//! three rows below are x, y and z against the step, as in the paper's figures, with the goal
//! coordinate dashed and the obstacle's extent on that axis shaded from the step it is present.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    actor_style, draw_legend, draw_mesh, err, padded, Chart, Plot, CAPTION_PX, FONT, OBSTACLE,
    OKABE_ITO, TITLE_PX,
};

/// One drawn point: step, TCP (mm), acting agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajPoint {
    /// Step (0 = start).
    pub t: u32,
    /// TCP (mm).
    pub p_mm: [f64; 3],
    /// 1, 2, or 0 for single controllers.
    pub acting: u8,
    /// Contact at this step.
    pub contact: bool,
}

/// One obstacle to draw (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleDraw {
    /// Part outlines where it stands at the end (top view, mm).
    pub end_xy: Vec<Vec<(f64, f64)>>,
    /// Per part of `end_xy`: lowest and highest z (mm).
    pub part_z: Vec<(f64, f64)>,
    /// Part outlines where it entered, when it moved (drawn dashed).
    pub start_xy: Option<Vec<Vec<(f64, f64)>>>,
    /// Extent along x, y, z over its parts at the end (mm).
    pub extent: [(f64, f64); 3],
    /// First step at which it was present, when it was.
    pub first_step: Option<u32>,
    /// Shape kind, for the legend.
    pub kind: String,
}

/// An episode, with and (when recorded) without its obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryFigure {
    /// Figure title.
    pub title: String,
    /// Controller that drove it.
    pub controller: String,
    /// Start (mm).
    pub start_mm: [f64; 3],
    /// Goal (mm).
    pub goal_mm: [f64; 3],
    /// With the obstacle(s).
    pub with: Vec<TrajPoint>,
    /// The same episode without obstacles, when the run has that variant.
    pub without: Option<Vec<TrajPoint>>,
    /// Obstacles of the "with" panel.
    pub obstacles: Vec<ObstacleDraw>,
    /// Final errors (mm) of the two panels.
    pub e_mm: (f64, Option<f64>),
}

/// A panel column: label, its points (when the run has them), its final error (mm).
type Column<'a> = (&'a str, Option<&'a Vec<TrajPoint>>, Option<f64>);

impl Plot for TrajectoryFigure {
    fn size(&self) -> (u32, u32) {
        (1400, 1350)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let (top, rest) = root.split_vertically(560);
        let tops = top.split_evenly((1, 2));
        let rows = rest.split_evenly((3, 2));
        let all: Vec<&TrajPoint> = self
            .with
            .iter()
            .chain(self.without.iter().flatten())
            .collect();
        let max_t = all.iter().map(|p| p.t).max().unwrap_or(1).max(1);
        let (xr, yr, zr) = self.ranges(&all);
        let columns: [Column<'_>; 2] = [
            ("with obstacle", Some(&self.with), Some(self.e_mm.0)),
            ("without obstacle", self.without.as_ref(), self.e_mm.1),
        ];
        for (col, column) in columns.iter().enumerate() {
            self.top_view(&tops[col], col, column, (&xr, &yr))?;
            // Per-axis rows.
            for (k, (name, range)) in [("x", &xr), ("y", &yr), ("z", &zr)].iter().enumerate() {
                let range = if k == 2 {
                    (*range).clone()
                } else {
                    padded_axis(range, &all, k)
                };
                self.axis_row(&rows[k * 2 + col], (col, column.1), (k, name), range, max_t)?;
            }
        }
        Ok(())
    }
}

type Range = std::ops::Range<f64>;

impl TrajectoryFigure {
    /// The x, y and z ranges (mm) both columns share, so that they compare at a glance; x and
    /// y at equal scale for the top view.
    fn ranges(&self, all: &[&TrajPoint]) -> (Range, Range, Range) {
        let obstacle_x = self
            .obstacles
            .iter()
            .flat_map(|o| o.end_xy.iter().chain(o.start_xy.iter().flatten()))
            .flat_map(|p| p.iter().map(|q| q.0));
        let obstacle_y = self
            .obstacles
            .iter()
            .flat_map(|o| o.end_xy.iter().chain(o.start_xy.iter().flatten()))
            .flat_map(|p| p.iter().map(|q| q.1));
        let axis_range = |k: usize, extra: &mut dyn Iterator<Item = f64>| {
            padded(
                all.iter()
                    .map(|p| p.p_mm[k])
                    .chain([self.start_mm[k], self.goal_mm[k]])
                    .chain(extra),
                60.0,
            )
        };
        let xr = axis_range(0, &mut obstacle_x.clone().map(|v| v.clamp(-2000.0, 2000.0)));
        let yr = axis_range(1, &mut obstacle_y.clone().map(|v| v.clamp(-2000.0, 2000.0)));
        let zr = axis_range(2, &mut std::iter::empty());
        let (xr, yr) = equal_aspect(xr, yr, (700 - 90) as f64, (560 - 90) as f64);
        (xr, yr, zr)
    }

    /// The top view of column `col` (0: with obstacle) on `area`.
    fn top_view<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        col: usize,
        (label, points, e): &Column<'_>,
        (xr, yr): (&Range, &Range),
    ) -> Result<(), String> {
        let with_obstacles = col == 0;
        let caption = match (points, e) {
            (Some(_), Some(e)) => format!("{label}: top view (final e = {e:.2} mm)"),
            (Some(_), None) => format!("{label}: top view"),
            (None, _) => format!("{label}: not in this run"),
        };
        let mut chart = ChartBuilder::on(area)
            .caption(caption, (FONT, CAPTION_PX))
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.clone(), yr.clone())
            .map_err(err)?;
        draw_mesh(&mut chart, "x (mm)", "y (mm)")?;
        if with_obstacles {
            self.top_obstacles(&mut chart)?;
        }
        chart
            .draw_series(DashedLineSeries::new(
                [
                    (self.start_mm[0], self.start_mm[1]),
                    (self.goal_mm[0], self.goal_mm[1]),
                ],
                8,
                6,
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(err)?
            .label("straight start–goal line")
            .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], BLACK.mix(0.5)));
        if let Some(points) = points {
            draw_points(
                &mut chart,
                points,
                &self.controller,
                |p| (p.p_mm[0], p.p_mm[1]),
                col == 0,
            )?;
        }
        self.start_and_goal(&mut chart)?;
        if col == 0 {
            draw_legend(&mut chart, self.legend_corner(xr, yr))?;
        }
        Ok(())
    }

    /// The start as a circle and the goal as a cross, on the legend too.
    fn start_and_goal<DB: DrawingBackend>(&self, chart: &mut Chart<'_, DB>) -> Result<(), String> {
        chart
            .draw_series(std::iter::once(Circle::new(
                (self.start_mm[0], self.start_mm[1]),
                7,
                BLACK.stroke_width(2),
            )))
            .map_err(err)?
            .label("start")
            .legend(|(x, y)| Circle::new((x, y), 6, BLACK.stroke_width(2)));
        chart
            .draw_series(std::iter::once(Cross::new(
                (self.goal_mm[0], self.goal_mm[1]),
                8,
                BLACK.stroke_width(3),
            )))
            .map_err(err)?
            .label("goal")
            .legend(|(x, y)| Cross::new((x, y), 6, BLACK.stroke_width(3)));
        Ok(())
    }

    /// The obstacles in the top view: their footprints at the end, their outlines on entering.
    fn top_obstacles<DB: DrawingBackend>(&self, chart: &mut Chart<'_, DB>) -> Result<(), String> {
        for (i, o) in self.obstacles.iter().enumerate() {
            let name = format!("obstacle {} ({})", i + 1, o.kind);
            // Parts entirely above or below the heights the TCP visited (a person's
            // torso over the workspace) are drawn lighter: the path passes under them.
            let (zlo, zhi) = self
                .with
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
                    (a.0.min(p.p_mm[2]), a.1.max(p.p_mm[2]))
                });
            let s = chart
                .draw_series(o.end_xy.iter().enumerate().map(|(k, part)| {
                    let (lo, hi) = o.part_z.get(k).copied().unwrap_or((zlo, zhi));
                    let alpha = if hi < zlo || lo > zhi { 0.12 } else { 0.45 };
                    Polygon::new(part.clone(), OBSTACLE.mix(alpha).filled())
                }))
                .map_err(err)?;
            if !o.end_xy.is_empty() {
                s.label(name).legend(|(x, y)| {
                    Rectangle::new(
                        [(x - 6, y - 6), (x + 6, y + 6)],
                        OBSTACLE.mix(0.45).filled(),
                    )
                });
            }
            for (k, part) in o.start_xy.iter().flatten().enumerate() {
                let mut ring = part.clone();
                ring.extend(part.first().copied());
                let s = chart
                    .draw_series(DashedLineSeries::new(ring, 6, 4, OBSTACLE.stroke_width(1)))
                    .map_err(err)?;
                if k == 0 {
                    s.label(format!("obstacle {} on entering", i + 1))
                        .legend(|(x, y)| {
                            PathElement::new([(x - 10, y), (x + 10, y)], OBSTACLE.stroke_width(1))
                        });
                }
            }
        }
        Ok(())
    }

    /// The quadrant of the top view with the fewest path points (start and goal count ten),
    /// where the legend goes.
    fn legend_corner(&self, xr: &Range, yr: &Range) -> SeriesLabelPosition {
        let (mx, my) = ((xr.start + xr.end) / 2.0, (yr.start + yr.end) / 2.0);
        let count = |left: bool, upper: bool| {
            self.with
                .iter()
                .filter(|p| (p.p_mm[0] < mx) == left && (p.p_mm[1] > my) == upper)
                .count()
                + usize::from((self.start_mm[0] < mx) == left && (self.start_mm[1] > my) == upper)
                    * 10
                + usize::from((self.goal_mm[0] < mx) == left && (self.goal_mm[1] > my) == upper)
                    * 10
        };
        let corners = [
            (count(true, true), SeriesLabelPosition::UpperLeft),
            (count(false, true), SeriesLabelPosition::UpperRight),
            (count(true, false), SeriesLabelPosition::LowerLeft),
            (count(false, false), SeriesLabelPosition::LowerRight),
        ];
        corners
            .into_iter()
            .min_by_key(|c| c.0)
            .map_or(SeriesLabelPosition::UpperLeft, |c| c.1)
    }

    /// The plot of axis `k` (`name`) against the step for column `col` on `area`.
    fn axis_row<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        (col, points): (usize, Option<&Vec<TrajPoint>>),
        (k, name): (usize, &str),
        range: Range,
        max_t: u32,
    ) -> Result<(), String> {
        let with_obstacles = col == 0;
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..f64::from(max_t), range)
            .map_err(err)?;
        draw_mesh(&mut chart, "step", &format!("{name} (mm)"))?;
        if with_obstacles {
            for o in &self.obstacles {
                if let Some(t0) = o.first_step {
                    let (lo, hi) = o.extent[k];
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(f64::from(t0), lo), (f64::from(max_t), hi)],
                            OBSTACLE.mix(0.25).filled(),
                        )))
                        .map_err(err)?;
                }
            }
        }
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, self.goal_mm[k]), (f64::from(max_t), self.goal_mm[k])],
                8,
                6,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?;
        if let Some(points) = points {
            draw_points(
                &mut chart,
                points,
                &self.controller,
                |p| (f64::from(p.t), p.p_mm[k]),
                false,
            )?;
        }
        Ok(())
    }
}

/// A range for the per-axis plot of axis `k`: the top-view range is wide for equal aspect; here
/// only the data (and the goal) matter.
fn padded_axis(_top: &std::ops::Range<f64>, all: &[&TrajPoint], k: usize) -> std::ops::Range<f64> {
    padded(all.iter().map(|p| p.p_mm[k]), 40.0)
}

/// Widens one of the ranges so that one millimetre has the same length on both axes of a
/// plot area of `w` × `h` pixels.
pub fn equal_aspect(
    xr: std::ops::Range<f64>,
    yr: std::ops::Range<f64>,
    w: f64,
    h: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (sx, sy) = (xr.end - xr.start, yr.end - yr.start);
    if sx / w > sy / h {
        let want = sx / w * h;
        let mid = (yr.start + yr.end) / 2.0;
        (xr, (mid - want / 2.0)..(mid + want / 2.0))
    } else {
        let want = sy / h * w;
        let mid = (xr.start + xr.end) / 2.0;
        ((mid - want / 2.0)..(mid + want / 2.0), yr)
    }
}

/// The path as a thin grey line with one dot per step in the actor's colour (contacts marked).
fn draw_points<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    points: &[TrajPoint],
    controller: &str,
    at: impl Fn(&TrajPoint) -> (f64, f64),
    legend: bool,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(
            points.iter().map(&at),
            BLACK.mix(0.25).stroke_width(1),
        ))
        .map_err(err)?;
    let mut actors: Vec<u8> = points.iter().map(|p| p.acting).collect();
    actors.sort_unstable();
    actors.dedup();
    for a in actors {
        let (color, label) = actor_style(a, controller);
        let s = chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.acting == a)
                    .map(|p| Circle::new(at(p), 4, color.filled())),
            )
            .map_err(err)?;
        if legend {
            s.label(label)
                .legend(move |(x, y)| Circle::new((x, y), 5, color.filled()));
        }
    }
    if points.iter().any(|p| p.contact) {
        let s = chart
            .draw_series(
                points
                    .iter()
                    .filter(|p| p.contact)
                    .map(|p| Cross::new(at(p), 7, OKABE_ITO[4].stroke_width(3))),
            )
            .map_err(err)?;
        if legend {
            s.label("contact")
                .legend(|(x, y)| Cross::new((x, y), 6, OKABE_ITO[4].stroke_width(3)));
        }
    }
    Ok(())
}
