//! The four figures of the paper's section IV and the run's animation, drawn on any
//! plotters backend: the style, the `Figure` trait and the chart, legend, note and path
//! helpers they share here, the figures in the modules below (Figs. 4 and 5, the
//! paths, in `trajectories`; Figs. 6 and 7, the tracking, in `tracking`; the GIF's
//! frames in `animation`).

mod animation;
mod tracking;
mod trajectories;

pub use animation::Animation;
pub use tracking::{DistanceBearing, Estimate};
pub use trajectories::{RobotZoom, Trajectories};

use std::error::Error;
use std::f64::consts::PI;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::data::{P, RobotSeries, Run, Setup};
use super::labels;

pub type DrawResult = Result<(), Box<dyn Error>>;

type XyChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

const FONT: &str = "sans-serif";
// A 1000-pixel figure printed 8.5 cm wide (a journal column) has 118 pixels per cm,
// so 8 pt (0.282 cm) is 33 pixels: no text is smaller than that.
const TITLE_SIZE: u32 = 38;
const LABEL_SIZE: u32 = 34;
const DESC_SIZE: u32 = 36;
const LEGEND_SIZE: u32 = 33;
const NOTE_SIZE: u32 = 33;
/// Length in pixels of a line sample in a legend.
const LEGEND_SAMPLE: i32 = 32;

const TARGET_COLOR: RGBColor = BLACK;
const ROBOT_COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];
const PLAN_COLOR: RGBColor = RGBColor(255, 127, 14);
const GRAY: RGBColor = RGBColor(110, 110, 110);

/// The seconds of the start of the run Fig. 5 zooms into.
pub const ZOOM_S: f64 = 8.0;

/// A symbol with its robot's id as a subscript: d₂, α₁.
pub fn symbol(letter: char, id: u8) -> String {
    const SUBSCRIPTS: [char; 10] = ['₀', '₁', '₂', '₃', '₄', '₅', '₆', '₇', '₈', '₉'];
    let digits: String = id
        .to_string()
        .chars()
        .filter_map(|d| d.to_digit(10).map(|d| SUBSCRIPTS[d as usize]))
        .collect();
    format!("{letter}{digits}")
}

/// Writes each note's text beside its point, placed by [`labels::place`] so that the
/// notes stay inside the plot and clear of each other.
fn draw_notes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &mut XyChart<'_, DB>,
    notes: &[(String, P, (f64, f64))],
    keep_clear: &[(P, P)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = (FONT, NOTE_SIZE).into_font().color(&GRAY);
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let bounds = labels::Rect {
        x: xs.start,
        y: ys.start,
        w: xs.end - xs.start,
        h: ys.end - ys.start,
    };
    let mut wanted = Vec::with_capacity(notes.len());
    for (text, at, preferred) in notes {
        wanted.push(labels::Label {
            anchor: chart.backend_coord(at),
            size: area.estimate_text_size(text, &style)?,
            preferred: *preferred,
        });
    }
    let obstacles: Vec<labels::Rect> = keep_clear
        .iter()
        .map(|(a, b)| {
            let (a, b) = (chart.backend_coord(a), chart.backend_coord(b));
            labels::Rect {
                x: a.0.min(b.0),
                y: a.1.min(b.1),
                w: (a.0 - b.0).abs(),
                h: (a.1 - b.1).abs(),
            }
        })
        .collect();
    let offsets = labels::place(&wanted, bounds, &obstacles);
    for ((text, at, _), offset) in notes.iter().zip(offsets) {
        chart.draw_series(std::iter::once(
            EmptyElement::at(*at) + Text::new(text.clone(), offset, style.clone()),
        ))?;
    }
    Ok(())
}

/// A figure that can draw itself on a drawing area of a given size.
pub trait Figure {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static;
}

fn robot_color(index: usize) -> RGBColor {
    ROBOT_COLORS[index % ROBOT_COLORS.len()]
}

fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// The smallest box around `points`, None when there are none.
fn bounds(points: impl IntoIterator<Item = P>) -> Option<((f64, f64), (f64, f64))> {
    let mut b: Option<((f64, f64), (f64, f64))> = None;
    for (x, y) in points {
        b = Some(match b {
            None => ((x, x), (y, y)),
            Some(((x0, x1), (y0, y1))) => ((x0.min(x), x1.max(x)), (y0.min(y), y1.max(y))),
        });
    }
    b
}

/// Widens `(lo, hi)` by `fraction` on each side, to at least `min_span`.
fn pad(range: (f64, f64), fraction: f64, min_span: f64) -> (f64, f64) {
    let (lo, hi) = range;
    let centre = 0.5 * (lo + hi);
    let span = (hi - lo).max(min_span) * (1.0 + 2.0 * fraction);
    (centre - 0.5 * span, centre + 0.5 * span)
}

/// Widens one of the ranges so one metre takes as many pixels on both axes.
fn equalise(x: (f64, f64), y: (f64, f64), pixels: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (pw, ph) = (f64::from(pixels.0.max(1)), f64::from(pixels.1.max(1)));
    let scale = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
    let grow = |r: (f64, f64), px: f64| {
        let c = 0.5 * (r.0 + r.1);
        (c - 0.5 * scale * px, c + 0.5 * scale * px)
    };
    (grow(x, pw), grow(y, ph))
}

/// How many times one axis must be stretched against the other for equal scales.
fn aspect_distortion(x: (f64, f64), y: (f64, f64), pixels: (u32, u32)) -> f64 {
    let sx = (x.1 - x.0) / f64::from(pixels.0.max(1));
    let sy = (y.1 - y.0) / f64::from(pixels.1.max(1));
    (sx / sy).max(sy / sx)
}

fn configure_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(18)
        .margin_right(36)
        // Room for the tick labels and the axis description beside them.
        .x_label_area_size(100)
        .y_label_area_size(150);
    builder
}

/// An x-y chart in metres; with `equal` the two axes share one scale.
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    equal: bool,
) -> Result<XyChart<'a, DB>, Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (x, y) = if equal {
        // Build once to learn the plotting area's size in pixels.
        let probe = configure_builder(area).build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        equalise(x, y, probe.plotting_area().dim_in_pixel())
    } else {
        (x, y)
    };
    Ok(configure_builder(area).build_cartesian_2d(x.0..x.1, y.0..y.1)?)
}

/// Decimals enough to tell ticks apart on a span.
fn decimals(span: f64) -> usize {
    if span >= 2.0 {
        1
    } else if span >= 0.2 {
        2
    } else {
        3
    }
}

/// A tick label with `decimals` decimals, never "-0.00".
fn tick_label(v: f64, decimals: usize) -> String {
    let text = format!("{v:.decimals$}");
    if text.starts_with('-') && text[1..].chars().all(|c| c == '0' || c == '.') {
        text[1..].to_string()
    } else {
        text
    }
}

fn draw_mesh<DB: DrawingBackend>(
    chart: &mut XyChart<'_, DB>,
    x_desc: &str,
    y_desc: &str,
    x_decimals: usize,
    y_decimals: usize,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let x_fmt = move |v: &f64| tick_label(*v, x_decimals);
    let y_fmt = move |v: &f64| tick_label(*v, y_decimals);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, LABEL_SIZE))
        .axis_desc_style((FONT, DESC_SIZE))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(210, 210, 210))
        .draw()?;
    Ok(())
}

fn draw_xy_mesh<DB: DrawingBackend>(chart: &mut XyChart<'_, DB>) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let x = chart.x_range();
    let y = chart.y_range();
    let dx = decimals(x.end - x.start);
    let dy = decimals(y.end - y.start);
    draw_mesh(chart, "x [m]", "y [m]", dx, dy)
}

/// The legend corner (or centre) that covers the fewest of `points`.
fn legend_spot(points: &[P], x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    legend_spot_and_box(points, x, y).0
}

/// Where [`draw_legend_clear_of`] will put the legend, as two opposite corners in data
/// coordinates (the candidate region it was chosen by, which holds the legend).
fn legend_region<DB: DrawingBackend>(chart: &XyChart<'_, DB>, points: &[P]) -> (P, P) {
    let (x, y) = (chart.x_range(), chart.y_range());
    let (_, (l, r, b, t)) = legend_spot_and_box(points, (x.start, x.end), (y.start, y.end));
    let (w, h) = (x.end - x.start, y.end - y.start);
    (
        (x.start + l * w, y.start + b * h),
        (x.start + r * w, y.start + t * h),
    )
}

/// The legend's spot and its candidate region as fractions of the plot (left, right,
/// bottom, top).
fn legend_spot_and_box(
    points: &[P],
    x: (f64, f64),
    y: (f64, f64),
) -> (SeriesLabelPosition, (f64, f64, f64, f64)) {
    let (w, h) = (x.1 - x.0, y.1 - y.0);
    // Candidate boxes as fractions of the plot: (left, right, bottom, top).
    let candidates = [
        (SeriesLabelPosition::UpperRight, (0.6, 1.0, 0.7, 1.0)),
        (SeriesLabelPosition::UpperLeft, (0.0, 0.4, 0.7, 1.0)),
        (SeriesLabelPosition::LowerRight, (0.6, 1.0, 0.0, 0.3)),
        (SeriesLabelPosition::LowerLeft, (0.0, 0.4, 0.0, 0.3)),
        (SeriesLabelPosition::MiddleMiddle, (0.3, 0.7, 0.35, 0.65)),
    ];
    let mut best = (
        usize::MAX,
        SeriesLabelPosition::UpperRight,
        (0.6, 1.0, 0.7, 1.0),
    );
    for (position, (l, r, b, t)) in candidates {
        let count = points
            .iter()
            .filter(|(px, py)| {
                let fx = (px - x.0) / w;
                let fy = (py - y.0) / h;
                (l..=r).contains(&fx) && (b..=t).contains(&fy)
            })
            .count();
        if count < best.0 {
            best = (count, position, (l, r, b, t));
        }
    }
    (best.1, best.2)
}

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut XyChart<'a, DB>,
    position: SeriesLabelPosition,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .margin(12)
        .legend_area_size(LEGEND_SAMPLE + 12)
        .label_font((FONT, LEGEND_SIZE))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(150, 150, 150))
        .draw()?;
    Ok(())
}

/// The legend, in the corner of the whole plot that hides the fewest of `points`.
fn draw_legend_clear_of<'a, DB: DrawingBackend + 'a>(
    chart: &mut XyChart<'a, DB>,
    points: &[P],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let x = chart.x_range();
    let y = chart.y_range();
    let spot = legend_spot(points, (x.start, x.end), (y.start, y.end));
    draw_legend(chart, spot)
}

/// Drops the points of `path` less than `min_px` pixels from the last one kept (the
/// last point stays), with `scale` the data units per pixel on each axis: thick lines
/// drawn from one-pixel segments look ragged.
fn thin_out(path: &[P], scale: (f64, f64), min_px: f64) -> Vec<P> {
    let mut out: Vec<P> = Vec::with_capacity(path.len());
    for (i, &p) in path.iter().enumerate() {
        let keep = match out.last() {
            None => true,
            Some(&(x, y)) => {
                ((p.0 - x) / scale.0).hypot((p.1 - y) / scale.1) >= min_px || i + 1 == path.len()
            }
        };
        if keep {
            out.push(p);
        }
    }
    out
}

/// Splits a series of optional points into runs of consecutive points.
fn runs(points: impl IntoIterator<Item = Option<P>>) -> Vec<Vec<P>> {
    let mut out: Vec<Vec<P>> = vec![Vec::new()];
    for p in points {
        match p {
            Some(p) => out.last_mut().expect("never empty").push(p),
            None => {
                if !out.last().expect("never empty").is_empty() {
                    out.push(Vec::new());
                }
            }
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// Draws `segments` as one series; only the first segment carries the legend entry.
fn draw_segments<'a, DB: DrawingBackend + 'a>(
    chart: &mut XyChart<'a, DB>,
    segments: &[Vec<P>],
    style: ShapeStyle,
    dashed: bool,
    label: Option<&str>,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (dash, gap) = (12, 7);
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let (x, y) = (chart.x_range(), chart.y_range());
    let scale = (
        (x.end - x.start) / f64::from(pw.max(1)),
        (y.end - y.start) / f64::from(ph.max(1)),
    );
    for (index, segment) in segments.iter().enumerate() {
        let segment = thin_out(segment, scale, 2.0);
        let anno = if dashed {
            chart.draw_series(DashedLineSeries::new(
                segment.iter().copied(),
                dash,
                gap,
                style,
            ))?
        } else {
            chart.draw_series(LineSeries::new(segment.iter().copied(), style))?
        };
        if index == 0
            && let Some(label) = label
        {
            anno.label(label).legend(move |(x, y)| {
                if dashed {
                    DashedPathElement::new(vec![(x, y), (x + LEGEND_SAMPLE, y)], 8, 5, style)
                        .into_dyn()
                } else {
                    PathElement::new(vec![(x, y), (x + LEGEND_SAMPLE, y)], style).into_dyn()
                }
            });
        }
    }
    Ok(())
}

/// The first robot in `run` with `id`, else the one at `fallback` (clamped).
pub fn pick_robot(run: &Run, id: u8, fallback: usize) -> Option<&RobotSeries> {
    run.robot(id).or_else(|| {
        run.robots
            .get(fallback.min(run.robots.len().saturating_sub(1)))
    })
}

fn robot_index(run: &Run, robot: &RobotSeries) -> usize {
    run.robots
        .iter()
        .position(|r| r.id == robot.id)
        .unwrap_or(0)
}

fn positions(robot: &RobotSeries, rows: usize) -> Vec<Option<P>> {
    (0..rows).map(|i| robot.position(i)).collect()
}
