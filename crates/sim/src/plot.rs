//! Figures of the experiments, drawn with plotters' SVG backend (no font files, no system
//! libraries): the pickup figure of the paper (attempted and successful pickups against the
//! number of balloons, one line per swarm size, mean ± standard deviation over seeds) and a
//! MAPD bar chart (deliveries per configuration, the paper's single test as a marker).

use crate::experiment::{Cell, MAPD_CONFIGS, MAPD_PAPER};
use plotters::prelude::*;
use std::path::Path;

/// Drawing failed.
#[derive(Debug, thiserror::Error)]
#[error("plot {path}: {msg}")]
pub struct PlotError {
    /// File being drawn.
    pub path: String,
    /// What went wrong.
    pub msg: String,
}

fn err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// The pickup figure: two panels (attempts, successes) against balloons, a line per blimp
/// count with ±1 sd bars. Written as SVG to `path`.
pub fn pickup_figure(cells: &[Cell], path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (1000, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let panels = root.split_evenly((1, 2));
    let mut blimps: Vec<usize> = cells.iter().map(|c| c.blimps).collect();
    blimps.sort_unstable();
    blimps.dedup();
    let xmax = cells.iter().map(|c| c.balloons).max().unwrap_or(1) as f64;
    let ymax = cells
        .iter()
        .map(|c| c.attempts.mean + c.attempts.sd)
        .fold(1.0, f64::max)
        * 1.1;
    for (p, (title, pick)) in panels.iter().zip([
        (
            "attempted pickups",
            (|c: &Cell| c.attempts) as fn(&Cell) -> _,
        ),
        ("successful pickups", |c: &Cell| c.captures),
    ]) {
        let mut chart = ChartBuilder::on(p)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(0.5..xmax + 0.5, 0.0..ymax)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_desc("balloons")
            .y_desc("count per run")
            .draw()
            .map_err(&e)?;
        for (k, &b) in blimps.iter().enumerate() {
            let col = COLOURS[k % COLOURS.len()];
            let mut pts: Vec<(f64, f64, f64)> = cells
                .iter()
                .filter(|c| c.blimps == b)
                .map(|c| {
                    let s = pick(c);
                    (c.balloons as f64, s.mean, s.sd)
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            // Offset the lines a little so the error bars do not sit on each other.
            let dx = (k as f64 - (blimps.len() as f64 - 1.0) / 2.0) * 0.08;
            let line: Vec<(f64, f64)> = pts.iter().map(|&(x, m, _)| (x + dx, m)).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    line.clone(),
                    col.stroke_width(2),
                )))
                .map_err(&e)?
                .label(format!("{b} blimp{}", if b == 1 { "" } else { "s" }))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
            chart
                .draw_series(line.iter().map(|&pt| Circle::new(pt, 3, col.filled())))
                .map_err(&e)?;
            chart
                .draw_series(pts.iter().map(|&(x, m, sd)| {
                    PathElement::new(vec![(x + dx, (m - sd).max(0.0)), (x + dx, m + sd)], col)
                }))
                .map_err(&e)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

/// The MAPD figure: mean deliveries ± sd per configuration (bars) and the paper's one test
/// per configuration (black diamonds). Written as SVG to `path`.
pub fn mapd_figure(cells: &[Cell], path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (640, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let n = cells.len().max(1);
    let ymax = cells
        .iter()
        .map(|c| c.deliveries.max.max(c.deliveries.mean + c.deliveries.sd))
        .chain(MAPD_PAPER.iter().map(|&p| f64::from(p)))
        .fold(1.0, f64::max)
        * 1.2;
    let mut chart = ChartBuilder::on(&root)
        .caption("deliveries in five minutes", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..ymax)
        .map_err(&e)?;
    let labels: Vec<String> = cells
        .iter()
        .map(|c| format!("{} blimps / {} balloons", c.blimps, c.balloons))
        .collect();
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc("deliveries")
        .disable_x_mesh()
        .draw()
        .map_err(&e)?;
    let col = COLOURS[0];
    chart
        .draw_series(cells.iter().enumerate().map(|(i, c)| {
            let x = i as f64;
            Rectangle::new([(x - 0.3, 0.0), (x + 0.3, c.deliveries.mean)], col.filled())
        }))
        .map_err(&e)?
        .label("twin, mean ± sd over seeds")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], col.filled()));
    chart
        .draw_series(cells.iter().enumerate().map(|(i, c)| {
            let x = i as f64;
            let d = c.deliveries;
            PathElement::new(
                vec![(x, (d.mean - d.sd).max(0.0)), (x, d.mean + d.sd)],
                BLACK.stroke_width(2),
            )
        }))
        .map_err(&e)?;
    let paper: Vec<(f64, f64)> = cells
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            MAPD_CONFIGS
                .iter()
                .position(|&k| k == (c.blimps, c.balloons))
                .map(|j| (i as f64 + 0.15, f64::from(MAPD_PAPER[j])))
        })
        .collect();
    chart
        .draw_series(
            paper
                .iter()
                .map(|&pt| Cross::new(pt, 7, RGBColor(0, 0, 0).stroke_width(3))),
        )
        .map_err(&e)?
        .label("paper (one test)")
        .legend(|(x, y)| Cross::new((x + 7, y), 5, BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Spread;

    fn cell(b: usize, n: usize, a: f64, c: f64) -> Cell {
        Cell {
            blimps: b,
            balloons: n,
            attempts: Spread::of(&[a, a + 2.0]),
            captures: Spread::of(&[c, c + 1.0]),
            deliveries: Spread::of(&[c]),
        }
    }

    #[test]
    fn figures_are_svg_with_their_titles_and_series() {
        let dir = tempfile::tempdir().unwrap();
        let cells: Vec<Cell> = (1..=2)
            .flat_map(|b| (1..=3).map(move |n| cell(b, n, (b * n) as f64, b as f64)))
            .collect();
        let p = dir.path().join("pickup.svg");
        pickup_figure(&cells, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.starts_with("<svg"), "{}", &s[..40.min(s.len())]);
        assert!(s.contains("attempted pickups") && s.contains("2 blimps"));
        let cells = vec![cell(4, 8, 1.0, 2.0), cell(4, 12, 1.0, 3.0)];
        let p = dir.path().join("mapd.svg");
        mapd_figure(&cells, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.contains("4 blimps / 12 balloons") && s.contains("paper"));
    }
}
