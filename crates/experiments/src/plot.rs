//! Figures of the experiments, drawn with plotters' SVG backend (no font files, no system
//! libraries): the pickup figure of the paper (attempted and successful pickups against the
//! number of balloons, one line per swarm size, mean ± standard deviation over seeds), a
//! MAPD bar chart (deliveries per configuration, the paper's single test as a marker), the
//! capture funnel (approaches → charges → captures → deliveries and the time shares per
//! configuration) and the sweep's figure (deliveries and captures per assumption cell).

use crate::funnel::AutonomyState;
use crate::run::{Kind, mapd_paper};
use crate::stats::Cell;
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
        .chain(
            cells
                .iter()
                .filter_map(|c| mapd_paper(c.blimps, c.balloons).map(f64::from)),
        )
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
            mapd_paper(c.blimps, c.balloons).map(|p| (i as f64 + 0.15, f64::from(p)))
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

/// A funnel stage: its name and its mean per run.
type Stage = (&'static str, fn(&Cell) -> f64);

fn config_label(c: &Cell) -> String {
    format!("{} {}/{}", c.kind.name(), c.blimps, c.balloons)
}

/// The capture funnel of `cells`: left, the mean approaches, charges, captures and deliveries
/// per run of each configuration (grouped bars); right, the share of the blimps' task time in
/// each autonomy state (one stacked bar per configuration). Written as SVG to `path`.
pub fn funnel_figure(title: &str, cells: &[Cell], path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let root = SVGBackend::new(path, (1200, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(&e)?;
    let (left, right) = root.split_horizontally(640);
    let n = cells.len().max(1);
    let labels: Vec<String> = cells.iter().map(config_label).collect();
    let stages: [Stage; 4] = [
        ("approaches", |c| c.approaches.mean),
        ("charges", |c| c.charges.mean),
        ("captures", |c| c.captures.mean),
        ("deliveries", |c| c.deliveries.mean),
    ];
    let ymax = cells
        .iter()
        .flat_map(|c| stages.iter().map(move |(_, f)| f(c)))
        .fold(1.0, f64::max)
        * 1.15;
    let formatter = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 {
            labels.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let mut chart = ChartBuilder::on(&left)
        .caption("funnel, mean per run", ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..ymax)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&formatter)
        .y_desc("count per run")
        .disable_x_mesh()
        .draw()
        .map_err(&e)?;
    let w = 0.8 / stages.len() as f64;
    for (k, (name, f)) in stages.iter().enumerate() {
        let col = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(cells.iter().enumerate().map(|(i, c)| {
                let x0 = i as f64 - 0.4 + k as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w * 0.9, f(c))], col.filled())
            }))
            .map_err(&e)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], col.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(&e)?;
    let mut chart = ChartBuilder::on(&right)
        .caption("share of task time", ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..1.0)
        .map_err(&e)?;
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&formatter)
        .y_desc("share")
        .disable_x_mesh()
        .draw()
        .map_err(&e)?;
    for (k, state) in AutonomyState::ALL.iter().enumerate() {
        let col = COLOURS[k % COLOURS.len()];
        chart
            .draw_series(cells.iter().enumerate().map(|(i, c)| {
                let sh = c.shares();
                let below: f64 = sh[..k].iter().sum();
                Rectangle::new(
                    [(i as f64 - 0.3, below), (i as f64 + 0.3, below + sh[k])],
                    col.filled(),
                )
            }))
            .map_err(&e)?
            .label(state.name())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], col.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(&e)?;
    root.present().map_err(&e)?;
    Ok(())
}

/// The sweep's figure: left, mean deliveries ± standard error of each MAPD configuration
/// against the assumption cell (one line per configuration, the paper's counts as thin
/// level lines); right, mean captures of each pickup configuration. Cells are numbered in the
/// order of `cells` (the legend below names them). Written as SVG to `path`.
pub fn sweep_figure(cells: &[Cell], path: &Path) -> Result<(), PlotError> {
    let e = err(path);
    let grid = crate::sweep::assumption_cells(cells);
    let nc = grid.len().max(1);
    let legend_h = 20 * nc.div_ceil(3) as u32 + 20;
    let root = SVGBackend::new(path, (1200, 440 + legend_h)).into_drawing_area();
    root.fill(&WHITE).map_err(&e)?;
    let (top, bottom) = root.split_vertically(440);
    let panels = top.split_evenly((1, 2));
    for (p, kind) in panels.iter().zip([Kind::Mapd, Kind::Pickup]) {
        let mine: Vec<&Cell> = cells.iter().filter(|c| c.kind == kind).collect();
        let mut configs: Vec<(usize, usize)> = Vec::new();
        for c in &mine {
            if !configs.contains(&(c.blimps, c.balloons)) {
                configs.push((c.blimps, c.balloons));
            }
        }
        let value = |c: &Cell| match kind {
            Kind::Mapd => c.deliveries,
            Kind::Pickup => c.captures,
        };
        let ymax = mine
            .iter()
            .map(|c| value(c).mean + value(c).sem())
            .chain(
                configs
                    .iter()
                    .filter_map(|&(b, n)| mapd_paper(b, n).filter(|_| kind == Kind::Mapd))
                    .map(f64::from),
            )
            .fold(1.0, f64::max)
            * 1.15;
        let (title, ydesc) = match kind {
            Kind::Mapd => ("MAPD deliveries per run", "deliveries"),
            Kind::Pickup => ("pickup captures per run", "captures"),
        };
        let mut chart = ChartBuilder::on(p)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(0.5..nc as f64 + 0.5, 0.0..ymax)
            .map_err(&e)?;
        chart
            .configure_mesh()
            .x_labels(nc.min(20))
            .x_desc("assumption cell")
            .y_desc(ydesc)
            .draw()
            .map_err(&e)?;
        for (k, &(b, n)) in configs.iter().enumerate() {
            let col = COLOURS[k % COLOURS.len()];
            let pts: Vec<(f64, f64, f64)> = grid
                .iter()
                .enumerate()
                .filter_map(|(j, a)| {
                    mine.iter()
                        .find(|c| c.assumptions == *a && (c.blimps, c.balloons) == (b, n))
                        .map(|c| (j as f64 + 1.0, value(c).mean, value(c).sem()))
                })
                .collect();
            let line: Vec<(f64, f64)> = pts.iter().map(|&(x, m, _)| (x, m)).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    line.clone(),
                    col.stroke_width(2),
                )))
                .map_err(&e)?
                .label(format!("{b} blimps / {n} balloons"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
            chart
                .draw_series(line.iter().map(|&pt| Circle::new(pt, 3, col.filled())))
                .map_err(&e)?;
            chart
                .draw_series(pts.iter().map(|&(x, m, se)| {
                    PathElement::new(vec![(x, (m - se).max(0.0)), (x, m + se)], col)
                }))
                .map_err(&e)?;
            if let Some(paper) = mapd_paper(b, n).filter(|_| kind == Kind::Mapd) {
                let y = f64::from(paper);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(0.5, y), (nc as f64 + 0.5, y)],
                        col.mix(0.6).stroke_width(1),
                    )))
                    .map_err(&e)?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&e)?;
    }
    let style = ("sans-serif", 14).into_font().color(&BLACK);
    for (j, a) in grid.iter().enumerate() {
        let (col, row) = (j % 3, j / 3);
        bottom
            .draw_text(
                &format!("cell {}: {a}", j + 1),
                &style,
                (20 + 390 * col as i32, 5 + 20 * row as i32),
            )
            .map_err(&e)?;
    }
    if cells.iter().any(|c| c.kind == Kind::Mapd) {
        bottom
            .draw_text(
                "thin level lines: the paper's one test per MAPD configuration (2, 3, 5)",
                &style,
                (20, 5 + 20 * nc.div_ceil(3) as i32),
            )
            .map_err(&e)?;
    }
    root.present().map_err(&e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::funnel::Funnel;
    use crate::stats::Spread;
    use mochi_sim::scenario::Assumptions;
    use mochi_sim::wind::WindModel;

    fn cell(kind: Kind, b: usize, n: usize, a: f64, c: f64) -> Cell {
        let funnel = Funnel {
            time_s: [3.0, 1.0, 0.5, 0.0, 0.0, 0.0, 0.5],
            ..Funnel::default()
        };
        Cell {
            kind,
            assumptions: Assumptions::default(),
            blimps: b,
            balloons: n,
            attempts: Spread::of(&[a, a + 2.0]),
            approaches: Spread::of(&[3.0 * a]),
            charges: Spread::of(&[a]),
            captures: Spread::of(&[c, c + 1.0]),
            deliveries: Spread::of(&[c]),
            funnel,
        }
    }

    #[test]
    fn figures_are_svg_with_their_titles_and_series() {
        let dir = tempfile::tempdir().unwrap();
        let cells: Vec<Cell> = (1..=2)
            .flat_map(|b| (1..=3).map(move |n| cell(Kind::Pickup, b, n, (b * n) as f64, b as f64)))
            .collect();
        let p = dir.path().join("pickup.svg");
        pickup_figure(&cells, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.starts_with("<svg"), "{}", &s[..40.min(s.len())]);
        assert!(s.contains("attempted pickups") && s.contains("2 blimps"));
        let mapd = vec![
            cell(Kind::Mapd, 4, 8, 1.0, 2.0),
            cell(Kind::Mapd, 4, 12, 1.0, 3.0),
        ];
        let p = dir.path().join("mapd.svg");
        mapd_figure(&mapd, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        assert!(s.contains("4 blimps / 12 balloons") && s.contains("paper"));
        let p = dir.path().join("funnel.svg");
        funnel_figure("mapd: capture funnel", &mapd, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        for text in [
            "capture funnel",
            "approaches",
            "deliveries",
            "search_balloon",
            "mapd 4/12",
        ] {
            assert!(s.contains(text), "{text} missing");
        }
        let mut sweep = mapd.clone();
        let mut calm = cell(Kind::Mapd, 4, 8, 1.0, 1.0);
        calm.assumptions.wind = WindModel::Calm;
        sweep.push(calm);
        sweep.push(cell(Kind::Pickup, 4, 1, 1.0, 1.0));
        let p = dir.path().join("sweep.svg");
        sweep_figure(&sweep, &p).unwrap();
        let s = std::fs::read_to_string(&p).unwrap();
        for text in [
            "MAPD deliveries",
            "pickup captures",
            "cell 2: wind calm",
            "4 blimps / 8 balloons",
        ] {
            assert!(s.contains(text), "{text} missing");
        }
    }
}
