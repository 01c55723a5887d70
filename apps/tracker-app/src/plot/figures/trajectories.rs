//! Figs. 4 and 5: the target's and the robots' paths over the run, and one robot's
//! first seconds with its planned arcs.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    DrawResult, FIGURE_MARGINS, Figure, GRAY, LEGEND, LEGEND_SAMPLE, Legend, P, PLAN_COLOR,
    Placement, ROBOT_COLORS, RobotSeries, Run, Side, TARGET_COLOR, ZOOM_S, aspect_distortion,
    bounds, chart_with_legend, configure_builder, draw_legend, draw_notes, draw_segments,
    draw_xy_mesh, pad, pixel_box, positions, robot_color, robot_index, runs, titled, traced,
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

    fn draw_placed<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        titles: bool,
        placed: &mut Placement,
    ) -> DrawResult
    where
        DB::ErrorType: 'static,
    {
        let run = self.run;
        let rows = run.time.len();
        root.fill(&WHITE)?;
        let area = titled(root, "Trajectories of the target and the robots", titles)?;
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
        let (x, y) = bounds(
            target
                .iter()
                .chain(paths.iter().flatten())
                .flatten()
                .copied(),
        )
        .ok_or("the run has no positions to draw")?;

        // The formation at the chosen events: the robots and the target, closed.
        let triangles: Vec<(usize, Vec<P>)> = self
            .triangle_rows()
            .into_iter()
            .filter_map(|row| {
                let mut vertices: Vec<P> =
                    run.robots.iter().filter_map(|r| r.position(row)).collect();
                vertices.push(target[row]?);
                (vertices.len() >= 3).then(|| {
                    vertices.push(vertices[0]);
                    (row, vertices)
                })
            })
            .collect();
        // The region Fig. 5 zooms into: two opposite corners.
        let zoom: Option<(P, P)> = self.zoom_robot.and_then(|robot| {
            let n = run.rows_within(ZOOM_S);
            let (zx, zy) = bounds(positions(robot, n).into_iter().flatten())?;
            let (zx, zy) = (pad(zx, 0.15, 0.02), pad(zy, 0.15, 0.02));
            Some(((zx.0, zy.0), (zx.1, zy.1)))
        });
        let zoom_outline =
            zoom.map(|((x0, y0), (x1, y1))| vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]);

        let target_label = if truth {
            "target (true)"
        } else {
            "target (estimated by robot 1)"
        };
        let source = if run.robots.iter().any(RobotSeries::has_truth) {
            ""
        } else {
            " (odometry)"
        };
        let robot_labels: Vec<String> = run
            .robots
            .iter()
            .map(|robot| format!("robot {}{source}", robot.id))
            .collect();
        let legend = Legend::new(
            (!triangles.is_empty())
                .then_some("formation at an event".to_string())
                .into_iter()
                .chain(std::iter::once(target_label.to_string()))
                .chain(robot_labels.iter().cloned()),
            LEGEND,
        );

        // Everything drawn, which the legend and the notes keep clear of.
        let target_runs = runs(target.iter().copied());
        let path_runs: Vec<Vec<Vec<P>>> = paths.iter().map(|p| runs(p.iter().copied())).collect();
        let data: Vec<Vec<P>> = target_runs
            .iter()
            .chain(path_runs.iter().flatten())
            .chain(triangles.iter().map(|(_, t)| t))
            .chain(&zoom_outline)
            .cloned()
            .collect();
        let (mut chart, spot) = chart_with_legend(
            &area,
            // A tenth on each side: room for the notes outside the paths.
            (pad(x, 0.1, 0.05), pad(y, 0.1, 0.05)),
            true,
            &data,
            &legend,
            &Side::ALL,
            &FIGURE_MARGINS,
        )?;
        placed.legend(&chart, &spot, &data);
        draw_xy_mesh(&mut chart)?;

        // Notes beside points: each event's time at the target, and the zoom box's name.
        let mut notes: Vec<(String, P, (f64, f64))> = Vec::new();
        let mut obstacles = vec![spot.rect];
        let centre = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1));
        let triangle_style = GRAY.stroke_width(1);
        for (k, (row, vertices)) in triangles.iter().enumerate() {
            let label = (k == 0).then_some("formation at an event");
            draw_segments(
                &mut chart,
                std::slice::from_ref(vertices),
                triangle_style,
                true,
                label,
            )?;
            // Away from the drawing's centre (screen y is down).
            let t = vertices[vertices.len() - 2];
            let outward = (t.0 - centre.0, centre.1 - t.1);
            notes.push((format!("t = {:.0} s", run.time[*row]), t, outward));
        }
        if let (Some(corners), Some(outline)) = (zoom, zoom_outline) {
            let style = GRAY.stroke_width(1);
            chart.draw_series(DashedLineSeries::new(outline, 3, 3, style))?;
            // Below the box: above it the paths gather where the run starts.
            let below = (0.5 * (corners.0.0 + corners.1.0), corners.0.1);
            notes.push(("zoomed in".into(), below, (0.0, 1.0)));
            obstacles.push(pixel_box(&chart, corners));
        }
        let points = traced(&chart, &data);
        draw_notes(&area, &mut chart, &notes, (&obstacles, &points), placed)?;

        draw_segments(
            &mut chart,
            &target_runs,
            TARGET_COLOR.stroke_width(3),
            !truth,
            Some(target_label),
        )?;
        for (index, ((path, segments), label)) in
            paths.iter().zip(&path_runs).zip(&robot_labels).enumerate()
        {
            let color = robot_color(index);
            draw_segments(
                &mut chart,
                segments,
                color.stroke_width(1),
                false,
                Some(label),
            )?;
            if let Some(start) = path.iter().flatten().next() {
                chart.draw_series(std::iter::once(Circle::new(
                    *start,
                    5,
                    color.stroke_width(2),
                )))?;
            }
        }
        draw_legend(&mut chart, &legend, &spot)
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

    fn draw_placed<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        titles: bool,
        placed: &mut Placement,
    ) -> DrawResult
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
        let probe_area = titled(root, " ", titles)?;
        let pixels = configure_builder(&probe_area, &FIGURE_MARGINS)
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
        let area = titled(root, &title, titles)?;
        let source = if robot.has_truth() {
            "true"
        } else {
            "odometry"
        };
        let legend = Legend::new(
            [
                format!("robot {} ({source})", robot.id),
                "planned path (reference)".to_string(),
                "corrected start point at t_k".to_string(),
                format!("robot {} at t_k", robot.id),
                "planned end point of the arc".to_string(),
            ],
            LEGEND,
        );
        let path_runs = runs(path.iter().copied());
        let data: Vec<Vec<P>> = path_runs
            .iter()
            .chain(&arcs)
            .cloned()
            .chain(
                starts
                    .iter()
                    .chain(&at_events)
                    .chain(&ends)
                    .map(|&p| vec![p]),
            )
            .collect();
        let (mut chart, spot) = chart_with_legend(
            &area,
            (x, y),
            equal,
            &data,
            &legend,
            &Side::ALL,
            &FIGURE_MARGINS,
        )?;
        placed.legend(&chart, &spot, &data);
        draw_xy_mesh(&mut chart)?;

        let color = robot_color(robot_index(run, robot));
        let line = |k: usize| legend.lines[k].clone();
        draw_segments(
            &mut chart,
            &path_runs,
            color.stroke_width(2),
            false,
            Some(&line(0)),
        )?;
        draw_segments(
            &mut chart,
            &arcs,
            PLAN_COLOR.stroke_width(3),
            true,
            Some(&line(1)),
        )?;
        let circle_style = BLACK.stroke_width(2);
        chart
            .draw_series(starts.iter().map(|&p| Circle::new(p, 6, circle_style)))?
            .label(line(2))
            .legend(move |(x, y)| Circle::new((x + LEGEND_SAMPLE / 2, y), 6, circle_style));
        let star_style = color.stroke_width(2);
        chart
            .draw_series(at_events.iter().map(|&p| asterisk!(p, 7, star_style)))?
            .label(line(3))
            .legend(move |(x, y)| asterisk!((x + LEGEND_SAMPLE / 2, y), 7, star_style));
        let end_style = ROBOT_COLORS[3].filled();
        chart
            .draw_series(ends.iter().map(|&p| TriangleMarker::new(p, 7, end_style)))?
            .label(line(4))
            .legend(move |(x, y)| TriangleMarker::new((x + LEGEND_SAMPLE / 2, y), 7, end_style));
        draw_legend(&mut chart, &legend, &spot)
    }
}
