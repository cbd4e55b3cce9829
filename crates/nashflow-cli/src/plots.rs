//! Figures of a run, as PNG and SVG, with plotters and an embedded DejaVu Sans font (no system
//! fonts needed; identical output on every machine):
//! - `decisions`: each decision component against time, one colour per player, the Nash
//!   equilibrium as dashed lines (the paper's Figs. `fig.generator_state_s`/`_output_s`);
//! - `paths` (m = 2 only): the x–y paths with start triangles and end dots (Figs.
//!   `fig.form_state_s`/`_output_s`);
//! - `convergence`: distance to the NE and estimate error on a log scale.
//!
//! `compare` overlays the relative distance of several runs.

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Registers the embedded font under plotters' generic family names, once.
fn register_font() {
    REGISTER.call_once(|| {
        for family in ["sans-serif", "serif", "monospace"] {
            for style in [
                FontStyle::Normal,
                FontStyle::Bold,
                FontStyle::Italic,
                FontStyle::Oblique,
            ] {
                // the font is embedded and known valid: failure would be a build defect
                plotters::style::register_font(family, style, FONT)
                    .unwrap_or_else(|_| panic!("embedded DejaVu Sans is a valid font"));
            }
        }
    });
}

/// What one figure needs to know about a run.
pub struct RunSeries<'a> {
    /// Title: scenario and algorithm.
    pub title: String,
    /// What a decision is, e.g. "output power P_i".
    pub decision_label: String,
    /// The unit of the decisions, if the scenario gives one.
    pub decision_unit: Option<String>,
    /// Connect the final decisions in player order (the formation's outline, m = 2).
    pub outline: bool,
    /// Label of the time axis.
    pub time_label: String,
    /// N, m.
    pub players: usize,
    /// m.
    pub dim: usize,
    /// Sample times.
    pub times: &'a [f64],
    /// Decisions, samples × N·m.
    pub decisions: &'a [f64],
    /// The reference NE (N·m).
    pub equilibrium: &'a [f64],
    /// ‖x − x*‖.
    pub distance: &'a [f64],
    /// ‖x̂ − 1 ⊗ x‖.
    pub estimate_error: &'a [f64],
    /// The first [`MAX_MARKS`] instants the topology switches (`network.schedule`), marked
    /// on the time axis, and how many switches there were in all.
    pub switches: (Vec<f64>, u64),
}

/// The most switching instants a figure marks; more would hide the curves (the legend then
/// says how many there were).
pub const MAX_MARKS: usize = 200;

/// Marks `switches` as thin grey vertical lines over `lo..hi` on a time axis, with a legend
/// entry (only the count when there are more than [`MAX_MARKS`]).
fn mark_switches<'a, DB: DrawingBackend + 'a, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
    (switches, count): (&[f64], u64),
    (lo, hi): (Y::ValueType, Y::ValueType),
) -> anyhow::Result<()>
where
    Y: Ranged,
    Y::ValueType: Clone + 'static,
{
    if count == 0 {
        return Ok(());
    }
    let grey = RGBColor(214, 120, 120);
    let drawn: &[f64] = if count <= MAX_MARKS as u64 {
        switches
    } else {
        &[]
    };
    let label = if drawn.is_empty() {
        format!("topology switches {count} times (too many to mark)")
    } else {
        "topology switch".to_string()
    };
    chart
        .draw_series(drawn.iter().map(|&t| {
            PathElement::new(vec![(t, lo.clone()), (t, hi.clone())], grey.stroke_width(1))
        }))
        .map_err(err)?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1)));
    Ok(())
}

/// The colour of player i (a qualitative palette that stays readable for 10+ players).
/// `label (unit)`, or `label` without a unit.
fn with_unit(label: &str, unit: Option<&str>) -> String {
    match unit {
        Some(u) => format!("{label} ({u})"),
        None => label.to_owned(),
    }
}

fn colour(i: usize) -> RGBColor {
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
    PALETTE[i % PALETTE.len()]
}

const SIZE: (u32, u32) = (1000, 700);

/// One figure, drawable on any plotters backend.
enum Figure<'r, 'a> {
    Decisions(&'r RunSeries<'a>),
    Paths(&'r RunSeries<'a>),
    Log {
        title: &'r str,
        time_label: &'r str,
        y_label: &'r str,
        curves: &'r [Curve<'a>],
        /// Instants marked on the time axis (topology switches) and their count.
        marks: (&'r [f64], u64),
    },
    /// A sweep's heat map.
    Heatmap(&'r Heatmap<'a>),
}

/// A two-axis sweep: one cell per grid point, coloured by the settling time (dark: faster)
/// and labelled with it; points that never settled are grey, labelled with their final
/// relative distance to the NE.
pub struct Heatmap<'a> {
    /// Title.
    pub title: String,
    /// The columns' axis (the sweep's second `--grid`).
    pub x: HeatAxis<'a>,
    /// The rows' axis (the first `--grid`).
    pub y: HeatAxis<'a>,
    /// (final relative distance, settling time) per point, row-major (y outer).
    pub cells: Vec<(Option<f64>, Option<f64>)>,
}

/// One axis of a heat map: its name and the labels of its cells.
pub struct HeatAxis<'a> {
    /// The axis name, e.g. `algorithm.eps`.
    pub key: &'a str,
    /// One label per cell.
    pub values: &'a [String],
}

/// Colour of t ∈ [0, 1] on a dark-blue → teal → yellow ramp (perceptually ordered).
fn ramp(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 4] = [
        (68.0, 1.0, 84.0),
        (49.0, 104.0, 142.0),
        (53.0, 183.0, 121.0),
        (253.0, 231.0, 37.0),
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    map: &Heatmap<'_>,
) -> anyhow::Result<()> {
    use plotters::coord::ranged1d::SegmentValue;
    root.fill(&WHITE).map_err(err)?;
    let (nx, ny) = (map.x.values.len(), map.y.values.len());
    let (lo, hi) = bounds(map.cells.iter().filter_map(|c| c.1));
    let mut chart = ChartBuilder::on(&root)
        .caption(&map.title, ("sans-serif", 20))
        .margin(16)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (0..nx.saturating_sub(1)).into_segmented(),
            (0..ny.saturating_sub(1)).into_segmented(),
        )
        .map_err(err)?;
    let label = |values: &[String], v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
            values.get(*i).cloned().unwrap_or_default()
        }
        SegmentValue::Last => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(map.x.key)
        .y_desc(map.y.key)
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&|v| label(map.x.values, v))
        .y_label_formatter(&|v| label(map.y.values, v))
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    for (k, (dist, settling)) in map.cells.iter().enumerate() {
        let (row, col) = (k / nx, k % nx);
        let fill = match settling {
            Some(t) => ramp(if hi > lo { (t - lo) / (hi - lo) } else { 0.5 }),
            None => RGBColor(190, 190, 190),
        };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (SegmentValue::Exact(col), SegmentValue::Exact(row)),
                    (SegmentValue::Exact(col + 1), SegmentValue::Exact(row + 1)),
                ],
                fill.filled(),
            )))
            .map_err(err)?;
        let text = match (dist, settling) {
            (_, Some(t)) => format!("{t:.3}"),
            (Some(d), None) => format!("d={d:.1e}"),
            (None, None) => "failed".into(),
        };
        let ink = if fill.1 > 150 { BLACK } else { WHITE };
        chart
            .draw_series(std::iter::once(Text::new(
                text,
                (SegmentValue::CenterOf(col), SegmentValue::CenterOf(row)),
                ("sans-serif", 16).into_font().color(&ink),
            )))
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Renders a sweep's heat map to `heatmap.png` and `heatmap.svg` in `dir`.
pub fn render_heatmap(dir: &Path, map: &Heatmap<'_>) -> anyhow::Result<Vec<PathBuf>> {
    render(dir, "heatmap", &Figure::Heatmap(map))
}

impl Figure<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> anyhow::Result<()> {
        match self {
            Figure::Heatmap(map) => heatmap(root, map),
            Figure::Decisions(run) => decisions(root, run),
            Figure::Paths(run) => paths(root, run),
            Figure::Log {
                title,
                time_label,
                y_label,
                curves,
                marks,
            } => log_curves(root, title, time_label, y_label, curves, *marks),
        }
    }
}

/// Renders `figure` to `<stem>.png` and `<stem>.svg` in `dir`, each written atomically.
fn render(dir: &Path, stem: &str, figure: &Figure<'_, '_>) -> anyhow::Result<Vec<PathBuf>> {
    register_font();
    let mut svg = String::new();
    figure.draw(SVGBackend::with_string(&mut svg, SIZE).into_drawing_area())?;
    let svg_path = dir.join(format!("{stem}.svg"));
    crate::output::write_atomic(&svg_path, svg.as_bytes())?;
    let mut pixels = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    figure.draw(BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area())?;
    let png_path = dir.join(format!("{stem}.png"));
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, SIZE.0, SIZE.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // line art on a flat background: a filter chosen per row shrinks a figure about
        // twelve-fold for a few milliseconds more (the strongest deflate gains 1 % more, at
        // four times that cost)
        enc.set_compression(png::Compression::Default);
        enc.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
        let mut w = enc.write_header().context("encoding PNG")?;
        w.write_image_data(&pixels).context("encoding PNG")?;
    }
    crate::output::write_atomic(&png_path, &bytes)?;
    Ok(vec![png_path, svg_path])
}

fn err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e:?}")
}

/// The legend box, the same on every figure.
fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

fn decisions<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    run: &RunSeries<'_>,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let nm = run.players * run.dim;
    let samples = run.times.len();
    let (lo, hi) = bounds(
        run.decisions
            .iter()
            .copied()
            .chain(run.equilibrium.iter().copied()),
    );
    let t_end = *run.times.last().unwrap_or(&1.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{} — decisions", run.title), ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t_end.max(f64::MIN_POSITIVE), lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(&run.time_label)
        .y_desc(with_unit(&run.decision_label, run.decision_unit.as_deref()))
        .label_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for i in 0..run.players {
        for k in 0..run.dim {
            let idx = i * run.dim + k;
            let style = ShapeStyle::from(colour(i)).stroke_width(2);
            let label = if run.dim == 1 {
                format!("player {}", i + 1)
            } else {
                format!("x_{},{}", i + 1, k + 1)
            };
            chart
                .draw_series(LineSeries::new(
                    (0..samples).map(|s| (run.times[s], run.decisions[s * nm + idx])),
                    style,
                ))
                .map_err(err)?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
            let ne = run.equilibrium[idx];
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, ne), (t_end, ne)],
                    8,
                    6,
                    ShapeStyle::from(colour(i)).stroke_width(1),
                ))
                .map_err(err)?;
        }
    }
    // legend entry for the dashed equilibrium lines
    chart
        .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
        .map_err(err)?
        .label("Nash equilibrium (dashed)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    mark_switches(&mut chart, (&run.switches.0, run.switches.1), (lo, hi))?;
    legend(&mut chart)?;
    root.present().map_err(err)?;
    Ok(())
}

fn paths<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    run: &RunSeries<'_>,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let nm = run.players * run.dim;
    let samples = run.times.len();
    let xs = (0..samples * run.players)
        .map(|q| run.decisions[(q / run.players) * nm + (q % run.players) * 2]);
    let ys = (0..samples * run.players)
        .map(|q| run.decisions[(q / run.players) * nm + (q % run.players) * 2 + 1]);
    let (xlo, xhi) = bounds(xs);
    let (ylo, yhi) = bounds(ys);
    // equal scales on both axes, so the formation keeps its shape
    let span = (xhi - xlo).max(yhi - ylo);
    let (xc, yc) = ((xlo + xhi) / 2.0, (ylo + yhi) / 2.0);
    let (xr, yr) = (span * 0.5 * SIZE.0 as f64 / SIZE.1 as f64, span * 0.5);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{} — paths", run.title), ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(xc - xr..xc + xr, yc - yr..yc + yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(with_unit(
            &format!("{}, component 1", run.decision_label),
            run.decision_unit.as_deref(),
        ))
        .y_desc(with_unit(
            &format!("{}, component 2", run.decision_label),
            run.decision_unit.as_deref(),
        ))
        .label_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for i in 0..run.players {
        let style = ShapeStyle::from(colour(i)).stroke_width(2);
        let at = |s: usize| {
            (
                run.decisions[s * nm + i * 2],
                run.decisions[s * nm + i * 2 + 1],
            )
        };
        chart
            .draw_series(LineSeries::new((0..samples).map(at), style))
            .map_err(err)?
            .label(format!("player {}", i + 1))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        let ends = (
            TriangleMarker::new(at(0), 9, colour(i).filled()),
            Circle::new(at(samples - 1), 6, colour(i).filled()),
        );
        chart.draw_series(std::iter::once(ends.0)).map_err(err)?;
        chart.draw_series(std::iter::once(ends.1)).map_err(err)?;
    }
    if run.outline {
        let last = &run.decisions[(samples - 1) * nm..samples * nm];
        let corners = (0..=run.players)
            .map(|i| (last[(i % run.players) * 2], last[(i % run.players) * 2 + 1]));
        chart
            .draw_series(DashedLineSeries::new(corners, 6, 4, BLACK.stroke_width(1)))
            .map_err(err)?
            .label("final formation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    }
    legend(&mut chart)?;
    root.present().map_err(err)?;
    Ok(())
}

/// One curve of a log-scale convergence plot.
pub struct Curve<'a> {
    /// Legend entry.
    pub label: String,
    /// x values.
    pub times: &'a [f64],
    /// y values (> 0 are drawn).
    pub values: &'a [f64],
    /// An envelope (lower, upper) per time, shaded in the curve's colour.
    pub band: Option<(&'a [f64], &'a [f64])>,
}

fn log_curves<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    time_label: &str,
    y_label: &str,
    curves: &[Curve<'_>],
    marks: (&[f64], u64),
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let (lo, hi) = log_range(curves);
    let t_end = curves
        .iter()
        .filter_map(|c| c.times.last().copied())
        .fold(0.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..t_end.max(f64::MIN_POSITIVE), (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(time_label)
        .y_desc(y_label)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for (c, curve) in curves.iter().enumerate() {
        if let Some((below, above)) = curve.band {
            let outline = band_outline(curve.times, (below, above), (lo, hi));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    colour(c).mix(0.25).filled(),
                )))
                .map_err(err)?;
        }
        let style = ShapeStyle::from(colour(c)).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                curve
                    .times
                    .iter()
                    .zip(curve.values)
                    .filter(|(_, v)| **v > 0.0 && v.is_finite())
                    .map(|(t, v)| (*t, *v)),
                style,
            ))
            .map_err(err)?
            .label(curve.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    mark_switches(&mut chart, (marks.0, marks.1), (lo, hi))?;
    legend(&mut chart)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The y range of a log plot: the positive finite values of the curves and their bands,
/// widened by 2× either way ([1e-12, 1] when there are none).
fn log_range(curves: &[Curve<'_>]) -> (f64, f64) {
    let positive = curves
        .iter()
        .flat_map(|c| {
            let (lo, hi) = c.band.unwrap_or((&[], &[]));
            c.values.iter().chain(lo).chain(hi).copied()
        })
        .filter(|v| *v > 0.0 && v.is_finite());
    let (lo, hi) = positive.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if lo.is_finite() {
        (lo / 2.0, hi * 2.0)
    } else {
        (1e-12, 1.0)
    }
}

/// The polygon of an envelope (below along the times, above back), clipped to the axis
/// [lo, hi]: a diverged run's +∞ is the top, NaN the bottom.
fn band_outline(
    times: &[f64],
    (below, above): (&[f64], &[f64]),
    (lo, hi): (f64, f64),
) -> Vec<(f64, f64)> {
    let clip = |v: f64| if v.is_nan() { lo } else { v.clamp(lo, hi) };
    let mut outline: Vec<(f64, f64)> = times
        .iter()
        .zip(below)
        .map(|(t, v)| (*t, clip(*v)))
        .collect();
    outline.extend(times.iter().zip(above).rev().map(|(t, v)| (*t, clip(*v))));
    outline
}

/// Writes every figure of a run into `dir`; returns the files written.
pub fn render_run(dir: &Path, run: &RunSeries<'_>) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = render(dir, "decisions", &Figure::Decisions(run))?;
    if run.dim == 2 {
        files.extend(render(dir, "paths", &Figure::Paths(run))?);
    }
    let curves = [
        Curve {
            label: "distance to the NE ‖x − x*‖".into(),
            times: run.times,
            values: run.distance,
            band: None,
        },
        Curve {
            label: "estimate error (all N² estimates against the true x)".into(),
            times: run.times,
            values: run.estimate_error,
            band: None,
        },
    ];
    let title = format!("{} — convergence", run.title);
    let figure = Figure::Log {
        title: &title,
        time_label: &run.time_label,
        y_label: "distance (log scale)",
        curves: &curves,
        marks: (&run.switches.0, run.switches.1),
    };
    files.extend(render(dir, "convergence", &figure)?);
    Ok(files)
}

/// Writes `band.png`/`band.svg`: per sweep point, the median relative distance over its seeds
/// with the 5–95 % envelope shaded.
pub fn render_band(dir: &Path, title: &str, curves: &[Curve<'_>]) -> anyhow::Result<Vec<PathBuf>> {
    let figure = Figure::Log {
        title,
        time_label: "time",
        y_label: "‖x − x*‖ / ‖x(0) − x*‖: median, 5–95 % shaded (log scale)",
        curves,
        marks: (&[], 0),
    };
    render(dir, "band", &figure)
}

/// Writes `compare.png`/`compare.svg`: the relative distances of several runs.
pub fn render_compare(dir: &Path, curves: &[Curve<'_>]) -> anyhow::Result<Vec<PathBuf>> {
    let figure = Figure::Log {
        title: "relative distance to the Nash equilibrium",
        time_label: "time",
        y_label: "‖x − x*‖ / ‖x(0) − x*‖ (log scale)",
        curves,
        marks: (&[], 0),
    };
    render(dir, "compare", &figure)
}
