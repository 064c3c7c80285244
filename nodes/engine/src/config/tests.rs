use super::*;
use perpetua_world::testing::thesis_world;

fn with(sets: &[&str]) -> Result<Config, ConfigError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(None, &sets)
}

fn err(sets: &[&str]) -> String {
    with(sets).unwrap_err().to_string()
}

#[test]
fn embedded_defaults_are_the_thesis_values() {
    let c = Config::thesis();
    assert_eq!(c.world, thesis_world());
    assert_eq!(c.physics, PhysicsParams::thesis());
    assert_eq!(c.agent, AgentParams::thesis());
    assert_eq!((c.seed, c.duration_s), (1, 300.0));
    assert_eq!(c.experiment.algorithms, Algorithm::ALL.to_vec());
    let sets = c.start_sets();
    assert_eq!(sets.len(), 30, "every ordered pair of 6 start points");
    assert!(sets.iter().all(|s| s.len() == 2 && s[0] != s[1]));
    // The six start points are the way-points other than bubble_2 and bubble_3.
    let b2 = Cell::new(1, 1, 0);
    let b3 = Cell::new(1, 0, 1);
    assert!(sets.iter().flatten().all(|c| *c != b2 && *c != b3));
}

#[test]
fn set_overrides_a_key_and_parses_values_as_toml() {
    let c = with(&["world.acceptance_radius=0.9", "experiment.algorithms=[\"q\"]", "seed=7"]).unwrap();
    assert_eq!(c.world.acceptance_radius, 0.9);
    assert_eq!(c.experiment.algorithms, vec![Algorithm::Q]);
    assert_eq!(c.seed, 7);
}

#[test]
fn unknown_keys_are_named() {
    let e = err(&["world.acceptance_radiuss=0.9"]);
    assert!(e.starts_with("world.acceptance_radiuss: unknown key"), "{e}");
    assert!(e.contains("acceptance_radius"), "lists the known keys: {e}");
    assert!(err(&["wrld.x=1"]).starts_with("wrld: unknown table"));
    assert!(err(&["seed"]).contains("key=value"));
}

#[test]
fn unknown_key_in_a_world_file_is_named() {
    let dir = std::env::temp_dir().join(format!("perpetua-config-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[physics]\nkp = 2.0\nkd = 1.0\n").unwrap();
    let e = Config::load(Some(&file), &[]).unwrap_err().to_string();
    assert!(e.contains("physics") && e.contains("unknown field `kd`"), "{e}");
    std::fs::write(&file, "[physics]\nkp = 2.0\n").unwrap();
    let c = Config::load(Some(&file), &[]).unwrap();
    assert_eq!((c.physics.kp, c.physics.ki), (2.0, 0.1), "a partial file merges over the defaults");
    std::fs::write(&file, "[physics\n").unwrap();
    assert!(Config::load(Some(&file), &[]).unwrap_err().to_string().contains("not valid TOML"));
    assert!(Config::load(Some(&dir.join("missing.toml")), &[])
        .unwrap_err()
        .to_string()
        .contains("cannot read"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn wrong_types_are_named_with_their_path() {
    let e = err(&["world.grid.size=[2, 2.5, 2]"]);
    assert!(e.starts_with("world.grid.size[1]:"), "{e}");
    let e = err(&["experiment.algorithms=[\"q\", \"sarsa\"]"]);
    assert!(e.starts_with("experiment.algorithms[1]:") && e.contains("q_htn"), "{e}");
    assert!(err(&["seed=-1"]).starts_with("seed:"));
}

#[test]
fn bubbles_and_starts_off_the_grid_are_refused() {
    let e = err(&["world.bubbles=[{name = \"b\", position = [-1.5, 0.0, 2.0]}]"]);
    assert!(e.starts_with("world.bubbles[0].position: [-1.5, 0.0, 2.0] is not a way-point"), "{e}");
    assert!(e.contains("x must be one of {-2, -1}"), "{e}");
    let e = err(&["experiment.start_points=[[-2.0, 0.0, 2.0], [5.0, 0.0, 2.0]]"]);
    assert!(e.starts_with("experiment.start_points[1]:"), "{e}");
    let e = err(&["experiment.start_sets=[[[-2.0, 0.0, 2.0], [-2.0, 0.0, 2.0]]]"]);
    assert!(e.starts_with("experiment.start_sets[0][1]:") && e.contains("distinct"), "{e}");
    let e = err(&["experiment.start_sets=[[[-2.0, 0.0, 2.0]]]"]);
    assert!(e.contains("one per UAV"), "{e}");
}

#[test]
fn duplicate_names_and_places_are_refused() {
    let e = err(&["world.bubbles=[{name = \"b\", position = [-2.0, 0.0, 2.0]}, {name = \"b\", position = [-1.0, 0.0, 2.0]}]"]);
    assert!(e.starts_with("world.bubbles[1].name: duplicate name 'b'"), "{e}");
    let e = err(&["world.bubbles=[{name = \"a\", position = [-2.0, 0.0, 2.0]}, {name = \"b\", position = [-2.0, 0.0, 2.0]}]"]);
    assert!(e.starts_with("world.bubbles[1].position:"), "{e}");
    assert!(err(&["experiment.algorithms=[\"q\", \"q\"]"]).contains("listed twice"));
}

#[test]
fn non_positive_times_and_nan_are_refused() {
    for key in [
        "duration_s",
        "world.relapse_time_s",
        "world.recent_pop_s",
        "physics.dt",
        "physics.tau",
        "physics.move_timeout_s",
        "agent.eps_tau_s",
        "experiment.sample_period_s",
    ] {
        for bad in ["0.0", "-1.0", "nan", "inf"] {
            let e = err(&[&format!("{key}={bad}")]);
            assert!(e.starts_with(&format!("{key}: must be a positive finite number")), "{key}={bad}: {e}");
        }
    }
    assert!(err(&["world.acceptance_radius=nan"]).starts_with("world.acceptance_radius:"));
    assert!(err(&["agent.alpha=1.5"]).contains("between 0 (exclusive) and 1"));
    assert!(err(&["agent.q_htn_kappa=0.05"]).contains("kappa >= agent.q_htn_eps"));
    assert!(err(&["physics.dt=0.5"]).contains("dt <= tau"));
    assert!(err(&["world.grid.size=[1, 1, 1]"]).contains("at least 2 way-points"));
}

#[test]
fn too_many_bubbles_for_the_state_index_are_refused() {
    let bubbles: Vec<String> = (0..45)
        .map(|i| format!("{{name = \"b{i}\", position = [{}.0, {}.0, 0.0]}}", i % 10, i / 10))
        .collect();
    let e = err(&[
        "world.grid={origin = [0.0, 0.0, 0.0], size = [10, 10, 1], spacing = 1.0}",
        &format!("world.bubbles=[{}]", bubbles.join(", ")),
        "experiment.start_points=[[0.0, 9.0, 0.0], [1.0, 9.0, 0.0]]",
    ]);
    assert!(e.starts_with("world.bubbles: 45 bubbles"), "{e}");
}

#[test]
fn many_uavs_need_enough_start_points_or_explicit_sets() {
    assert!(err(&["experiment.uavs=7"]).contains("cannot start 7 UAVs"));
    let c = with(&["experiment.uavs=3"]).unwrap();
    assert_eq!(c.start_sets().len(), 6 * 5 * 4);
    let c = with(&["experiment.uavs=1"]).unwrap();
    assert_eq!(c.start_sets().len(), 6);
}

#[test]
fn a_large_world_with_eight_uavs_and_twenty_bubbles_loads() {
    let c = Config::load(
        Some(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../launch_scripts/worlds/large.toml"))),
        &[],
    )
    .unwrap();
    assert_eq!(c.world.grid.size, [10, 10, 3]);
    assert_eq!((c.experiment.uavs, c.world.bubbles.len()), (8, 20));
    assert!(c.start_sets().iter().all(|s| s.len() == 8));
}
