//! The design command's figure: the best bound against the heading margin.

use std::path::{Path, PathBuf};

use eval::design::{DesignAppError, MARGIN_SWEEP_DEG, bound_by_margin};
use plotters::prelude::*;
use tracker_core::planning::design::DesignProblem;

/// The bound against the heading margin, one line per team size (each with the
/// range it needs), as `<stem>.png` and `<stem>.svg`.
pub fn draw(problem: &DesignProblem, stem: &Path) -> Result<Vec<PathBuf>, DesignAppError> {
    crate::plot::register_font();
    let series = bound_by_margin(problem);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let failed = |path: &Path| {
        let path = path.to_path_buf();
        move |e: Box<dyn std::error::Error>| DesignAppError::Draw {
            path,
            reason: e.to_string(),
        }
    };
    chart(
        BitMapBackend::new(&png, FIGURE_SIZE).into_drawing_area(),
        &series,
    )
    .map_err(failed(&png))?;
    chart(
        SVGBackend::new(&svg, FIGURE_SIZE).into_drawing_area(),
        &series,
    )
    .map_err(failed(&svg))?;
    Ok(vec![png, svg])
}

const FIGURE_SIZE: (u32, u32) = (720, 480);

fn chart<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    series: &[(usize, Vec<(f64, f64)>)],
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let top = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|&(_, b)| b))
        .fold(1.0_f64, f64::max)
        * 1.1;
    root.fill(&WHITE)?;
    let last_margin = MARGIN_SWEEP_DEG[MARGIN_SWEEP_DEG.len() - 1];
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Best line-abreast bound against the heading margin",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..last_margin, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("heading margin (deg), on top of formation error and target radius")
        .y_desc("bound (mm)")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (index, (robots, points)) in series.iter().enumerate() {
        let colour = Palette99::pick(index).to_rgba();
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))?
            .label(format!("{robots} robots"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use eval::design::{DesignOptions, problem_of};
    use team_file::Team;

    #[test]
    fn the_figure_is_written_as_png_and_svg() {
        let base = Team::built_in("paper-simulation").expect("built in");
        let problem = problem_of(&base, &DesignOptions::khepera(2));
        let dir = tempfile::tempdir().expect("temp dir");
        let files = draw(&problem, &dir.path().join("design")).expect("drawn");
        assert_eq!(files.len(), 2);
        for path in files {
            let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            assert!(size > 100, "{}: {size} bytes", path.display());
        }
    }
}
