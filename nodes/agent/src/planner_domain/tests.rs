use super::*;

fn grid(nx: u32, ny: u32, nz: u32) -> Grid {
    Grid { origin: [0.0; 3], size: [nx, ny, nz], spacing: 1.0 }
}

type Xyz = (i32, i32, i32);

fn facts(grid: Grid, bubbles: &[Xyz], others: &[(Xyz, Option<Xyz>)]) -> PlanningFacts {
    let cell = |(x, y, z): Xyz| Cell::new(x, y, z);
    PlanningFacts {
        grid,
        bubbles: bubbles.iter().copied().map(cell).collect(),
        available: vec![true; bubbles.len()],
        others: others
            .iter()
            .enumerate()
            .map(|(i, &(w, t))| OtherUav { uav: i + 1, waypoint: cell(w), target: t.map(cell) })
            .collect(),
        horizon: 4,
    }
}

use Move::*;

fn origin() -> Cell {
    Cell::new(0, 0, 0)
}

#[test]
fn forage_goes_to_the_nearest_available_bubble() {
    let f = facts(grid(5, 5, 1), &[(3, 0, 0), (0, 2, 0)], &[]);
    assert_eq!(plan(0, origin(), f), Some(vec![MoveForward, MoveForward]));
}

#[test]
fn equally_near_bubbles_are_chosen_by_index() {
    let f = facts(grid(5, 5, 1), &[(2, 0, 0), (0, 2, 0)], &[]);
    assert_eq!(plan(0, origin(), f), Some(vec![MoveRight, MoveRight]));
    let f = facts(grid(5, 5, 1), &[(0, 2, 0), (2, 0, 0)], &[]);
    assert_eq!(plan(0, origin(), f), Some(vec![MoveForward, MoveForward]));
}

#[test]
fn an_unavailable_bubble_is_not_a_goal() {
    let mut f = facts(grid(5, 5, 1), &[(0, 1, 0), (3, 0, 0)], &[]);
    f.available[0] = false;
    assert_eq!(plan(0, origin(), f), Some(vec![MoveRight, MoveRight, MoveRight]));
}

#[test]
fn the_other_uavs_waypoint_and_target_are_blocked() {
    // The direct first step is the other UAV's way-point.
    let f = facts(grid(5, 5, 1), &[(1, 1, 0)], &[((1, 0, 0), None)]);
    assert_eq!(plan(0, origin(), f), Some(vec![MoveForward, MoveRight]));
    // Now it is the other UAV's move target.
    let f = facts(grid(5, 5, 1), &[(1, 1, 0)], &[((4, 4, 0), Some((1, 0, 0)))]);
    assert_eq!(plan(0, origin(), f), Some(vec![MoveForward, MoveRight]));
}

#[test]
fn a_failed_path_backtracks_to_the_next_first_step() {
    // first_step right reaches (1,0,0), from where both ways on are
    // blocked: find_path fails and the planner must try first_step forward.
    let f = facts(grid(5, 5, 1), &[(2, 2, 0)], &[((2, 0, 0), Some((1, 1, 0)))]);
    let mut trace = Vec::new();
    let p = plan_traced(0, origin(), f, Verbosity::Steps, &mut |l| trace.push(l.to_owned()));
    assert_eq!(p, Some(vec![MoveForward, MoveForward, MoveRight, MoveRight]));
    let trace = trace.join("\n");
    let right = trace.find("method first_step_move_right").expect(&trace);
    let failure = trace[right..].find("returns failure").expect(&trace) + right;
    let forward = trace.find("method first_step_move_forward").expect(&trace);
    assert!(right < failure && failure < forward, "{trace}");
}

#[test]
fn a_path_over_the_horizon_fails_to_repulsion() {
    // Bubble 5 moves away around a blocker: too far for horizon 4, so
    // repulsion moves away from the other UAV (forward increases the
    // distance to (2,0,0) from 2 to 3).
    let mut f = facts(grid(5, 5, 1), &[(4, 1, 0)], &[((2, 0, 0), None)]);
    assert_eq!(plan(0, origin(), f.clone()), Some(vec![MoveForward]));
    f.horizon = 5;
    assert_eq!(plan(0, origin(), f), Some(vec![MoveRight, MoveForward, MoveRight, MoveRight, MoveRight]));
}

#[test]
fn horizon_binds_in_a_larger_world_without_other_uavs() {
    let mut f = facts(grid(10, 1, 1), &[(6, 0, 0)], &[]);
    f.horizon = 6;
    assert_eq!(plan(0, origin(), f.clone()).map(|p| p.len()), Some(6));
    f.horizon = 5;
    // No other UAV to be repelled from: no plan at all.
    assert_eq!(plan(0, origin(), f), None);
}

#[test]
fn no_available_bubble_gives_repulsion() {
    let mut f = facts(grid(3, 3, 2), &[(2, 2, 0)], &[((1, 0, 0), None)]);
    f.available[0] = false;
    // Left and backward leave the grid, right is the other UAV; forward
    // takes the distance from 1 to 2.
    assert_eq!(plan(0, origin(), f), Some(vec![MoveForward]));
}

#[test]
fn nothing_possible_gives_no_plan() {
    let mut f = facts(grid(3, 3, 1), &[(2, 2, 0)], &[]);
    f.available[0] = false;
    assert_eq!(plan(0, origin(), f), None);
    // Boxed in: both neighbours of the corner are blocked.
    let f = facts(grid(3, 3, 1), &[(2, 2, 0)], &[((1, 0, 0), Some((0, 1, 0)))]);
    assert_eq!(plan(0, origin(), f), None);
}

#[test]
fn thesis_world_plans_reach_a_bubble_within_three_moves() {
    let g = Grid { origin: [-2.0, 0.0, 2.0], size: [2, 2, 2], spacing: 1.0 };
    let bubbles = [(0, 0, 0), (1, 1, 0), (1, 0, 1)];
    for me in g.cells() {
        let f = facts(g.clone(), &bubbles, &[]);
        let p = plan(0, me, f).unwrap_or_default();
        assert!(p.len() <= 3, "{me:?}: {p:?}");
    }
}
