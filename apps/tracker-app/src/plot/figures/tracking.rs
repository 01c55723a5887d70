//! Figs. 6 and 7: how one robot tracks, its distance and bearing to the target against
//! the desired ones, and the target path it estimated against the true one.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{
    DrawResult, FIGURE_MARGINS, Figure, LEGEND, Legend, P, Placement, RobotSeries, Run, Setup,
    Side, TARGET_COLOR, bounds, chart_with_legend, configure_builder, draw_legend, draw_mesh,
    draw_segments, draw_xy_mesh, pad, robot_color, robot_index, runs, symbol, titled, wrap_angle,
};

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

    fn draw_placed<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        titles: bool,
        placed: &mut Placement,
    ) -> DrawResult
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
        let title = format!(
            "Robot {id}: {} and {}, first {:.0} s",
            symbol('d', id),
            symbol('α', id),
            t.1 - t.0
        );
        let area = titled(root, &title, titles)?;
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
            let level = vec![(t.0, desired), (t.1, desired)];
            let legend = Legend::new(
                [
                    format!("desired {name} = {desired:.3} {unit}"),
                    format!("{name} (true)"),
                ],
                LEGEND,
            );
            let (mut chart, spot) = chart_with_legend(
                panel,
                (t, y),
                false,
                &[level.clone(), series.clone()],
                &legend,
                &[Side::Top, Side::Bottom],
                &FIGURE_MARGINS,
            )?;
            placed.legend(&chart, &spot, &[level.clone(), series.clone()]);
            draw_mesh(&mut chart, "time [s]", &y_desc, 0, y_decimals)?;
            draw_segments(
                &mut chart,
                &[level],
                BLACK.stroke_width(3),
                true,
                Some(&legend.lines[0]),
            )?;
            draw_segments(
                &mut chart,
                std::slice::from_ref(&series),
                robot_color(robot_index(self.run, self.robot)).stroke_width(2),
                false,
                Some(&legend.lines[1]),
            )?;
            draw_legend(&mut chart, &legend, &spot)?;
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
        let estimate = runs(self.robot.estimate.iter().copied());
        let truth = runs(run.target.iter().copied());
        let all: Vec<Vec<P>> = estimate.iter().chain(&truth).cloned().collect();
        let (x, y) = bounds(all.iter().flatten().copied()).ok_or("no target positions to draw")?;
        root.fill(&WHITE)?;
        let area = titled(root, "Estimated against true target path", titles)?;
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
        let legend = Legend::new(
            [
                format!("target estimated by robot {}", self.robot.id),
                "target (true)".to_string(),
            ],
            LEGEND,
        );
        let (mut chart, spot) = chart_with_legend(
            &path_area,
            (pad(x, 0.05, 0.05), pad(y, 0.05, 0.05)),
            true,
            &all,
            &legend,
            &Side::ALL,
            &FIGURE_MARGINS,
        )?;
        placed.legend(&chart, &spot, &all);
        draw_xy_mesh(&mut chart)?;
        draw_segments(
            &mut chart,
            &estimate,
            robot_color(robot_index(run, self.robot)).stroke_width(3),
            true,
            Some(&legend.lines[0]),
        )?;
        draw_segments(
            &mut chart,
            &truth,
            TARGET_COLOR.stroke_width(1),
            false,
            Some(&legend.lines[1]),
        )?;
        draw_legend(&mut chart, &legend, &spot)?;
        if let Some(panel) = error_area {
            let t = (run.time[0], run.time[0] + run.duration_s().max(1e-3));
            let top = errors.iter().fold(0.0f64, |m, e| m.max(e.1)).max(1.0);
            let mut chart = configure_builder(&panel, &FIGURE_MARGINS)
                .build_cartesian_2d(t.0..t.1, 0.0..1.05 * top)?;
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
