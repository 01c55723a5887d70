//! The four figures of the paper's section IV, drawn on any plotters backend.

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

/// A six-spoke asterisk of radius `$r` pixels at `$at`.
macro_rules! asterisk {
    ($at:expr, $r:expr, $style:expr) => {{
        let (r, style): (i32, ShapeStyle) = ($r, $style);
        let d = (f64::from(r) * 0.866).round() as i32;
        let h = r / 2;
        EmptyElement::at($at)
            + PathElement::new(vec![(-r, 0), (r, 0)], style)
            + PathElement::new(vec![(-h, -d), (h, d)], style)
            + PathElement::new(vec![(-h, d), (h, -d)], style)
    }};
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

/// Fig. 4: the target (thick), the robots (thin), the formation at five events.
pub struct Trajectories<'r> {
    pub run: &'r Run,
    /// The robot Fig. 5 zooms into, to mark its region.
    pub zoom_robot: Option<&'r RobotSeries>,
}

impl Trajectories<'_> {
    /// Rows of the events whose formation is drawn: the first, then four spread over
    /// the run.
    fn triangle_rows(&self) -> Vec<usize> {
        let run = self.run;
        let events: Vec<usize> = match run.robots.first() {
            Some(r) if r.event_tick.iter().any(|&e| e) => {
                (0..run.time.len()).filter(|&i| r.event_tick[i]).collect()
            }
            _ => (0..run.time.len()).collect(),
        };
        let mut rows: Vec<usize> = Vec::new();
        for k in 0..5 {
            if let Some(row) = run.first_row_from(&events, f64::from(k) / 5.0)
                && rows.last() != Some(&row)
            {
                rows.push(row);
            }
        }
        rows
    }
}

impl Figure for Trajectories<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.run;
        let rows = run.time.len();
        root.fill(&WHITE)?;
        let area = root.titled(
            "Trajectories of the target and the robots",
            (FONT, TITLE_SIZE),
        )?;
        let truth = run.has_target_truth();
        let target: Vec<Option<P>> = if truth {
            run.target.clone()
        } else {
            run.robots
                .first()
                .map(|r| r.estimate.clone())
                .unwrap_or_default()
        };
        let paths: Vec<Vec<Option<P>>> = run.robots.iter().map(|r| positions(r, rows)).collect();
        let all: Vec<P> = target
            .iter()
            .chain(paths.iter().flatten())
            .flatten()
            .copied()
            .collect();
        let (x, y) = bounds(all.iter().copied()).ok_or("the run has no positions to draw")?;
        let mut chart = xy_chart(&area, pad(x, 0.05, 0.05), pad(y, 0.05, 0.05), true)?;
        draw_xy_mesh(&mut chart)?;

        // Notes beside points: each event's time at the target, and the zoom box's name.
        let mut notes: Vec<(String, P, (f64, f64))> = Vec::new();
        let mut keep_clear: Vec<(P, P)> = Vec::new();
        let centre = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1));
        let triangle_style = GRAY.stroke_width(1);
        for (k, &row) in self.triangle_rows().iter().enumerate() {
            let mut vertices: Vec<P> = run.robots.iter().filter_map(|r| r.position(row)).collect();
            let Some(t) = target[row] else { continue };
            vertices.push(t);
            if vertices.len() < 3 {
                continue;
            }
            vertices.push(vertices[0]);
            let label = (k == 0).then_some("formation at an event");
            draw_segments(&mut chart, &[vertices], triangle_style, true, label)?;
            // Away from the drawing's centre (screen y is down).
            let outward = (t.0 - centre.0, centre.1 - t.1);
            notes.push((format!("t = {:.0} s", run.time[row]), t, outward));
        }

        if let Some(robot) = self.zoom_robot {
            let n = run.rows_within(ZOOM_S);
            if let Some((zx, zy)) = bounds(positions(robot, n).into_iter().flatten()) {
                let (zx, zy) = (pad(zx, 0.15, 0.02), pad(zy, 0.15, 0.02));
                let style = GRAY.stroke_width(1);
                let corners = vec![
                    (zx.0, zy.0),
                    (zx.1, zy.0),
                    (zx.1, zy.1),
                    (zx.0, zy.1),
                    (zx.0, zy.0),
                ];
                chart.draw_series(DashedLineSeries::new(corners, 3, 3, style))?;
                notes.push(("zoomed in".into(), (zx.0, zy.1), (0.0, -1.0)));
                keep_clear.push(((zx.0, zy.0), (zx.1, zy.1)));
            }
        }
        keep_clear.push(legend_region(&chart, &all));
        draw_notes(&area, &mut chart, &notes, &keep_clear)?;

        let target_label = if truth {
            "target (true)"
        } else {
            "target (estimated by robot 1)"
        };
        draw_segments(
            &mut chart,
            &runs(target.iter().copied()),
            TARGET_COLOR.stroke_width(3),
            !truth,
            Some(target_label),
        )?;
        let source = if run.robots.iter().any(RobotSeries::has_truth) {
            ""
        } else {
            " (odometry)"
        };
        for (index, (robot, path)) in run.robots.iter().zip(&paths).enumerate() {
            let color = robot_color(index);
            let label = format!("robot {}{source}", robot.id);
            draw_segments(
                &mut chart,
                &runs(path.iter().copied()),
                color.stroke_width(1),
                false,
                Some(&label),
            )?;
            if let Some(start) = path.iter().flatten().next() {
                chart.draw_series(std::iter::once(Circle::new(
                    *start,
                    5,
                    color.stroke_width(2),
                )))?;
            }
        }
        draw_legend_clear_of(&mut chart, &all)
    }
}

/// Fig. 5: one robot's first seconds, its planned arcs and the points at events.
pub struct RobotZoom<'r> {
    pub run: &'r Run,
    pub robot: &'r RobotSeries,
}

impl Figure for RobotZoom<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let (run, robot) = (self.run, self.robot);
        let n = run.rows_within(ZOOM_S);
        let path = positions(robot, n);
        let mut arcs: Vec<Vec<P>> = Vec::new();
        let mut current: Vec<P> = Vec::new();
        for i in 0..n {
            if robot.event_tick[i] && !current.is_empty() {
                arcs.push(std::mem::take(&mut current));
            }
            if let Some(p) = robot.reference[i] {
                current.push(p);
            }
        }
        let last_closed = n < run.time.len() && robot.event_tick[n];
        if !current.is_empty() {
            arcs.push(current);
        }
        // Where each arc was heading at the next event: one tick past its last point.
        let ends: Vec<P> = arcs
            .iter()
            .enumerate()
            .filter(|(k, _)| *k + 1 < arcs.len() || last_closed)
            .filter_map(|(_, arc)| match arc.as_slice() {
                [.., a, b] => Some((2.0 * b.0 - a.0, 2.0 * b.1 - a.1)),
                _ => None,
            })
            .collect();
        let event_rows: Vec<usize> = (0..n).filter(|&i| robot.event_tick[i]).collect();
        let starts: Vec<P> = event_rows
            .iter()
            .filter_map(|&i| robot.reference[i])
            .collect();
        let at_events: Vec<P> = event_rows.iter().filter_map(|&i| path[i]).collect();

        let all: Vec<P> = path
            .iter()
            .flatten()
            .chain(arcs.iter().flatten())
            .chain(&ends)
            .copied()
            .collect();
        let (x, y) = bounds(all.iter().copied()).ok_or("the robot has no positions to draw")?;
        let (x, y) = (pad(x, 0.08, 0.01), pad(y, 0.08, 0.01));

        root.fill(&WHITE)?;
        // Equal scales unless that would squash the interesting axis more than 2.5 times.
        let probe_area = root.titled(" ", (FONT, TITLE_SIZE))?;
        let pixels = configure_builder(&probe_area)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)?
            .plotting_area()
            .dim_in_pixel();
        let equal = aspect_distortion(x, y, pixels) <= 2.5;
        let title = format!(
            "Robot {}, first {ZOOM_S:.0} s{}",
            robot.id,
            if equal {
                ""
            } else {
                " (x and y scales differ)"
            }
        );
        let area = root.titled(&title, (FONT, TITLE_SIZE))?;
        let mut chart = xy_chart(&area, x, y, equal)?;
        draw_xy_mesh(&mut chart)?;

        let color = robot_color(robot_index(run, robot));
        let source = if robot.has_truth() {
            "true"
        } else {
            "odometry"
        };
        draw_segments(
            &mut chart,
            &runs(path.iter().copied()),
            color.stroke_width(2),
            false,
            Some(&format!("robot {} ({source})", robot.id)),
        )?;
        draw_segments(
            &mut chart,
            &arcs,
            PLAN_COLOR.stroke_width(3),
            true,
            Some("planned path (reference)"),
        )?;
        let circle_style = BLACK.stroke_width(2);
        chart
            .draw_series(starts.iter().map(|&p| Circle::new(p, 6, circle_style)))?
            .label("corrected start point at t_k")
            .legend(move |(x, y)| Circle::new((x + LEGEND_SAMPLE / 2, y), 6, circle_style));
        let star_style = color.stroke_width(2);
        chart
            .draw_series(at_events.iter().map(|&p| asterisk!(p, 7, star_style)))?
            .label(format!("robot {} at t_k", robot.id))
            .legend(move |(x, y)| asterisk!((x + LEGEND_SAMPLE / 2, y), 7, star_style));
        let end_style = ROBOT_COLORS[3].filled();
        chart
            .draw_series(ends.iter().map(|&p| TriangleMarker::new(p, 7, end_style)))?
            .label("planned end point of the arc")
            .legend(move |(x, y)| TriangleMarker::new((x + LEGEND_SAMPLE / 2, y), 7, end_style));
        draw_legend_clear_of(&mut chart, &all)
    }
}

/// Fig. 6: one robot's distance to the target and relative bearing against their
/// desired values.
pub struct DistanceBearing<'r> {
    pub run: &'r Run,
    pub robot: &'r RobotSeries,
    pub setup: &'r Setup,
}

impl DistanceBearing<'_> {
    /// Seconds shown: a quarter of the run, at least 30 s (or the whole run).
    pub fn window_s(run: &Run) -> f64 {
        let d = run.duration_s();
        d.min((0.25 * d).max(30.0))
    }

    /// (time, d, alpha) wherever the truth is known.
    fn samples(&self) -> Vec<(f64, f64, f64)> {
        let run = self.run;
        let n = run.rows_within(Self::window_s(run));
        (0..n)
            .filter_map(|i| {
                let (tx, ty) = run.target[i]?;
                let (rx, ry) = self.robot.truth[i]?;
                let heading = self.robot.true_heading[i]?;
                let d = (tx - rx).hypot(ty - ry);
                let alpha = wrap_angle((ty - ry).atan2(tx - rx) - heading);
                Some((run.time[i], d, alpha))
            })
            .collect()
    }

    pub fn available(&self) -> bool {
        !self.samples().is_empty()
    }
}

impl Figure for DistanceBearing<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let samples = self.samples();
        if samples.is_empty() {
            return Err("no ground truth for the distance and bearing".into());
        }
        let id = self.robot.id;
        let formation = &self.setup.formation;
        let offset = self.setup.role(id).slot(formation);
        let t = (
            self.run.time[0],
            self.run.time[0] + Self::window_s(self.run),
        );
        root.fill(&WHITE)?;
        let area = root.titled(
            &format!(
                "Robot {id}: {} and {}, first {:.0} s",
                symbol('d', id),
                symbol('α', id),
                t.1 - t.0
            ),
            (FONT, TITLE_SIZE),
        )?;
        let panels = area.split_evenly((2, 1));
        let d_name = symbol('d', id);
        let a_name = symbol('α', id);
        let specs = [
            (
                &panels[0],
                samples.iter().map(|s| (s.0, s.1)).collect::<Vec<P>>(),
                formation.desired_range(offset),
                format!("{d_name} [m]"),
                d_name.clone(),
                "m",
                3,
            ),
            (
                &panels[1],
                samples.iter().map(|s| (s.0, s.2.to_degrees())).collect(),
                formation.desired_bearing(offset).to_degrees(),
                format!("{a_name} [deg]"),
                a_name.clone(),
                "deg",
                1,
            ),
        ];
        for (panel, series, desired, y_desc, name, unit, y_decimals) in specs {
            let (_, y) = bounds(series.iter().copied()).ok_or("no samples")?;
            let y = pad((y.0.min(desired), y.1.max(desired)), 0.08, 1e-3);
            let mut chart = configure_builder(panel).build_cartesian_2d(t.0..t.1, y.0..y.1)?;
            draw_mesh(&mut chart, "time [s]", &y_desc, 0, y_decimals)?;
            draw_segments(
                &mut chart,
                &[vec![(t.0, desired), (t.1, desired)]],
                BLACK.stroke_width(3),
                true,
                Some(&format!("desired {name} = {desired:.3} {unit}")),
            )?;
            draw_segments(
                &mut chart,
                std::slice::from_ref(&series),
                robot_color(robot_index(self.run, self.robot)).stroke_width(2),
                false,
                Some(&format!("{name} (true)")),
            )?;
            let spot = legend_spot(&series, (t.0, t.1), y);
            draw_legend(&mut chart, spot)?;
        }
        Ok(())
    }
}

/// Fig. 7: the target path one robot estimated against the true one.
pub struct Estimate<'r> {
    pub run: &'r Run,
    pub robot: &'r RobotSeries,
}

impl Estimate<'_> {
    pub fn available(&self) -> bool {
        self.robot.estimate.iter().any(Option::is_some)
    }
}

impl Figure for Estimate<'_> {
    fn size(&self) -> (u32, u32) {
        (1000, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.run;
        let estimate = runs(self.robot.estimate.iter().copied());
        let truth = runs(run.target.iter().copied());
        let all: Vec<P> = estimate.iter().chain(&truth).flatten().copied().collect();
        let (x, y) = bounds(all.iter().copied()).ok_or("no target positions to draw")?;
        root.fill(&WHITE)?;
        let area = root.titled("Estimated against true target path", (FONT, TITLE_SIZE))?;
        // The error is millimetres on a path of decimetres: it gets its own panel.
        let errors: Vec<P> = (0..run.time.len())
            .filter_map(|i| {
                let (ex, ey) = self.robot.estimate[i]?;
                let (tx, ty) = run.target[i]?;
                Some((run.time[i], 1e3 * (ex - tx).hypot(ey - ty)))
            })
            .collect();
        let (path_area, error_area) = if errors.is_empty() {
            (area, None)
        } else {
            let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 62 / 100);
            (top, Some(bottom))
        };
        let mut chart = xy_chart(&path_area, pad(x, 0.05, 0.05), pad(y, 0.05, 0.05), true)?;
        draw_xy_mesh(&mut chart)?;
        draw_segments(
            &mut chart,
            &estimate,
            robot_color(robot_index(run, self.robot)).stroke_width(3),
            true,
            Some(&format!("target estimated by robot {}", self.robot.id)),
        )?;
        draw_segments(
            &mut chart,
            &truth,
            TARGET_COLOR.stroke_width(1),
            false,
            Some("target (true)"),
        )?;
        draw_legend_clear_of(&mut chart, &all)?;
        if let Some(panel) = error_area {
            let t = (run.time[0], run.time[0] + run.duration_s().max(1e-3));
            let top = errors.iter().fold(0.0f64, |m, e| m.max(e.1)).max(1.0);
            let mut chart =
                configure_builder(&panel).build_cartesian_2d(t.0..t.1, 0.0..1.05 * top)?;
            draw_mesh(&mut chart, "time [s]", "error [mm]", 0, 1)?;
            draw_segments(
                &mut chart,
                &[errors],
                robot_color(robot_index(run, self.robot)).stroke_width(2),
                false,
                None,
            )?;
        }
        Ok(())
    }
}

/// The run as an animation: the target, the robots with their view wedges and bearing
/// rays, and the paths so far, one frame every few ticks.
pub struct Animation<'r> {
    pub run: &'r Run,
    /// Rows drawn as frames, in order.
    pub frames: Vec<usize>,
}

impl Animation<'_> {
    pub const SIZE: (u32, u32) = (720, 720);

    /// Draws the frame of row `row`.
    pub fn draw_frame<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        row: usize,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.run;
        let everything = run.target.iter().flatten().copied().chain(
            run.robots
                .iter()
                .flat_map(|r| (0..run.time.len()).filter_map(|i| r.position(i))),
        );
        let (x, y) = bounds(everything).ok_or("nothing to draw")?;
        let (x, y) = (pad(x, 0.08, 0.1), pad(y, 0.08, 0.1));
        root.fill(&WHITE)?;
        let area = root.titled(&format!("t = {:.1} s", run.time[row]), (FONT, 28))?;
        let mut chart = xy_chart(&area, x, y, true)?;
        chart
            .configure_mesh()
            .x_labels(5)
            .y_labels(5)
            .label_style((FONT, 20))
            .light_line_style(RGBColor(240, 240, 240))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()?;
        let trail = |points: Vec<Option<P>>| runs(points);
        if run.has_target_truth() {
            let path = trail(run.target[..=row].to_vec());
            draw_segments(&mut chart, &path, TARGET_COLOR.stroke_width(1), false, None)?;
            if let Some(t) = run.target[row] {
                chart.draw_series(std::iter::once(Circle::new(t, 7, TARGET_COLOR.filled())))?;
            }
        }
        let camera = run.camera;
        let half_view = 0.5 * camera.field_of_view_rad;
        for (index, robot) in run.robots.iter().enumerate() {
            let colour = robot_color(index);
            let path = trail((0..=row).map(|i| robot.position(i)).collect());
            draw_segments(
                &mut chart,
                &path,
                colour.mix(0.5).stroke_width(1),
                false,
                None,
            )?;
            let (Some((px, py)), Some(heading)) = (robot.position(row), robot.heading(row)) else {
                continue;
            };
            let lens = (
                px + camera.mount_offset_m * heading.cos(),
                py + camera.mount_offset_m * heading.sin(),
            );
            let at = |angle: f64| {
                let a = heading + angle;
                (
                    lens.0 + camera.max_range_m * a.cos(),
                    lens.1 + camera.max_range_m * a.sin(),
                )
            };
            let wedge = vec![lens, at(half_view), at(-half_view), lens];
            chart.draw_series(std::iter::once(Polygon::new(
                wedge.clone(),
                colour.mix(0.12),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(wedge, colour.mix(0.6))))?;
            if let Some(alpha) = robot.bearing[row] {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![lens, at(alpha)],
                    colour.stroke_width(2),
                )))?;
            }
            if let Some(e) = robot.estimate[row] {
                chart.draw_series(std::iter::once(Cross::new(e, 6, colour.stroke_width(2))))?;
            }
            chart.draw_series(std::iter::once(Circle::new((px, py), 9, colour.filled())))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![
                    (px, py),
                    (px + 0.05 * heading.cos(), py + 0.05 * heading.sin()),
                ],
                BLACK.stroke_width(2),
            )))?;
        }
        Ok(())
    }
}
