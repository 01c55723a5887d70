//! Figs. 4 and 5: the target's and the robots' paths over the run, and one robot's
//! first seconds with its planned arcs.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    DrawResult, FONT, Figure, GRAY, LEGEND_SAMPLE, P, PLAN_COLOR, ROBOT_COLORS, RobotSeries, Run,
    TARGET_COLOR, TITLE_SIZE, ZOOM_S, aspect_distortion, bounds, configure_builder,
    draw_legend_clear_of, draw_notes, draw_segments, draw_xy_mesh, legend_region, pad, positions,
    robot_color, robot_index, runs, xy_chart,
};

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
