//! The thesis's figures 4.1 to 4.12 (and its Figure 3.4, the eps
//! schedule) as PNG files, drawn with plotters and an embedded DejaVu font
//! so that no system font is needed.

use std::path::Path;
use std::sync::Once;

use perpetua_agent::Algorithm;
use perpetua_engine::{Config, EpisodeResult, UavSample};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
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
        let colors = [RGBColor(214, 39, 40), RGBColor(31, 119, 180)];
        let reward: Vec<(String, RGBColor, Vec<f64>)> = [(Algorithm::Q, &q), (Algorithm::QHtn, &q_htn)]
            .iter()
            .zip(colors)
            .map(|((a, runs), c)| {
                (thesis_name(*a).to_owned(), c, runs.iter().map(|e| e.cumulative_reward_sum()).collect())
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
            .zip(colors)
            .map(|((a, runs), c)| {
                (thesis_name(*a).to_owned(), c, runs.iter().map(|e| e.states_visited_mean()).collect())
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
