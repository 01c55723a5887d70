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
use plotters::element::{DashedPathElement, MultiLineText};
use plotters::prelude::*;

use super::data::{P, RobotSeries, Run, Setup};
use super::labels::{self, Px};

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
/// notes stay inside the plot, clear of `obstacles` (pixels) and of each other, and
/// cover the fewest of `points` (the data drawn, in pixels); `placed` learns where.
fn draw_notes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &mut XyChart<'_, DB>,
    notes: &[(String, P, (f64, f64))],
    (obstacles, points): (&[labels::Rect], &[Px]),
    placed: &mut Placement,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = (FONT, NOTE_SIZE).into_font().color(&GRAY);
    let mut wanted = Vec::with_capacity(notes.len());
    for (text, at, preferred) in notes {
        wanted.push(labels::Label {
            anchor: chart.backend_coord(at),
            size: area.estimate_text_size(text, &style)?,
            preferred: *preferred,
        });
    }
    let bounds = plot_rect(chart);
    let offsets = labels::place(&wanted, bounds, obstacles, points);
    let mut boxes = Vec::with_capacity(notes.len());
    for (((text, at, _), offset), label) in notes.iter().zip(&offsets).zip(&wanted) {
        chart.draw_series(std::iter::once(
            EmptyElement::at(*at) + Text::new(text.clone(), *offset, style.clone()),
        ))?;
        boxes.push(label.boxed(*offset));
    }
    placed.notes.push(Notes {
        labels: wanted,
        bounds,
        obstacles: obstacles.to_vec(),
        points: points.to_vec(),
        boxes,
    });
    Ok(())
}

/// The chart's plotting area, in the backend's pixels.
fn plot_rect<DB: DrawingBackend>(chart: &XyChart<'_, DB>) -> labels::Rect {
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    labels::Rect {
        x: xs.start,
        y: ys.start,
        w: xs.end - xs.start,
        h: ys.end - ys.start,
    }
}

/// The box `(a, b)` (two opposite corners in data coordinates) in the chart's pixels.
fn pixel_box<DB: DrawingBackend>(chart: &XyChart<'_, DB>, (a, b): (P, P)) -> labels::Rect {
    let (a, b) = (chart.backend_coord(&a), chart.backend_coord(&b));
    labels::Rect {
        x: a.0.min(b.0),
        y: a.1.min(b.1),
        w: (a.0 - b.0).abs(),
        h: (a.1 - b.1).abs(),
    }
}

/// Pixels between two points [`traced`] keeps at most.
const TRACE_STEP_PX: f64 = 3.0;

/// `data`'s polylines in the chart's pixels, with points every few pixels along their
/// lines: what a legend or a note must keep clear of.
fn traced<DB: DrawingBackend>(chart: &XyChart<'_, DB>, data: &[Vec<P>]) -> Vec<Px> {
    let paths: Vec<Vec<Px>> = data
        .iter()
        .map(|path| path.iter().map(|p| chart.backend_coord(p)).collect())
        .collect();
    labels::trace(paths.iter().map(Vec::as_slice), TRACE_STEP_PX)
}

/// A figure that can draw itself on a drawing area of a given size, with its title
/// above it or (`titles` false, for a paper's own captions) without.
pub trait Figure {
    fn size(&self) -> (u32, u32);

    /// Draws the figure, telling `placed` where its legends and notes went.
    fn draw_placed<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        titles: bool,
        placed: &mut Placement,
    ) -> DrawResult
    where
        DB::ErrorType: 'static;

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, titles: bool) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        self.draw_placed(root, titles, &mut Placement::default())
    }
}

/// Where a figure put its legends and notes, and the points of the data they keep
/// clear of, in the backend's pixels: what the tests look at.
#[derive(Debug, Clone, Default)]
pub struct Placement {
    /// Each legend's box, and the data of its chart.
    pub legends: Vec<(labels::Rect, Vec<Px>)>,
    /// Each chart's notes, with what they were placed among.
    pub notes: Vec<Notes>,
}

/// A chart's notes: what [`labels::place`] was given and the boxes it chose (each the
/// text's, with the room kept around it).
#[derive(Debug, Clone)]
#[allow(dead_code, reason = "the tests look at it")]
pub struct Notes {
    pub labels: Vec<labels::Label>,
    pub bounds: labels::Rect,
    pub obstacles: Vec<labels::Rect>,
    pub points: Vec<Px>,
    pub boxes: Vec<labels::Rect>,
}

impl Placement {
    fn legend<DB: DrawingBackend>(
        &mut self,
        chart: &XyChart<'_, DB>,
        spot: &labels::Spot,
        data: &[Vec<P>],
    ) {
        self.legends.push((spot.rect, traced(chart, data)));
    }
}

/// The area under `title` on `root`, or all of `root` without titles.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    titles: bool,
) -> Result<DrawingArea<DB, Shift>, Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    Ok(if titles {
        root.titled(title, (FONT, TITLE_SIZE))?
    } else {
        root.clone()
    })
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

/// The room around a chart's plot, in pixels: its margin (the right one apart), and
/// the areas for the tick labels and axis descriptions below it and beside it.
#[derive(Debug, Clone, Copy)]
pub struct Margins {
    pub margin: u32,
    pub right: u32,
    pub x_labels: u32,
    pub y_labels: u32,
}

/// The figures' margins: room for their large tick labels and axis descriptions.
pub const FIGURE_MARGINS: Margins = Margins {
    margin: 18,
    right: 36,
    x_labels: 100,
    y_labels: 150,
};

fn configure_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    margins: &Margins,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(margins.margin)
        .margin_right(margins.right)
        .x_label_area_size(margins.x_labels)
        .y_label_area_size(margins.y_labels);
    builder
}

/// An x-y chart in metres; with `equal` the two axes share one scale.
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
    equal: bool,
    margins: &Margins,
) -> Result<XyChart<'a, DB>, Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let (x, y) = if equal {
        // Build once to learn the plotting area's size in pixels.
        let probe = configure_builder(area, margins).build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
        equalise(x, y, probe.plotting_area().dim_in_pixel())
    } else {
        (x, y)
    };
    Ok(configure_builder(area, margins).build_cartesian_2d(x.0..x.1, y.0..y.1)?)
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

/// How a legend is drawn: its font, the length of its line samples and its margin, in
/// pixels. Its size follows from these and its lines ([`Legend::size`]).
#[derive(Debug, Clone, Copy)]
pub struct LegendStyle {
    pub font: u32,
    pub sample: i32,
    pub margin: u32,
}

/// The figures' legends.
pub const LEGEND: LegendStyle = LegendStyle {
    font: LEGEND_SIZE,
    sample: LEGEND_SAMPLE,
    margin: 12,
};

/// Pixels between a legend and the edge of the plot.
const LEGEND_INSET: i32 = 5;
/// Pixels a legend keeps clear of the data around it.
pub const LEGEND_CLEARANCE: i32 = 8;
/// The most a plot's range grows on one side to make room for its legend, in legends.
const MAX_GROWTH: f64 = 8.0;
/// Halvings of the growth step: the growth found is within a sixteenth of the
/// legend's room of the least.
const GROWTH_BISECTIONS: usize = 4;

/// A legend: its lines, in the order the series are drawn, and its look.
#[derive(Debug, Clone)]
pub struct Legend {
    pub lines: Vec<String>,
    pub style: LegendStyle,
}

impl Legend {
    pub fn new(lines: impl IntoIterator<Item = impl Into<String>>, style: LegendStyle) -> Self {
        Self {
            lines: lines.into_iter().map(Into::into).collect(),
            style,
        }
    }

    /// The size plotters draws the legend in, in pixels (its own arithmetic).
    pub fn size(&self) -> Result<(u32, u32), Box<dyn Error>> {
        let font: TextStyle = (FONT, self.style.font).into();
        let mut text = MultiLineText::<_, &str>::new((0, 0), &font);
        for line in &self.lines {
            text.push_line(line.as_str());
        }
        let (w, h) = text
            .estimate_dimension()
            .map_err(|e| format!("cannot measure the legend: {e:?}"))?;
        let margin = 2 * self.style.margin as i32;
        let w = w + self.sample_area() as i32 + margin;
        Ok((w.max(0) as u32, (h + margin).max(0) as u32))
    }

    /// Pixels before each line's text, for its sample.
    fn sample_area(&self) -> u32 {
        (self.style.sample + 12).max(0) as u32
    }
}

/// A side of the plot whose range can grow to make room for a legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Top,
    Right,
    Bottom,
    Left,
}

impl Side {
    pub const ALL: [Side; 4] = [Side::Top, Side::Right, Side::Bottom, Side::Left];
}

/// The chart of ranges `x` and `y` (equal scales with `equal`) on `area`, and where
/// its legend goes: the spot of the plot that covers the fewest of
/// `data`'s lines and points ([`labels::emptiest_spot`]). When every spot covers
/// some, the range grows on one of `sides`, the least that clears a spot (to a
/// sixteenth of the legend), on the side that leaves the data the most pixels.
fn chart_with_legend<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    (x, y): ((f64, f64), (f64, f64)),
    equal: bool,
    data: &[Vec<P>],
    legend: &Legend,
    sides: &[Side],
    margins: &Margins,
) -> Result<(XyChart<'a, DB>, labels::Spot), Box<dyn Error>>
where
    DB::ErrorType: 'static,
{
    let size = legend.size()?;
    let layout = |x: (f64, f64), y: (f64, f64)| -> Result<_, Box<dyn Error>> {
        let chart = xy_chart(area, x, y, equal, margins)?;
        let spot = labels::emptiest_spot(
            size,
            plot_rect(&chart),
            LEGEND_INSET,
            LEGEND_CLEARANCE,
            &traced(&chart, data),
        );
        Ok((chart, spot))
    };
    let (chart, spot) = layout(x, y)?;
    if spot.covered == 0 {
        return Ok((chart, spot));
    }
    // Data units per pixel on each axis; their product is what a pixel holds.
    let scale = |chart: &XyChart<'_, DB>| {
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let (xr, yr) = (chart.x_range(), chart.y_range());
        (
            (xr.end - xr.start) / f64::from(pw.max(1)),
            (yr.end - yr.start) / f64::from(ph.max(1)),
        )
    };
    let room = (
        f64::from(size.0) + f64::from(2 * (LEGEND_INSET + LEGEND_CLEARANCE)),
        f64::from(size.1) + f64::from(2 * (LEGEND_INSET + LEGEND_CLEARANCE)),
    );
    // The chart with the range grown on `side` by `times` the legend's room, counted
    // at the first chart's scale.
    let (sx, sy) = scale(&chart);
    let grown = |side: Side, times: f64| {
        let (mut gx, mut gy) = (x, y);
        match side {
            Side::Top => gy.1 += times * room.1 * sy,
            Side::Bottom => gy.0 -= times * room.1 * sy,
            Side::Right => gx.1 += times * room.0 * sx,
            Side::Left => gx.0 -= times * room.0 * sx,
        }
        layout(gx, gy)
    };
    let area_per_pixel = |c: &XyChart<'_, DB>| {
        let (sx, sy) = scale(c);
        sx * sy
    };
    let mut best = (chart, spot);
    for &side in sides {
        // Double the growth until a spot is clear, then halve the step back to the
        // least growth that clears one.
        let mut times = 1.0;
        let mut found = grown(side, times)?;
        while found.1.covered > 0 && times < MAX_GROWTH {
            times *= 2.0;
            found = grown(side, times)?;
        }
        if found.1.covered == 0 {
            let mut step = 0.5 * times;
            for _ in 0..GROWTH_BISECTIONS {
                step *= 0.5;
                let less = grown(side, times - step)?;
                if less.1.covered == 0 {
                    times -= step;
                    found = less;
                }
            }
        }
        let better =
            (found.1.covered, area_per_pixel(&found.0)) < (best.1.covered, area_per_pixel(&best.0));
        if better {
            best = found;
        }
    }
    Ok(best)
}

/// Draws the chart's legend in `spot` (backend pixels, from [`chart_with_legend`]).
fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut XyChart<'a, DB>,
    legend: &Legend,
    spot: &labels::Spot,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let plot = plot_rect(chart);
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::Coordinate(
            spot.rect.x - plot.x,
            spot.rect.y - plot.y,
        ))
        .margin(legend.style.margin)
        .legend_area_size(legend.sample_area())
        .label_font((FONT, legend.style.font))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(150, 150, 150))
        .draw()?;
    Ok(())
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
