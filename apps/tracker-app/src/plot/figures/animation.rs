//! The run as an animated GIF's frames: the target, the robots with their view wedges
//! and bearing rays, their estimates and the paths so far, on axes in metres, with a
//! legend and each frame's time.

use std::error::Error;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    DrawResult, FONT, Legend, LegendStyle, Margins, P, Placement, Run, Side, TARGET_COLOR, XyChart,
    bounds, chart_with_legend, draw_legend, draw_segments, labels, pad, robot_color, runs,
    tick_label, xy_chart,
};

/// The animation's chart: small margins for its small text.
const MARGINS: Margins = Margins {
    margin: 10,
    right: 20,
    x_labels: 54,
    y_labels: 74,
};

/// The animation's legend, its text as large as the tick labels.
const LEGEND: LegendStyle = LegendStyle {
    font: TEXT_SIZE,
    sample: 22,
    margin: 8,
};

/// Pixels of the tick labels, the axis descriptions and the legend.
const TEXT_SIZE: u32 = 18;
/// Pixels of the time stamp above the chart, and of the band it is written in.
const TIME_SIZE: u32 = 24;
const TIME_BAND: u32 = 36;

/// The run as an animation: the target, the robots with their view wedges and bearing
/// rays, and the paths so far, one frame every few ticks. The chart's ranges and the
/// legend's spot are chosen once, over the whole run, so that no frame moves them.
pub struct Animation<'r> {
    run: &'r Run,
    frames: Vec<usize>,
    x: (f64, f64),
    y: (f64, f64),
    legend: Legend,
    spot: labels::Spot,
    #[allow(dead_code, reason = "the tests look at it")]
    placed: Placement,
}

impl<'r> Animation<'r> {
    pub const SIZE: (u32, u32) = (720, 720);

    /// The animation of `frames` (rows of the run, in order), laid out: the chart's
    /// ranges take in the whole run and room for the legend clear of every path.
    pub fn new(run: &'r Run, frames: Vec<usize>) -> Result<Self, Box<dyn Error>> {
        let target = runs(run.target.iter().copied());
        let paths: Vec<Vec<P>> = run
            .robots
            .iter()
            .flat_map(|r| runs((0..run.time.len()).map(|i| r.position(i))))
            .collect();
        let data: Vec<Vec<P>> = target.into_iter().chain(paths).collect();
        let (x, y) = bounds(data.iter().flatten().copied()).ok_or("nothing to draw")?;
        let legend = Self::legend(run);
        let (w, h) = Self::SIZE;
        let mut scratch = vec![0; (w * h * 3) as usize];
        let mut placed = Placement::default();
        let (x, y, spot) = {
            let root = BitMapBackend::with_buffer(&mut scratch, Self::SIZE).into_drawing_area();
            let (_, area) = root.split_vertically(TIME_BAND);
            let (chart, spot) = chart_with_legend(
                &area,
                (pad(x, 0.08, 0.1), pad(y, 0.08, 0.1)),
                true,
                &data,
                &legend,
                &Side::ALL,
                &MARGINS,
            )?;
            let (xr, yr) = (chart.x_range(), chart.y_range());
            placed.legend(&chart, &spot, &data);
            ((xr.start, xr.end), (yr.start, yr.end), spot)
        };
        Ok(Self {
            run,
            frames,
            x,
            y,
            legend,
            spot,
            placed,
        })
    }

    /// Where the legend went, and the run's paths it keeps clear of.
    #[allow(dead_code, reason = "the tests look at it")]
    pub fn placement(&self) -> &Placement {
        &self.placed
    }

    /// The rows drawn as frames, in order.
    pub fn frames(&self) -> &[usize] {
        &self.frames
    }

    /// The legend's lines: the target where the run knows it, each robot, what marks
    /// an estimate, a view and a bearing.
    fn legend(run: &Run) -> Legend {
        let target = run.has_target_truth().then(|| "target (true)".to_string());
        let robots = run.robots.iter().map(|r| format!("robot {}", r.id));
        Legend::new(
            target
                .into_iter()
                .chain(robots)
                .chain(["its estimate of the target", "its view and bearing"].map(String::from)),
            LEGEND,
        )
    }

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
        root.fill(&WHITE)?;
        let (band, area) = root.split_vertically(TIME_BAND);
        band.draw(&Text::new(
            format!("t = {:.1} s", run.time[row] - run.time[0]),
            (MARGINS.y_labels as i32 + MARGINS.margin as i32, 6),
            (FONT, TIME_SIZE).into_font(),
        ))?;
        let mut chart = xy_chart(&area, self.x, self.y, false, &MARGINS)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .x_labels(5)
            .y_labels(5)
            .x_label_formatter(&|v| tick_label(*v, 1))
            .y_label_formatter(&|v| tick_label(*v, 1))
            .label_style((FONT, TEXT_SIZE))
            .axis_desc_style((FONT, TEXT_SIZE))
            .light_line_style(WHITE)
            .bold_line_style(WHITE)
            .draw()?;
        // The wedges first, under everything: they are opaque tints.
        for index in 0..run.robots.len() {
            self.draw_view(&mut chart, index, row)?;
        }
        if run.has_target_truth() {
            let path = runs(run.target[..=row].iter().copied());
            draw_segments(&mut chart, &path, TARGET_COLOR.stroke_width(1), false, None)?;
        }
        for (index, robot) in run.robots.iter().enumerate() {
            let path = runs((0..=row).map(|i| robot.position(i)));
            let style = pale(robot_color(index), 0.5).stroke_width(1);
            draw_segments(&mut chart, &path, style, false, None)?;
        }
        if let Some(t) = run.target[row] {
            chart.draw_series(std::iter::once(Circle::new(t, 7, TARGET_COLOR.filled())))?;
        }
        for index in 0..run.robots.len() {
            self.draw_robot(&mut chart, index, row)?;
        }
        self.draw_legend(&mut chart)
    }

    /// Where a robot's camera sees at `row`: its lens, and the points at its reach
    /// `angle` off its heading.
    fn camera_at(&self, index: usize, row: usize) -> Option<(P, impl Fn(f64) -> P)> {
        let robot = &self.run.robots[index];
        let ((px, py), heading) = (robot.position(row)?, robot.heading(row)?);
        let camera = self.run.camera;
        let lens = (
            px + camera.mount_offset_m * heading.cos(),
            py + camera.mount_offset_m * heading.sin(),
        );
        let at = move |angle: f64| {
            let a = heading + angle;
            (
                lens.0 + camera.max_range_m * a.cos(),
                lens.1 + camera.max_range_m * a.sin(),
            )
        };
        Some((lens, at))
    }

    /// A robot's view wedge at `row`, filled and outlined.
    fn draw_view<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut XyChart<'a, DB>,
        index: usize,
        row: usize,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let Some((lens, at)) = self.camera_at(index, row) else {
            return Ok(());
        };
        let half_view = 0.5 * self.run.camera.field_of_view_rad;
        let colour = robot_color(index);
        let wedge = vec![lens, at(half_view), at(-half_view), lens];
        chart.draw_series(std::iter::once(Polygon::new(
            wedge.clone(),
            pale(colour, 0.12).filled(),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(wedge, pale(colour, 0.6))))?;
        Ok(())
    }

    /// One robot at `row`: its bearing ray, its estimate and its body with its
    /// heading.
    fn draw_robot<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut XyChart<'a, DB>,
        index: usize,
        row: usize,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let robot = &self.run.robots[index];
        let colour = robot_color(index);
        let (Some((px, py)), Some(heading), Some((lens, at))) = (
            robot.position(row),
            robot.heading(row),
            self.camera_at(index, row),
        ) else {
            return Ok(());
        };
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
        Ok(())
    }

    /// The legend, in its spot: empty series carry its entries, in its lines' order.
    fn draw_legend<'a, DB: DrawingBackend + 'a>(&self, chart: &mut XyChart<'a, DB>) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let mut lines = self.legend.lines.iter();
        let half = LEGEND.sample / 2;
        let none = std::iter::empty::<EmptyElement<P, DB>>;
        if self.run.has_target_truth()
            && let Some(line) = lines.next()
        {
            chart
                .draw_series(none())?
                .label(line)
                .legend(move |(x, y)| Circle::new((x + half, y), 6, TARGET_COLOR.filled()));
        }
        for index in 0..self.run.robots.len() {
            let colour = robot_color(index);
            if let Some(line) = lines.next() {
                chart
                    .draw_series(none())?
                    .label(line)
                    .legend(move |(x, y)| Circle::new((x + half, y), 8, colour.filled()));
            }
        }
        let grey = RGBColor(90, 90, 90);
        if let Some(line) = lines.next() {
            chart
                .draw_series(none())?
                .label(line)
                .legend(move |(x, y)| Cross::new((x + half, y), 6, grey.stroke_width(2)));
        }
        if let Some(line) = lines.next() {
            let sample = LEGEND.sample;
            chart
                .draw_series(none())?
                .label(line)
                .legend(move |(x, y)| {
                    let wedge = vec![(0, 0), (sample, -8), (sample, 8), (0, 0)];
                    EmptyElement::at((x, y))
                        + Polygon::new(wedge.clone(), pale(grey, 0.12).filled())
                        + PathElement::new(wedge, pale(grey, 0.6))
                        + PathElement::new(vec![(0, 0), (sample, 2)], grey.stroke_width(2))
                });
        }
        draw_legend(chart, &self.legend, &self.spot)
    }
}

/// `colour` mixed with white, `amount` of it: an opaque tint, so that overlapping
/// wedges and paths do not blend into more colours than a GIF's palette holds.
fn pale(colour: RGBColor, amount: f64) -> RGBColor {
    let mix = |c: u8| (255.0 - amount * (255.0 - f64::from(c))).round() as u8;
    RGBColor(mix(colour.0), mix(colour.1), mix(colour.2))
}
