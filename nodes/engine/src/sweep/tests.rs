use super::*;
use crate::{episode_specs, run_episodes};

fn plan(axes: &[&str], seeds: &[u64]) -> SweepPlan {
    SweepPlan {
        axes: axes.iter().map(|a| SweepAxis::parse(a).unwrap()).collect(),
        seeds: seeds.to_vec(),
        algorithms: vec![Algorithm::Q, Algorithm::QHtn],
        fixed: vec!["duration_s=12.0".into()],
        world_file: None,
    }
}

#[test]
fn axes_take_lists_ranges_and_values_with_commas() {
    let a = SweepAxis::parse("world.acceptance_radius=0.9, 0.98,1.0").unwrap();
    assert_eq!(a.key, "world.acceptance_radius");
    assert_eq!(a.values, ["0.9", "0.98", "1.0"]);
    let r = SweepAxis::parse("world.acceptance_radius=0.80:1.00:0.02").unwrap();
    assert_eq!(r.values.len(), 11);
    assert_eq!((r.values[0].as_str(), r.values[1].as_str(), r.values[10].as_str()), ("0.80", "0.82", "1.00"));
    let g = SweepAxis::parse("world.grid.size=[2,2,2],[3, 3, 3]").unwrap();
    assert_eq!(g.values, ["[2,2,2]", "[3, 3, 3]"]);
    let q = SweepAxis::parse(r#"experiment.algorithms=["q","q_htn"],["random"]"#).unwrap();
    assert_eq!(q.values.len(), 2);
}

#[test]
fn bad_axes_say_what_is_wrong() {
    for (arg, says) in [
        ("world.acceptance_radius", "key=v1,v2"),
        ("world.acceptance_radius=0.9,,1.0", "empty value"),
        ("world.acceptance_radius=1.0:0.8:0.1", "stop is below start"),
        ("world.acceptance_radius=0.8:1.0:0", "positive"),
        ("world.acceptance_radius=0.9,0.9", "twice"),
    ] {
        let e = SweepAxis::parse(arg).unwrap_err().to_string();
        assert!(e.contains(says), "{arg}: {e}");
    }
}

#[test]
fn units_cover_the_grid_and_shards_split_it_without_overlap() {
    let p = plan(&["world.acceptance_radius=0.9,1.0", "physics.v_max=0.4,0.5,0.6"], &[1, 2]);
    let points = p.points();
    assert_eq!(points.len(), 6);
    assert_eq!(points[0], ["0.9", "0.4"]);
    assert_eq!(points[1], ["0.9", "0.5"], "the last axis varies fastest");
    let units = p.units();
    assert_eq!(units.len(), 12);
    assert_eq!((units[1].point, units[1].seed), (0, 2));
    let mut owners = vec![0; units.len()];
    for i in 1..=5 {
        let shard = Shard::parse(&format!("{i}/5")).unwrap();
        for u in units.iter().filter(|u| shard.owns(u)) {
            owners[u.index] += 1;
        }
    }
    assert!(owners.iter().all(|&n| n == 1), "each unit in exactly one shard: {owners:?}");
    for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
        assert!(Shard::parse(bad).unwrap_err().contains("i/n"), "{bad}");
    }
    let names: std::collections::HashSet<String> = units.iter().map(SweepUnit::file_name).collect();
    assert_eq!(names.len(), units.len());
}

#[test]
fn a_unit_gets_its_values_its_seed_and_a_bad_point_is_named() {
    let p = plan(&["world.acceptance_radius=0.9,-1.0"], &[7]);
    let units = p.units();
    let c = p.config(&units[0], |sets| Config::load(None, sets)).unwrap();
    assert_eq!((c.world.acceptance_radius, c.seed, c.duration_s), (0.9, 7, 12.0));
    assert_eq!(c.experiment.algorithms, [Algorithm::Q, Algorithm::QHtn]);
    let e = p.config(&units[1], |sets| Config::load(None, sets)).unwrap_err().to_string();
    assert!(
        e.contains("world.acceptance_radius") && e.contains("sweep point world.acceptance_radius=-1.0"),
        "{e}"
    );
}

#[test]
fn rows_read_back_bit_for_bit_and_points_summarize_them() {
    let p = plan(&["world.acceptance_radius=0.9"], &[1, 2]);
    let mut rows = Vec::new();
    for unit in p.units() {
        let config = p.config(&unit, |sets| Config::load(None, sets)).unwrap();
        let specs = episode_specs(&config);
        rows.extend(SweepRow::of_unit(&unit, &run_episodes(&config, &specs, 1, &|_| {})));
    }
    assert_eq!(rows.len(), 2 * 60);
    for r in &rows {
        let fields = r.fields();
        let back = SweepRow::from_fields(1, &fields.iter().map(String::as_str).collect::<Vec<_>>()).unwrap();
        assert_eq!(&back, r);
        assert_eq!(r.cumulative_reward_sum.to_bits(), back.cumulative_reward_sum.to_bits());
        assert!(r.pops_last_60s <= r.pops_sum);
        assert_eq!(r.pops_last_60s, r.pops_sum, "a 12 s episode is all in its last 60 s");
    }
    assert!(SweepRow::from_fields(1, &["0.9", "1"]).unwrap_err().contains("fields"));
    let points = summarize_points(&p, &rows);
    assert_eq!(points.len(), 1);
    let point = &points[0];
    assert_eq!(point.seeds, 2);
    for a in &point.algorithms {
        let m = a.cumulative_reward_sum;
        assert_eq!(m.n, 60);
        assert!(m.low <= m.mean && m.mean <= m.high);
    }
    assert_eq!(point.claims.len(), 3);
    for c in &point.claims[..2] {
        // Cohen's d points the way the means do.
        let more = c.claim.metric == "cumulative_reward_sum";
        assert_eq!(
            c.effect > 0.0,
            if more { c.claim.direction_as_thesis } else { !c.claim.direction_as_thesis }
        );
    }
    assert_eq!(point.claims[2].effect < 1.0, point.claims[2].claim.direction_as_thesis);
    for c in &point.claims {
        assert!(c.seeds_holding <= 2);
    }
    // 12 s is enough for planning to collect more in each seed alone.
    assert_eq!(point.claims[0].seeds_holding, 2, "{:?}", point.claims[0]);
    let csv = points_csv(&p, &points);
    assert_eq!(csv.lines().count(), 1 + 2);
    assert!(csv.starts_with("world.acceptance_radius,seeds,algorithm,episodes,cumulative_reward_sum_mean"));
}

#[test]
fn a_mean_interval_is_students() {
    let m = MeanCi::of(&[1.0, 2.0, 3.0]);
    // t(0.975, 2) = 4.302653; sd 1; n 3.
    assert!((m.high - 2.0 - 4.302653 / 3f64.sqrt()).abs() < 1e-5, "{m:?}");
    assert!(MeanCi::of(&[1.0]).low.is_nan());
}

#[test]
fn fields_with_commas_are_quoted() {
    assert_eq!(csv_field("[2,2,2]"), "\"[2,2,2]\"");
    assert_eq!(csv_field("0.9"), "0.9");
    assert_eq!(csv_field("\"q\""), "\"\"\"q\"\"\"");
}
