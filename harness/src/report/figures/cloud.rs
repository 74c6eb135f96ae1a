//! The obstacle points the sensor head reported during an episode, in the x–y plane, one colour
//! per sensor, over the TCP path (the paper's Figure 16 shows the person's outline this way).

use plotters::coord::Shift;
use plotters::prelude::*;

use super::trajectory::{equal_aspect, ObstacleDraw, TrajPoint};
use super::{
    actor_style, draw_mesh, err, padded, Chart, Plot, CAPTION_PX, FONT, LABEL_PX, OBSTACLE,
    TITLE_PX, TOL_MUTED,
};

/// One episode's sensor hits.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudFigure {
    /// Title.
    pub title: String,
    /// Controller.
    pub controller: String,
    /// TCP path (mm).
    pub path: Vec<TrajPoint>,
    /// Per sensor: the points it reported (x, y in mm), one per step with a valid reading.
    pub hits: Vec<Vec<(f64, f64)>>,
    /// Obstacles (true outlines, for comparison).
    pub obstacles: Vec<ObstacleDraw>,
    /// Goal (mm).
    pub goal_mm: [f64; 3],
}

enum Marker {
    Line,
    Dashed,
    Dot(RGBColor),
    Cross,
    Triangle(RGBColor),
}

impl Plot for CloudFigure {
    fn size(&self) -> (u32, u32) {
        (1200, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        let root = root.titled(&self.title, (FONT, TITLE_PX)).map_err(err)?;
        let (plot, side) = root.split_horizontally(880);
        let mut legend: Vec<(Marker, String)> = Vec::new();
        if !self.obstacles.is_empty() {
            legend.push((Marker::Line, "obstacle outline (true, final)".into()));
        }
        if self.obstacles.iter().any(|o| o.start_xy.is_some()) {
            legend.push((Marker::Dashed, "where it entered".into()));
        }
        let xs = self
            .path
            .iter()
            .map(|p| p.p_mm[0])
            .chain(self.hits.iter().flatten().map(|h| h.0))
            .chain([self.goal_mm[0]]);
        let ys = self
            .path
            .iter()
            .map(|p| p.p_mm[1])
            .chain(self.hits.iter().flatten().map(|h| h.1))
            .chain([self.goal_mm[1]]);
        let (xr, yr) = equal_aspect(
            padded(xs, 100.0),
            padded(ys, 100.0),
            880.0 - 100.0,
            860.0 - 110.0,
        );
        let mut chart = ChartBuilder::on(&plot)
            .caption(
                "sensor-head points (x–y plane) and the TCP path",
                (FONT, CAPTION_PX),
            )
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(xr, yr)
            .map_err(err)?;
        draw_mesh(&mut chart, "x (mm)", "y (mm)")?;
        self.draw_series(&mut chart, &mut legend)?;
        self.draw_legend(&side, &legend)
    }
}

impl CloudFigure {
    /// The obstacles' outlines, the TCP path coloured by the acting agent, the goal and each
    /// sensor's points; what they are goes on `legend`.
    fn draw_series<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        legend: &mut Vec<(Marker, String)>,
    ) -> Result<(), String> {
        for o in &self.obstacles {
            let mut parts = o.end_xy.clone();
            for p in &mut parts {
                p.extend(p.first().copied());
            }
            chart
                .draw_series(
                    parts
                        .into_iter()
                        .map(|p| PathElement::new(p, OBSTACLE.stroke_width(2))),
                )
                .map_err(err)?;
        }
        for part in self
            .obstacles
            .iter()
            .filter_map(|o| o.start_xy.as_ref())
            .flatten()
        {
            let mut ring = part.clone();
            ring.extend(part.first().copied());
            chart
                .draw_series(DashedLineSeries::new(ring, 6, 4, OBSTACLE.stroke_width(1)))
                .map_err(err)?;
        }
        chart
            .draw_series(LineSeries::new(
                self.path.iter().map(|p| (p.p_mm[0], p.p_mm[1])),
                BLACK.mix(0.35).stroke_width(1),
            ))
            .map_err(err)?;
        let mut actors: Vec<u8> = self.path.iter().map(|p| p.acting).collect();
        actors.sort_unstable();
        actors.dedup();
        for a in actors {
            let (color, label) = actor_style(a, &self.controller);
            chart
                .draw_series(
                    self.path
                        .iter()
                        .filter(|p| p.acting == a)
                        .map(|p| Circle::new((p.p_mm[0], p.p_mm[1]), 3, color.filled())),
                )
                .map_err(err)?;
            legend.push((Marker::Dot(color), format!("TCP, {label}")));
        }
        chart
            .draw_series(std::iter::once(Cross::new(
                (self.goal_mm[0], self.goal_mm[1]),
                8,
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
        legend.push((Marker::Cross, "goal".into()));
        for (i, pts) in self.hits.iter().enumerate() {
            let color = TOL_MUTED[i % TOL_MUTED.len()];
            // A sensor that saw nothing still gets its legend entry, so the colours map stays whole.
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y)| TriangleMarker::new((x, y), 5, color.filled())),
                )
                .map_err(err)?;
            legend.push((
                Marker::Triangle(color),
                format!("sensor {i}: {} points", pts.len()),
            ));
        }
        Ok(())
    }

    /// The legend and the note on what a point is, in the column beside the plot.
    fn draw_legend<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        legend: &[(Marker, String)],
    ) -> Result<(), String> {
        let total: usize = self.hits.iter().map(Vec::len).sum();
        let mut y = 40;
        let text =
            |s: &str, y: i32| side.draw(&Text::new(s.to_string(), (40, y - 8), (FONT, LABEL_PX)));
        for (m, label) in legend {
            let at = (18, y);
            match m {
                Marker::Line => side.draw(&PathElement::new(
                    [(8, y), (28, y)],
                    OBSTACLE.stroke_width(2),
                )),
                Marker::Dashed => side
                    .draw(&PathElement::new(
                        [(8, y), (14, y)],
                        OBSTACLE.stroke_width(1),
                    ))
                    .and_then(|_| {
                        side.draw(&PathElement::new(
                            [(20, y), (28, y)],
                            OBSTACLE.stroke_width(1),
                        ))
                    }),
                Marker::Dot(c) => side.draw(&Circle::new(at, 4, c.filled())),
                Marker::Cross => side.draw(&Cross::new(at, 6, BLACK.stroke_width(3))),
                Marker::Triangle(c) => side.draw(&TriangleMarker::new(at, 6, c.filled())),
            }
            .map_err(err)?;
            text(label, y).map_err(err)?;
            y += 24;
        }
        y += 12;
        for line in [
            format!("{total} valid readings in all."),
            "Each triangle: the point at the".into(),
            "measured range on the sensor's".into(),
            "axis (the chip reports a range,".into(),
            "not a direction: off-axis targets".into(),
            "in the 27° cone land beside it).".into(),
        ] {
            text(&line, y).map_err(err)?;
            y += 20;
        }
        Ok(())
    }
}
