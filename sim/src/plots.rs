//! SVG plots of simulation campaigns: a sample run's voltages, `V_m`, distances to the station
//! and least `h_c` over time (as the thesis's Figures 5.6 and 5.8), and the box plot of
//! consecutive-arrival errors per scenario (Figure 5.9); for FW2 the area covered and the
//! energy on arrival per method (Figure 6.12).

use std::path::Path;

use crate::campaign::ScenarioSummary;
use crate::fleet::Series;
use crate::maze_campaign::{MazeCampaignSummary, MethodSummary};
use plotters::coord::ranged1d::SegmentedCoord;
use plotters::coord::types::{RangedCoordf32, RangedSlice};
use plotters::prelude::*;

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw `{path}`: {message}")]
    Draw { path: String, message: String },
    #[error("nothing to plot: {0}")]
    Empty(&'static str),
}

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    Some((lo - pad, hi + pad))
}

/// One panel: a line per robot (or a single line), with an optional horizontal reference.
fn panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    path: &Path,
    title: &str,
    y_label: &str,
    time: &[f64],
    lines: &[&[f64]],
    reference: Option<f64>,
) -> Result<(), PlotError> {
    let t_max = time.last().copied().unwrap_or(1.0).max(1.0);
    let (lo, hi) = range(
        lines
            .iter()
            .flat_map(|l| l.iter().copied())
            .chain(reference),
    )
    .unwrap_or((0.0, 1.0));
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(draw_err(path))?;
    // Enough decimals for the span (h_c hovers within millis of 0 once V_m sits at V_lb).
    let decimals = (2.0 - (hi - lo).max(1e-12).log10().floor()).clamp(1.0, 8.0) as usize;
    let y_fmt = |v: &f64| format!("{v:.decimals$}");
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_label)
        .y_label_formatter(&y_fmt)
        .draw()
        .map_err(draw_err(path))?;
    for (k, line) in lines.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                time.iter()
                    .zip(line.iter())
                    .filter(|(_, v)| v.is_finite())
                    .map(|(t, v)| (*t, *v)),
                color.stroke_width(1),
            ))
            .map_err(draw_err(path))?;
    }
    if let Some(r) = reference {
        chart
            .draw_series(LineSeries::new(
                [(0.0, r), (t_max, r)],
                BLACK.stroke_width(2),
            ))
            .map_err(draw_err(path))?;
    }
    Ok(())
}

/// A chart with categories on x and an `f32` range on y.
type CategoryChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<SegmentedCoord<RangedSlice<'a, String>>, RangedCoordf32>,
>;

/// A chart with one category per label on x and `lo..hi` on y, its mesh drawn.
fn category_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    path: &Path,
    caption: &str,
    labels: &'a [String],
    (lo, hi): (f64, f64),
    y_desc: &str,
) -> Result<CategoryChart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(labels.into_segmented(), lo as f32..hi as f32)
        .map_err(draw_err(path))?;
    chart
        .configure_mesh()
        .y_desc(y_desc)
        .x_label_formatter(&segment_label)
        .light_line_style(WHITE)
        .draw()
        .map_err(draw_err(path))?;
    Ok(chart)
}

/// A category axis label without the quotes of `Debug`.
fn segment_label(v: &SegmentValue<&String>) -> String {
    match v {
        SegmentValue::Exact(l) | SegmentValue::CenterOf(l) => (*l).clone(),
        SegmentValue::Last => String::new(),
    }
}

fn lines(v: &[Vec<f64>]) -> Vec<&[f64]> {
    v.iter().map(Vec::as_slice).collect()
}

/// Panel (c) of the run figures: every robot's distance to the station centre.
fn distance_panel(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    path: &Path,
    series: &Series,
) -> Result<(), PlotError> {
    panel(
        area,
        path,
        "(c) distance to the station centre",
        "D (m)",
        &series.time,
        &lines(&series.distance),
        None,
    )
}

/// The four panels of Figures 5.6 / 5.8 for one run, in one SVG at `path`.
pub fn sample_run(series: &Series, title: &str, path: &Path) -> Result<(), PlotError> {
    if series.time.is_empty() {
        return Err(PlotError::Empty("the sample run recorded no samples"));
    }
    let root = SVGBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(draw_err(path))?;
    let areas = root.split_evenly((2, 2));
    panel(
        &areas[0],
        path,
        "(a) voltage V (black: V_lb)",
        "V (V)",
        &series.time,
        &lines(&series.voltage),
        Some(series.v_lb),
    )?;
    panel(
        &areas[1],
        path,
        "(b) V_m",
        "V_m (V)",
        &series.time,
        &lines(&series.v_m),
        Some(series.v_lb),
    )?;
    distance_panel(&areas[2], path, series)?;
    panel(
        &areas[3],
        path,
        "(d) min h_c over the robots outside the station",
        "min h_c",
        &series.time,
        &[series.min_h_c.as_slice()],
        Some(0.0),
    )?;
    root.present().map_err(draw_err(path))
}

/// Figure 4.2a/b for one chapter-4 run: `E` of every robot (black: `E_lb`, grey: `E_max`),
/// `E_min` of every robot, and the distances to the station, in one SVG at `path`. The
/// series reuses [`Series`]: `voltage` holds `E`, `v_m` holds `E_min`.
pub fn linear_run(series: &Series, e_max: f64, title: &str, path: &Path) -> Result<(), PlotError> {
    if series.time.is_empty() {
        return Err(PlotError::Empty("the run recorded no samples"));
    }
    let root = SVGBackend::new(path, (1400, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(draw_err(path))?;
    let areas = root.split_evenly((3, 1));
    let ceiling = vec![e_max; series.time.len()];
    let mut e_lines = lines(&series.voltage);
    e_lines.push(&ceiling);
    panel(
        &areas[0],
        path,
        "(a) E (black: E_lb; last line: E_max)",
        "E (V)",
        &series.time,
        &e_lines,
        Some(series.v_lb),
    )?;
    panel(
        &areas[1],
        path,
        "(b) E_min (black: E_lb)",
        "E_min (V)",
        &series.time,
        &lines(&series.v_m),
        Some(series.v_lb),
    )?;
    distance_panel(&areas[2], path, series)?;
    root.present().map_err(draw_err(path))
}

/// Box plot of the consecutive-arrival errors `ΔT − δ_t` (s) after the first cycle, one box
/// per scenario (Figure 5.9), with the `−1 % δ_t` tolerance of each scenario marked.
pub fn separation_boxplot(summaries: &[ScenarioSummary], path: &Path) -> Result<(), PlotError> {
    let with_data: Vec<&ScenarioSummary> = summaries
        .iter()
        .filter(|s| !s.separation_errors.is_empty())
        .collect();
    if with_data.is_empty() {
        return Err(PlotError::Empty("no separations after the first cycle"));
    }
    let labels: Vec<String> = with_data.iter().map(|s| s.scenario.clone()).collect();
    let quartiles: Vec<Quartiles> = with_data
        .iter()
        .map(|s| Quartiles::new(&s.separation_errors))
        .collect();
    let (lo, hi) = range(
        with_data
            .iter()
            .flat_map(|s| s.separation_errors.iter().copied())
            .chain(with_data.iter().map(|s| -0.01 * s.delta_t))
            .chain([0.0]),
    )
    .unwrap_or((-1.0, 1.0));
    let root = SVGBackend::new(path, ((300 + 250 * labels.len() as u32).max(900), 700))
        .into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let mut chart = category_chart(
        &root,
        path,
        "Consecutive-arrival error ΔT − δ_t after the first cycle (o: beyond 1.5 IQR; red dot: −1 % δ_t)",
        &labels,
        (lo, hi),
        "error (s)",
    )?;
    chart
        .draw_series(
            labels
                .iter()
                .zip(&quartiles)
                .map(|(l, q)| Boxplot::new_vertical(SegmentValue::CenterOf(l), q).width(40)),
        )
        .map_err(draw_err(path))?;
    // The whiskers stop at 1.5 IQR; every error beyond them is drawn, so the minimum shows.
    for ((l, s), q) in labels.iter().zip(&with_data).zip(&quartiles) {
        let [low, _, _, _, high] = q.values();
        chart
            .draw_series(
                s.separation_errors
                    .iter()
                    .map(|e| *e as f32)
                    .filter(|e| *e < low || *e > high)
                    .map(|e| Circle::new((SegmentValue::CenterOf(l), e), 3, BLACK)),
            )
            .map_err(draw_err(path))?;
    }
    for (l, s) in labels.iter().zip(&with_data) {
        let tol = (-0.01 * s.delta_t) as f32;
        chart
            .draw_series(std::iter::once(Circle::new(
                (SegmentValue::CenterOf(l), tol),
                4,
                RED.filled(),
            )))
            .map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}

/// Figure 6.12a: box plots of the area covered per method and return speed, every run drawn
/// as a dot, red when it broke the energy budget, green otherwise.
pub fn area_boxplot(summary: &MazeCampaignSummary, path: &Path) -> Result<(), PlotError> {
    let groups: Vec<&MethodSummary> = summary
        .groups
        .iter()
        .filter(|g| !g.area.is_empty())
        .collect();
    if groups.is_empty() {
        return Err(PlotError::Empty("no runs"));
    }
    let labels: Vec<String> = groups
        .iter()
        .map(|g| format!("{} v_r={}", g.method, g.v_r))
        .collect();
    let (lo, hi) = range(groups.iter().flat_map(|g| g.area.iter().copied())).unwrap_or((0.0, 1.0));
    let root = SVGBackend::new(path, ((200 + 170 * labels.len() as u32).max(900), 650))
        .into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let mut chart = category_chart(
        &root,
        path,
        "Area covered per run (red: energy budget broken at some return; green: kept)",
        &labels,
        (lo, hi),
        "area covered (m²)",
    )?;
    chart
        .draw_series(labels.iter().zip(&groups).map(|(l, g)| {
            Boxplot::new_vertical(SegmentValue::CenterOf(l), &Quartiles::new(&g.area)).width(50)
        }))
        .map_err(draw_err(path))?;
    for (l, g) in labels.iter().zip(&groups) {
        chart
            .draw_series(g.area.iter().zip(&g.area_violated).map(|(a, bad)| {
                let color = if *bad { RED } else { RGBColor(44, 160, 44) };
                Circle::new((SegmentValue::CenterOf(l), *a as f32), 3, color.filled())
            }))
            .map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}

/// Figures 6.12b/c: histograms of the energy on arrival, one panel per return speed, one
/// outline per method, with `EOA = 0` marked.
pub fn eoa_histograms(summary: &MazeCampaignSummary, path: &Path) -> Result<(), PlotError> {
    let mut speeds: Vec<f64> = summary.groups.iter().map(|g| g.v_r).collect();
    speeds.dedup();
    if speeds.is_empty() || summary.groups.iter().all(|g| g.eoa.is_empty()) {
        return Err(PlotError::Empty("no arrivals"));
    }
    let root = SVGBackend::new(path, (900, 420 * speeds.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let panels = root.split_evenly((speeds.len(), 1));
    for (panel, v_r) in panels.iter().zip(&speeds) {
        let groups: Vec<&MethodSummary> = summary.groups.iter().filter(|g| g.v_r == *v_r).collect();
        let (lo, hi) = range(
            groups
                .iter()
                .flat_map(|g| g.eoa.iter().copied())
                .chain([0.0]),
        )
        .unwrap_or((-1.0, 1.0));
        let bins = 40;
        let width = (hi - lo) / bins as f64;
        let counts: Vec<Vec<usize>> = groups
            .iter()
            .map(|g| {
                let mut c = vec![0usize; bins];
                for e in &g.eoa {
                    let k = (((e - lo) / width) as usize).min(bins - 1);
                    c[k] += 1;
                }
                c
            })
            .collect();
        let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "Energy on arrival, v_r = {v_r} m/s (E_nom = {:.0} J)",
                    summary.e_nom
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(draw_err(path))?;
        chart
            .configure_mesh()
            .x_desc("EOA = E_nom − E at arrival (J)")
            .y_desc("returns")
            .draw()
            .map_err(draw_err(path))?;
        for (k, (g, c)) in groups.iter().zip(&counts).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let outline = c.iter().enumerate().flat_map(|(i, n)| {
                let x0 = lo + i as f64 * width;
                [(x0, *n as f64), (x0 + width, *n as f64)]
            });
            chart
                .draw_series(LineSeries::new(outline, color.stroke_width(2)))
                .map_err(draw_err(path))?
                .label(g.method.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (0.0, top)],
                BLACK.stroke_width(1),
            ))
            .map_err(draw_err(path))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}
