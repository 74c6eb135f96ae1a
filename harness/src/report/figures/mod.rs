//! Figures drawn with plotters from result files, each saved as SVG and PNG:
//! - [`trajectory`]: an episode's TCP path in the paper's style (Figures 8–16), coloured by the
//!   acting agent, with and without the obstacle side by side;
//! - [`cloud`]: the obstacle points the sensor head saw, one colour per sensor, over the path;
//! - [`curves`]: learning curves per agent (mean and ±1 σ band across seeds);
//! - [`distribution`]: the error distribution per group and metrics against swept parameters;
//! - [`leaderboard`]: a suite's success and contact rates per cell and controller, with intervals;
//! - [`study`]: a hyperparameter study's objective per trial and against each parameter.
//!
//! Lengths are drawn in millimetres (reports use mm; results are in m). Colours: the paper's
//! purple (Agent#1) and cyan (Agent#2) for the agents, for recognisability; everything else
//! from colour-blind-safe palettes (Okabe–Ito for series, Paul Tol's "muted" for the ten sensors).

pub mod cloud;
pub mod curves;
pub mod distribution;
pub mod leaderboard;
pub mod select;
pub mod study;
pub mod trajectory;

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

use crate::results::record::Assignment;

/// A chart with f64 axes, as every figure here draws.
pub(super) type Chart<'a, DB> = plotters::prelude::ChartContext<
    'a,
    DB,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// Agent#1 (obstacle avoidance, `a_obs`): the paper's purple.
pub const AGENT1: RGBColor = RGBColor(140, 40, 170);
/// Agent#2 (reach, `a_dtr`): the paper's cyan.
pub const AGENT2: RGBColor = RGBColor(0, 175, 200);
/// Okabe–Ito palette (black last), for series that are not the two agents.
pub const OKABE_ITO: [RGBColor; 8] = [
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 158, 115),
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(204, 121, 167),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];
/// Paul Tol's "muted" palette (nine colours and pale grey), one per sensor of the head.
pub const TOL_MUTED: [RGBColor; 10] = [
    RGBColor(204, 102, 119),
    RGBColor(51, 34, 136),
    RGBColor(221, 204, 119),
    RGBColor(17, 119, 51),
    RGBColor(136, 204, 238),
    RGBColor(136, 34, 85),
    RGBColor(68, 170, 153),
    RGBColor(153, 153, 51),
    RGBColor(170, 68, 153),
    RGBColor(120, 120, 120),
];
/// Obstacle fill.
pub const OBSTACLE: RGBColor = RGBColor(150, 150, 150);

/// Font family used everywhere (DejaVu Sans, embedded).
pub const FONT: &str = "sans-serif";
/// Title size (px).
pub const TITLE_PX: u32 = 24;
/// Panel caption size (px).
pub const CAPTION_PX: u32 = 18;
/// Axis label and tick size (px).
pub const LABEL_PX: u32 = 15;

static FONT_BYTES: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType font compiled into the binary; failure would mean a
        // broken build, and text would then be missing, not the figure.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// Plotters' drawing errors as the message the report functions return.
fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The legend box every figure draws: pale background, thin border, the label font.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, LABEL_PX))
        .draw()
        .map_err(err)
}

/// A mesh with whole-number labels and no light grid, axes described as `x_desc` and `y_desc`
/// (the top views, `x (mm)` and `y (mm)`; the coordinates against the step).
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, LABEL_PX))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)
}

/// One written figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Section it belongs to on the report page (e.g. a scenario name).
    pub section: String,
    /// One-line caption saying what the figure shows.
    pub caption: String,
    /// SVG file.
    pub svg: PathBuf,
    /// PNG file, when PNGs were asked for.
    pub png: Option<PathBuf>,
    /// Pixel size (width, height) of both.
    pub size: (u32, u32),
}

/// A figure that can draw itself on any plotters backend.
pub trait Plot {
    /// Pixel size (width, height).
    fn size(&self) -> (u32, u32);
    /// Draws onto `root` (already white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Renders `plot` to `<dir>/<stem>.svg` and, with `png`, `<dir>/<stem>.png` (written through
/// temporary files and renames, like every result).
pub fn save(
    plot: &impl Plot,
    dir: &Path,
    stem: &str,
    section: &str,
    caption: &str,
    png: bool,
) -> Result<Figure, String> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let size = plot.size();
    let svg = dir.join(format!("{stem}.svg"));
    let png_path = dir.join(format!("{stem}.png"));
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        plot.draw(&root)?;
        root.present().map_err(|e| e.to_string())?;
    }
    crate::results::write_atomic(&svg, &text).map_err(err)?;
    if png {
        crate::results::io::write_atomic_via(&png_path, |tmp| {
            let root = BitMapBackend::new(tmp, size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            plot.draw(&root)?;
            root.present().map_err(|e| e.to_string())
        })
        .map_err(err)?;
    }
    Ok(Figure {
        section: section.into(),
        caption: caption.into(),
        svg,
        png: png.then_some(png_path),
        size,
    })
}

/// Width of a row-label column (px) for these labels: the longest at ~0.55 em per character,
/// so long labels are not cut at the left edge; at least `min`.
pub fn label_area_px<'a>(labels: impl Iterator<Item = &'a str>, min: u32) -> u32 {
    let chars = labels.map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    (chars * LABEL_PX * 11 / 20 + 24).max(min)
}

/// The label of a row axis value `v` for rows drawn top to bottom in `labels`' order (row 0
/// at the top, at y = n − 1); empty between rows.
pub fn row_label(labels: &[String], v: f64) -> String {
    let i = v.round();
    if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
        labels[labels.len() - 1 - i as usize].clone()
    } else {
        String::new()
    }
}

/// File-name-safe form of a label.
pub fn slug(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    while out.contains("--") {
        out = out.replace("--", "-");
    }
    out.trim_matches('-').to_string()
}

/// A short, readable form of a cell's assignments (`a.b.c="x/y.z"`, `d=1` → `c=y.z, d=1`).
/// How a figure names a cell: a named cell by its label (name and grid/zip values), an unnamed
/// one by its assignments ([`short_cell`]).
pub fn cell_title(cell: &str, label: &str, assignments: &[Assignment]) -> String {
    if crate::results::record::is_named_cell(cell) {
        label.to_string()
    } else {
        short_cell(assignments)
    }
}

/// An unnamed cell's assignments as `last-path-part=value, …` (file paths as file names).
pub fn short_cell(assignments: &[Assignment]) -> String {
    assignments
        .iter()
        .map(|a| {
            let k = a.path.rsplit('.').next().unwrap_or(&a.path);
            let v = a.plain_value();
            let v = Path::new(v)
                .file_name()
                .and_then(|f| f.to_str())
                .filter(|_| v.contains('/'))
                .unwrap_or(v);
            format!("{k}={v}")
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// A padded range around `values` (at least `min_span` wide).
pub fn padded(values: impl Iterator<Item = f64>, min_span: f64) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let span = (hi - lo).max(min_span);
    let mid = (hi + lo) / 2.0;
    let half = span / 2.0 * 1.08;
    (mid - half)..(mid + half)
}

/// The colour and legend label of a step's actor.
pub fn actor_style(acting: u8, controller: &str) -> (RGBColor, String) {
    match acting {
        1 => (AGENT1, "Agent#1 (a_obs)".into()),
        2 => (AGENT2, "Agent#2 (a_dtr)".into()),
        _ if controller == "straight_line" => (OKABE_ITO[3], "straight line (scripted)".into()),
        _ => (OKABE_ITO[4], controller.to_string()),
    }
}
