//! `perpetua limit`: the most pops any policy could collect in the
//! configured world, and what the bound assumes.

use std::fmt::Write as _;

use clap::Args;
use perpetua_engine::limit::{limit, Limit, LimitError, MEASURED_HOPS, UNITS_PER_HOP};
use perpetua_engine::Config;

use crate::ConfigArgs;

#[derive(Args, Debug)]
pub(crate) struct LimitArgs {
    /// Print the bound and its parts as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    config: ConfigArgs,
}

pub(crate) fn run(args: &LimitArgs) -> anyhow::Result<()> {
    let config = args.config.load(&[])?;
    let l = limit(&config).map_err(|e| anyhow::anyhow!("no bound for this world: {e}"))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&l)?);
    } else {
        print!("{}", describe(&config, &l));
    }
    Ok(())
}

/// The bound in words: the figure, its parts and what it assumes.
pub(crate) fn describe(config: &Config, l: &Limit) -> String {
    let mut s = String::new();
    let uavs = config.experiment.uavs;
    let _ = writeln!(
        s,
        "{:.3} pops/s: the most the {uavs} UAV(s) of this world can collect together",
        l.pops_per_s
    );
    let _ = writeln!(
        s,
        "- the laws alone: {:.3} pops/s ({} bubble(s) in reach, each once per {} s relapse)",
        l.laws_pops_per_s, l.bubbles_in_reach, config.world.relapse_time_s
    );
    let _ =
        writeln!(s, "- the hop model: {:.3} pops/s per UAV ({} states per UAV)", l.uav_pops_per_s, l.states);
    let _ = writeln!(
        s,
        "- in any 60 s at most {:.0} pops; in a {} s episode from the experiment's start sets at most {:.0}; \
         summed cumulative reward (discount {} per decision) at most {:.2}",
        l.window_pops, config.duration_s, l.episode_pops, config.agent.reward_discount, l.cumulative_reward_sum
    );
    let t = &l.hop_times;
    let _ = writeln!(
        s,
        "The hop model (per UAV; each assumption lets it collect at least what the world allows):\n\
         - moves between adjacent way-points, back to back, none shorter than {:.2} s (the shortest of {} \
         measured moves, {:.2} s, less a tick; their mean {:.2} s, {} timed out);\n\
         - a move pops a bubble its straight segment passes closer than r = {} m, counted at the move's start; \
         pops are optional (the noise's pops from a neighbouring way-point are not modelled);\n\
         - time in units of {:.2} s ({} per shortest move), relapse clocks rounded up and time charged \
         rounded down; a bubble relapses after {} units once the UAV is r away from it;\n\
         - every UAV has the bubbles to itself, so the UAVs' rates add up; the laws' bound caps the sum.",
        l.hop_s,
        MEASURED_HOPS,
        t.shortest_s,
        t.mean_s,
        t.failed,
        config.world.acceptance_radius,
        l.unit_s,
        UNITS_PER_HOP,
        l.relapse_units
    );
    s
}

/// The experiment table's cell: a pop rate and its share of the bound.
pub(crate) fn share(rate: f64, limit: &Result<Limit, LimitError>) -> String {
    match limit {
        Ok(l) if l.pops_per_s > 0.0 => format!("{rate:.3} ({:.0}%)", 100.0 * rate / l.pops_per_s),
        _ => format!("{rate:.3} (n/a)"),
    }
}
