//! The thesis's figures 4.1 to 4.12 (and its Figure 3.4, the eps
//! schedule) as PNG files, drawn with plotters and an embedded DejaVu font
//! so that no system font is needed.

use std::path::Path;
use std::sync::Once;

use perpetua_agent::Algorithm;
use perpetua_engine::experiment::ALPHA;
use perpetua_engine::sweep::{MeanCi, PointAlgorithm, PointClaim, PointSummary, SweepPlan};
use perpetua_engine::{Config, EpisodeResult, UavSample};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ColorMap;
use plotters::style::FontStyle;

const SIZE: (u32, u32) = (1000, 620);

fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        if plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).is_err() {
            eprintln!("warning: the embedded DejaVu font did not load; figures will lack text");
        }
    });
}

/// What a time-series figure plots of each UAV's sample.
#[derive(Clone, Copy)]
enum Series {
    CumulativeReward,
    StatesVisited,
}

impl Series {
    fn value(self, u: &UavSample) -> f64 {
        match self {
            Series::CumulativeReward => u.cumulative_reward,
            Series::StatesVisited => u.states_visited as f64,
        }
    }

    fn label(self) -> &'static str {
        match self {
            Series::CumulativeReward => "cumulative reward",
            Series::StatesVisited => "states visited",
        }
    }
}

/// Which UAVs a line sums: one, or all of them.
#[derive(Clone, Copy)]
enum Uavs {
    One(usize),
    Sum,
}

fn thesis_name(a: Algorithm) -> &'static str {
    match a {
        Algorithm::Q => "Q-learning Without Planning",
        Algorithm::QHtn => "Q-learning With Planning",
        Algorithm::Random => "the Random Baseline",
        Algorithm::HtnOnly => "the Planner-only Baseline",
    }
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e}")
}

type Axes<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A white canvas of the figures' size.
fn canvas(path: &Path) -> anyhow::Result<DrawingArea<BitMapBackend<'_>, Shift>> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    Ok(root)
}

/// The figures' common frame: caption, margins, labelled axes.
fn axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    caption: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_desc, y_desc): (&str, &str),
    integer_x: bool,
) -> anyhow::Result<Axes<'a, 'b>> {
    let mut chart = ChartBuilder::on(root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    let integer = |x: &f64| format!("{x:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc).y_desc(y_desc).label_style(("sans-serif", 14));
    if integer_x {
        mesh.x_label_formatter(&integer);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

/// The legend of the labelled series.
fn legend<'a, 'b: 'a>(chart: &mut Axes<'a, 'b>, position: SeriesLabelPosition) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)
}

/// One line per episode of `algorithm`, and their mean in black.
fn time_series(
    path: &Path,
    caption: &str,
    episodes: &[&EpisodeResult],
    series: Series,
    uavs: Uavs,
) -> anyhow::Result<()> {
    let lines: Vec<Vec<(f64, f64)>> = episodes
        .iter()
        .map(|e| {
            e.samples
                .iter()
                .map(|s| {
                    let v = match uavs {
                        Uavs::One(u) => series.value(&s.uavs[u]),
                        Uavs::Sum => s.uavs.iter().map(|u| series.value(u)).sum(),
                    };
                    (s.t, v)
                })
                .collect()
        })
        .collect();
    let t_max = lines.iter().flatten().map(|p| p.0).fold(1.0, f64::max);
    let y_max = lines.iter().flatten().map(|p| p.1).fold(1.0, f64::max) * 1.05;
    let root = canvas(path)?;
    let mut chart = axes(
        &root,
        caption,
        0.0..t_max,
        0.0..y_max,
        ("time stamp, simulated seconds", series.label()),
        false,
    )?;
    for (i, line) in lines.iter().enumerate() {
        let color = Palette99::pick(i).mix(0.55);
        chart.draw_series(LineSeries::new(line.iter().copied(), color.stroke_width(1))).map_err(err)?;
    }
    if let Some(first) = lines.first() {
        let mean: Vec<(f64, f64)> = (0..first.len())
            .map(|k| {
                let vals: Vec<f64> = lines.iter().filter_map(|l| l.get(k).map(|p| p.1)).collect();
                (first[k].0, vals.iter().sum::<f64>() / vals.len() as f64)
            })
            .collect();
        chart
            .draw_series(LineSeries::new(mean, BLACK.stroke_width(3)))
            .map_err(err)?
            .label(format!("mean of {} episodes", lines.len()))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One point per simulation (episode) and algorithm.
fn per_simulation(
    path: &Path,
    caption: &str,
    y_label: &str,
    series: &[(String, RGBColor, Vec<f64>)],
) -> anyhow::Result<()> {
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(1).max(1);
    let y_max = series.iter().flat_map(|s| s.2.iter().copied()).fold(1.0, f64::max) * 1.1;
    let root = canvas(path)?;
    let mut chart =
        axes(&root, caption, 0.5..n as f64 + 0.5, 0.0..y_max, ("simulation (start pair)", y_label), true)?;
    for (label, color, values) in series {
        let pts: Vec<(f64, f64)> = values.iter().enumerate().map(|(i, &v)| ((i + 1) as f64, v)).collect();
        chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(2))).map_err(err)?;
        let color = *color;
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)?;
    root.present().map_err(err)?;
    Ok(())
}

fn eps_schedule(path: &Path, config: &Config) -> anyhow::Result<()> {
    let t_max = config.duration_s;
    let points: Vec<(f64, f64)> =
        (0..=600).map(|i| t_max * f64::from(i) / 600.0).map(|t| (t, config.agent.decaying_eps(t))).collect();
    let root = canvas(path)?;
    let caption = "Figure 3.4: Epsilon VS Time Stamp For Temporal Difference Learning";
    let mut chart =
        axes(&root, caption, 0.0..t_max, 0.0..1.05, ("time stamp, simulated seconds", "eps"), false)?;
    chart.draw_series(LineSeries::new(points, BLUE.stroke_width(2))).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes the figures that the configured algorithms allow: 4.1-4.3 and
/// 4.7-4.8 need q, 4.4-4.6 and 4.9-4.10 need q_htn, 4.11-4.12 need both.
pub(crate) fn write_all(dir: &Path, config: &Config, episodes: &[EpisodeResult]) -> anyhow::Result<()> {
    register_font();
    let of = |a: Algorithm| episodes.iter().filter(|e| e.spec.algorithm == a).collect::<Vec<_>>();
    let (q, q_htn) = (of(Algorithm::Q), of(Algorithm::QHtn));
    let two_uavs = config.experiment.uavs >= 2;
    let mut figure = 1;
    for (a, runs) in [(Algorithm::Q, &q), (Algorithm::QHtn, &q_htn)] {
        if runs.is_empty() || !two_uavs {
            figure += 3;
            continue;
        }
        let name = thesis_name(a);
        for (uavs, who, tag) in [
            (Uavs::One(0), "UAV_0", "uav_0"),
            (Uavs::One(1), "UAV_1", "uav_1"),
            (Uavs::Sum, "Sum Of UAV_0 And UAV_1", "sum"),
        ] {
            let caption =
                format!("Figure 4.{figure}: Cumulative Reward Collected VS Time Stamp For {who} In {name}");
            let file = dir.join(format!("fig_4_{figure:02}_cumulative_reward_{tag}_{a}.png"));
            time_series(&file, &caption, runs, Series::CumulativeReward, uavs)?;
            figure += 1;
        }
    }
    for (a, runs) in [(Algorithm::Q, &q), (Algorithm::QHtn, &q_htn)] {
        if runs.is_empty() || !two_uavs {
            figure += 2;
            continue;
        }
        for u in 0..2 {
            let caption = format!(
                "Figure 4.{figure}: Number Of Visited States VS Time Stamp For UAV_{u} In {}",
                thesis_name(a)
            );
            let file = dir.join(format!("fig_4_{figure:02}_states_visited_uav_{u}_{a}.png"));
            time_series(&file, &caption, runs, Series::StatesVisited, Uavs::One(u))?;
            figure += 1;
        }
    }
    if !q.is_empty() && !q_htn.is_empty() {
        let reward: Vec<(String, RGBColor, Vec<f64>)> = [(Algorithm::Q, &q), (Algorithm::QHtn, &q_htn)]
            .iter()
            .map(|(a, runs)| {
                let values = runs.iter().map(|e| e.cumulative_reward_sum()).collect();
                (thesis_name(*a).to_owned(), algorithm_color(*a), values)
            })
            .collect();
        per_simulation(
            &dir.join("fig_4_11_cumulative_reward_per_simulation.png"),
            &format!(
                "Figure 4.11: Cumulative Reward Collected For {} Simulations Each With Q-learning And With Q-learning With Planning",
                q.len()
            ),
            "cumulative reward, sum of the UAVs",
            &reward,
        )?;
        let states: Vec<(String, RGBColor, Vec<f64>)> = [(Algorithm::Q, &q), (Algorithm::QHtn, &q_htn)]
            .iter()
            .map(|(a, runs)| {
                let values = runs.iter().map(|e| e.states_visited_mean()).collect();
                (thesis_name(*a).to_owned(), algorithm_color(*a), values)
            })
            .collect();
        per_simulation(
            &dir.join("fig_4_12_states_explored_per_simulation.png"),
            &format!(
                "Figure 4.12: Number Of Explored States For {} Simulations Each With Q-learning And With Q-learning With Planning",
                q.len()
            ),
            "states visited, mean of the UAVs",
            &states,
        )?;
    }
    if !q.is_empty() {
        eps_schedule(&dir.join("fig_3_4_eps_schedule.png"), config)?;
    }
    Ok(())
}

/// Where each value of a swept key goes on a line plot's x axis: its
/// number, or (when some value is not a number) its position in the list.
fn sweep_positions(values: &[String]) -> (Vec<f64>, bool) {
    match values.iter().map(|v| v.parse::<f64>()).collect::<Result<Vec<_>, _>>() {
        Ok(xs) if xs.iter().all(|x| x.is_finite()) => (xs, true),
        _ => ((0..values.len()).map(|i| i as f64).collect(), false),
    }
}

/// A labelled line over the swept key: (interval low, value, interval
/// high) at each of its values; NaN ends draw no bar.
type SweepSeries = (String, RGBColor, Vec<(f64, f64, f64)>);

const CLAIM_NAMES: [&str; 3] = ["collects more", "explores fewer states", "varies less"];
const CLAIM_COLORS: [RGBColor; 3] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];

fn algorithm_color(a: Algorithm) -> RGBColor {
    match a {
        Algorithm::Q => RGBColor(214, 39, 40),
        Algorithm::QHtn => RGBColor(31, 119, 180),
        Algorithm::Random => RGBColor(127, 127, 127),
        Algorithm::HtnOnly => RGBColor(255, 127, 14),
    }
}

/// A line per series over the swept key, with a dashed reference level.
#[allow(clippy::too_many_arguments)]
fn sweep_lines(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    caption: &str,
    key: &str,
    values: &[String],
    y_desc: &str,
    series: &[SweepSeries],
    reference: Option<f64>,
    log_labels: bool,
) -> anyhow::Result<()> {
    let (xs, numeric) = sweep_positions(values);
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let pad = ((x1 - x0) * 0.05).max(0.05);
    let finite = series
        .iter()
        .flat_map(|s| s.2.iter().flat_map(|&(a, b, c)| [a, b, c]))
        .chain(reference)
        .filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let margin = ((hi - lo) * 0.08).max(1e-3);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0 - pad..x1 + pad, lo - margin..hi + margin)
        .map_err(err)?;
    let category = |x: &f64| {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < values.len() {
            values[i as usize].clone()
        } else {
            String::new()
        }
    };
    let power = |y: &f64| format!("{:.0e}", 10f64.powf(*y));
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(key).y_desc(y_desc).label_style(("sans-serif", 13));
    if !numeric {
        mesh.x_label_formatter(&category);
    }
    if log_labels {
        mesh.y_label_formatter(&power);
    }
    mesh.draw().map_err(err)?;
    if let Some(level) = reference {
        chart
            .draw_series(DashedLineSeries::new(
                [(x0 - pad, level), (x1 + pad, level)],
                6,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?;
    }
    for (label, color, points) in series {
        let color = *color;
        let line: Vec<(f64, f64)> =
            xs.iter().zip(points).filter(|(_, p)| p.1.is_finite()).map(|(&x, p)| (x, p.1)).collect();
        chart.draw_series(LineSeries::new(line.clone(), color.stroke_width(2))).map_err(err)?;
        chart
            .draw_series(
                xs.iter()
                    .zip(points)
                    .filter(|(_, p)| p.0.is_finite() && p.2.is_finite())
                    .map(|(&x, p)| ErrorBar::new_vertical(x, p.0, p.1, p.2, color.stroke_width(1), 6)),
            )
            .map_err(err)?;
        chart
            .draw_series(line.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(err)?
            .label(label.as_str())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// A heat map of `value(point)` over two swept keys; cells where `mark`
/// holds are framed in black.
#[allow(clippy::too_many_arguments)]
fn sweep_heat_map(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    caption: &str,
    plan: &SweepPlan,
    points: &[PointSummary],
    value: &dyn Fn(&PointSummary) -> f64,
    mark: &dyn Fn(&PointSummary) -> bool,
    show: &dyn Fn(f64) -> String,
) -> anyhow::Result<()> {
    use plotters::style::colors::colormaps::ViridisRGB;
    let (xv, yv) = (&plan.axes[0].values, &plan.axes[1].values);
    let cells: Vec<f64> = points.iter().map(value).collect();
    let finite = cells.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let (lo, hi) = if lo.is_finite() && hi > lo { (lo, hi) } else { (lo.min(0.0), lo.max(0.0) + 1.0) };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        // An integer range holds its end: n values are 0..n - 1.
        .build_cartesian_2d((0..xv.len() - 1).into_segmented(), (0..yv.len() - 1).into_segmented())
        .map_err(err)?;
    let label = |vals: &[String], v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) if *i < vals.len() => vals[*i].clone(),
        _ => String::new(),
    };
    let (x_label, y_label) = (|v: &SegmentValue<usize>| label(xv, v), |v: &SegmentValue<usize>| label(yv, v));
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(plan.axes[0].key.as_str())
        .y_desc(plan.axes[1].key.as_str())
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(err)?;
    let n2 = yv.len();
    for (k, (p, &v)) in points.iter().zip(&cells).enumerate() {
        let (i, j) = (k / n2, k % n2);
        let edge = |a: usize, n: usize| if a < n { SegmentValue::Exact(a) } else { SegmentValue::Last };
        let corner = |a: usize, b: usize| (edge(a, xv.len()), edge(b, n2));
        let color = if v.is_finite() {
            <ViridisRGB as ColorMap<RGBColor, f64>>::get_color_normalized(&ViridisRGB, v, lo, hi)
        } else {
            RGBColor(220, 220, 220)
        };
        chart
            .draw_series([Rectangle::new([corner(i, j), corner(i + 1, j + 1)], color.filled())])
            .map_err(err)?;
        if mark(p) {
            chart
                .draw_series([Rectangle::new([corner(i, j), corner(i + 1, j + 1)], BLACK.stroke_width(3))])
                .map_err(err)?;
        }
        let text_color = if v.is_finite() && (v - lo) / (hi - lo) > 0.6 { BLACK } else { WHITE };
        chart
            .draw_series([Text::new(
                show(v),
                (SegmentValue::CenterOf(i), SegmentValue::CenterOf(j)),
                ("sans-serif", 13).into_font().color(&text_color),
            )])
            .map_err(err)?;
    }
    Ok(())
}

fn claim_value(p: &PointSummary, claim: usize, f: impl Fn(&PointClaim) -> f64) -> f64 {
    p.claims.get(claim).map_or(f64::NAN, f)
}

/// One heat map per claim, side by side, of `value` over two swept keys.
fn claim_heat_maps(
    path: &Path,
    plan: &SweepPlan,
    points: &[PointSummary],
    title: &dyn Fn(usize) -> &'static str,
    value: &dyn Fn(&PointClaim) -> f64,
    show: &dyn Fn(f64) -> String,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1500, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    for (c, area) in root.split_evenly((1, 3)).iter().enumerate() {
        sweep_heat_map(
            area,
            &format!("{}: {}", CLAIM_NAMES[c], title(c)),
            plan,
            points,
            &|p| claim_value(p, c, value),
            &|p| p.claims.get(c).is_some_and(|c| c.claim.holds),
            show,
        )?;
    }
    root.present().map_err(err)
}

/// The sweep's figures for one or two swept keys (none for more): the
/// claims' p-values and effect sizes over the grid, and each algorithm's
/// mean with its 95% interval. Returns the files written.
pub(crate) fn sweep(dir: &Path, plan: &SweepPlan, points: &[PointSummary]) -> anyhow::Result<Vec<String>> {
    register_font();
    let mut written = Vec::new();
    let has_claims = points.iter().any(|p| !p.claims.is_empty());
    let log_p = |c: &PointClaim| c.claim.p.max(1e-300).log10();
    match plan.axes.len() {
        1 => {
            let (key, values) = (plan.axes[0].key.as_str(), &plan.axes[0].values);
            if has_claims {
                let path = dir.join("claims.png");
                let root = canvas(&path)?;
                let series: Vec<_> = (0..3)
                    .map(|c| {
                        let v: Vec<_> =
                            points.iter().map(|p| (f64::NAN, claim_value(p, c, log_p), f64::NAN)).collect();
                        (CLAIM_NAMES[c].to_owned(), CLAIM_COLORS[c], v)
                    })
                    .collect();
                let caption = format!("The thesis's claims over {key}: p-value (dashed: 0.05)");
                sweep_lines(&root, &caption, key, values, "p-value", &series, Some(ALPHA.log10()), true)?;
                root.present().map_err(err)?;
                written.push("claims.png".to_owned());
                let path = dir.join("effects.png");
                let root = canvas(&path)?;
                let (left, right) = root.split_horizontally(SIZE.0 / 2);
                let d: Vec<_> = (0..2)
                    .map(|c| {
                        let v: Vec<_> = points
                            .iter()
                            .map(|p| (f64::NAN, claim_value(p, c, |c| c.effect), f64::NAN))
                            .collect();
                        (CLAIM_NAMES[c].to_owned(), CLAIM_COLORS[c], v)
                    })
                    .collect();
                sweep_lines(&left, "Cohen's d, q_htn against q", key, values, "d", &d, Some(0.0), false)?;
                let ratio = vec![(
                    CLAIM_NAMES[2].to_owned(),
                    CLAIM_COLORS[2],
                    points.iter().map(|p| (f64::NAN, claim_value(p, 2, |c| c.effect), f64::NAN)).collect(),
                )];
                sweep_lines(
                    &right,
                    "sd of the reward, q_htn / q",
                    key,
                    values,
                    "ratio",
                    &ratio,
                    Some(1.0),
                    false,
                )?;
                root.present().map_err(err)?;
                written.push("effects.png".to_owned());
            }
            let path = dir.join("means.png");
            let root = canvas(&path)?;
            let (left, right) = root.split_horizontally(SIZE.0 / 2);
            let metric = |f: &dyn Fn(&PointAlgorithm) -> MeanCi| -> Vec<SweepSeries> {
                plan.algorithms
                    .iter()
                    .enumerate()
                    .map(|(i, &a)| {
                        let v = points
                            .iter()
                            .map(|p| f(&p.algorithms[i]))
                            .map(|m| (m.low, m.mean, m.high))
                            .collect();
                        (a.name().to_owned(), algorithm_color(a), v)
                    })
                    .collect()
            };
            sweep_lines(
                &left,
                "summed pops, mean and 95% interval",
                key,
                values,
                "pops",
                &metric(&|a| a.pops_sum),
                None,
                false,
            )?;
            sweep_lines(
                &right,
                "summed cumulative reward, mean and 95% interval",
                key,
                values,
                "cumulative reward",
                &metric(&|a| a.cumulative_reward_sum),
                None,
                false,
            )?;
            root.present().map_err(err)?;
            written.push("means.png".to_owned());
        }
        2 => {
            if has_claims {
                let p_title = |_: usize| "log10 p (framed: holds)";
                claim_heat_maps(&dir.join("claims.png"), plan, points, &p_title, &log_p, &|v| {
                    format!("{v:.1}")
                })?;
                written.push("claims.png".to_owned());
                let effect_title = |c: usize| if c == 2 { "sd ratio q_htn / q" } else { "Cohen's d" };
                let effect = |c: &PointClaim| c.effect;
                claim_heat_maps(&dir.join("effects.png"), plan, points, &effect_title, &effect, &|v| {
                    format!("{v:.2}")
                })?;
                written.push("effects.png".to_owned());
            }
            // Means over the first key, a panel per value of the second.
            let (second, n2) = (&plan.axes[1], plan.axes[1].values.len());
            let cols = n2.min(3);
            let rows = n2.div_ceil(cols);
            let path = dir.join("means.png");
            let root = BitMapBackend::new(&path, (500 * cols as u32, 420 * rows as u32)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            for (j, area) in root.split_evenly((rows, cols)).iter().enumerate().take(n2) {
                let at: Vec<&PointSummary> = points.iter().skip(j).step_by(n2).collect();
                let series: Vec<_> = plan
                    .algorithms
                    .iter()
                    .enumerate()
                    .map(|(i, &a)| {
                        let v = at
                            .iter()
                            .map(|p| p.algorithms[i].pops_sum)
                            .map(|m| (m.low, m.mean, m.high))
                            .collect();
                        (a.name().to_owned(), algorithm_color(a), v)
                    })
                    .collect();
                let caption = format!("summed pops at {}={}", second.key, second.values[j]);
                sweep_lines(
                    area,
                    &caption,
                    &plan.axes[0].key,
                    &plan.axes[0].values,
                    "pops",
                    &series,
                    None,
                    false,
                )?;
            }
            root.present().map_err(err)?;
            written.push("means.png".to_owned());
        }
        _ => {}
    }
    Ok(written)
}
