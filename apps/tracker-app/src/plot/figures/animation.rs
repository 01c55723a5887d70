//! The run as an animated GIF's frames: the target, the robots with their view wedges
//! and bearing rays, their estimates and the paths so far.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    DrawResult, FONT, P, Run, TARGET_COLOR, bounds, draw_segments, pad, robot_color, runs, xy_chart,
};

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
