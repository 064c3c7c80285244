//! The planner on Pyhop's own classic domain, simple travel (Nau's
//! `simple_travel_example.py`), which has nothing to do with UAVs.

use super::*;

#[derive(Clone, Debug, PartialEq)]
struct TravelState {
    me_at: &'static str,
    taxi_at: &'static str,
    cash: f64,
    owe: f64,
}

/// Pyhop writes `('travel', 'me', 'home', 'park')`: here the arguments are
/// (from, to) and the traveller is always `me`.
type Args = (&'static str, &'static str);

fn distance(from: &str, to: &str) -> f64 {
    match (from, to) {
        ("home", "park") | ("park", "home") => 8.0,
        ("home", "shop") | ("shop", "home") => 2.0,
        _ => 100.0,
    }
}

fn taxi_rate(dist: f64) -> f64 {
    1.5 + 0.5 * dist
}

fn walk(s: &TravelState, &(from, to): &Args) -> Option<TravelState> {
    (s.me_at == from).then(|| TravelState { me_at: to, ..s.clone() })
}

fn call_taxi(s: &TravelState, &(from, _): &Args) -> Option<TravelState> {
    Some(TravelState { taxi_at: from, ..s.clone() })
}

fn ride_taxi(s: &TravelState, &(from, to): &Args) -> Option<TravelState> {
    (s.taxi_at == from && s.me_at == from).then(|| TravelState {
        me_at: to,
        taxi_at: to,
        owe: taxi_rate(distance(from, to)),
        ..s.clone()
    })
}

fn pay_driver(s: &TravelState, _: &Args) -> Option<TravelState> {
    (s.cash >= s.owe).then(|| TravelState { cash: s.cash - s.owe, owe: 0.0, ..s.clone() })
}

fn ride_bus(s: &TravelState, &(from, to): &Args) -> Option<TravelState> {
    (s.me_at == from && s.cash >= 1.0).then(|| TravelState { me_at: to, cash: s.cash - 1.0, ..s.clone() })
}

fn travel_by_foot(_: &TravelState, &(from, to): &Args) -> Option<Vec<Task<Args>>> {
    (distance(from, to) <= 2.0).then(|| vec![Task::new("walk", (from, to))])
}

fn travel_by_taxi(s: &TravelState, &(from, to): &Args) -> Option<Vec<Task<Args>>> {
    (s.cash >= taxi_rate(distance(from, to))).then(|| {
        vec![
            Task::new("call_taxi", (from, to)),
            Task::new("ride_taxi", (from, to)),
            Task::new("pay_driver", (from, to)),
        ]
    })
}

/// A taxi method that does not look at the cash first: its decomposition
/// only fails at `pay_driver`, three tasks deep, which forces backtracking.
fn travel_by_taxi_optimistic(_: &TravelState, &(from, to): &Args) -> Option<Vec<Task<Args>>> {
    Some(vec![
        Task::new("call_taxi", (from, to)),
        Task::new("ride_taxi", (from, to)),
        Task::new("pay_driver", (from, to)),
    ])
}

fn travel_by_bus(_: &TravelState, &(from, to): &Args) -> Option<Vec<Task<Args>>> {
    Some(vec![Task::new("ride_bus", (from, to))])
}

fn operators(domain: &mut Domain<TravelState, Args>) {
    domain
        .declare_operator("walk", walk)
        .declare_operator("call_taxi", call_taxi)
        .declare_operator("ride_taxi", ride_taxi)
        .declare_operator("pay_driver", pay_driver)
        .declare_operator("ride_bus", ride_bus);
}

fn pyhop_domain() -> Domain<TravelState, Args> {
    let mut domain = Domain::new();
    operators(&mut domain);
    domain
        .declare_methods("travel", &[("travel_by_foot", travel_by_foot), ("travel_by_taxi", travel_by_taxi)]);
    domain
}

fn at_home(cash: f64) -> TravelState {
    TravelState { me_at: "home", taxi_at: "downtown", cash, owe: 0.0 }
}

fn names(plan: &[Task<Args>]) -> Vec<&'static str> {
    plan.iter().map(|t| t.name).collect()
}

#[test]
fn pyhop_travel_example_takes_a_taxi_to_the_park() {
    let plan = pyhop_domain()
        .plan(&at_home(20.0), &[Task::new("travel", ("home", "park"))])
        .unwrap()
        .expect("a plan");
    assert_eq!(names(&plan), ["call_taxi", "ride_taxi", "pay_driver"]);
}

#[test]
fn short_trip_walks_because_the_first_method_applies() {
    let plan = pyhop_domain()
        .plan(&at_home(20.0), &[Task::new("travel", ("home", "shop"))])
        .unwrap()
        .expect("a plan");
    assert_eq!(names(&plan), ["walk"]);
}

#[test]
fn no_applicable_method_is_no_plan() {
    let plan = pyhop_domain().plan(&at_home(3.0), &[Task::new("travel", ("home", "park"))]).unwrap();
    assert_eq!(plan, None);
}

#[test]
fn failure_deep_in_a_decomposition_backtracks_to_the_next_method() {
    let mut domain = Domain::new();
    operators(&mut domain);
    domain.declare_methods(
        "travel",
        &[
            ("travel_by_taxi_optimistic", travel_by_taxi_optimistic),
            ("travel_by_foot", travel_by_foot),
            ("travel_by_bus", travel_by_bus),
        ],
    );
    // 5.0 cash: the taxi costs 5.5, so pay_driver fails after two operators
    // have been applied; the planner must undo them and try the bus.
    let mut lines = Vec::new();
    let plan = domain
        .plan_traced(&at_home(5.0), &[Task::new("travel", ("home", "park"))], Verbosity::Steps, &mut |l| {
            lines.push(l.to_owned())
        })
        .unwrap()
        .expect("a plan");
    assert_eq!(names(&plan), ["ride_bus"]);
    let trace = lines.join("\n");
    assert!(trace.contains("method travel_by_taxi_optimistic"), "{trace}");
    assert!(trace.contains("returns failure"), "{trace}");
    assert!(trace.contains("method travel_by_bus"), "{trace}");
}

#[test]
fn two_tasks_in_sequence_thread_the_state() {
    let plan = pyhop_domain()
        .plan(&at_home(20.0), &[Task::new("travel", ("home", "shop")), Task::new("travel", ("shop", "home"))])
        .unwrap()
        .expect("a plan");
    assert_eq!(names(&plan), ["walk", "walk"]);
    assert_eq!(plan[1].args, ("shop", "home"));
}

#[test]
fn unknown_task_is_an_error() {
    let err = pyhop_domain().plan(&at_home(20.0), &[Task::new("fly", ("home", "park"))]).unwrap_err();
    assert_eq!(err, PlanError::UnknownTask("fly"));
}

#[test]
fn empty_task_list_is_the_empty_plan() {
    let plan = pyhop_domain().plan(&at_home(20.0), &[]).unwrap();
    assert_eq!(plan, Some(vec![]));
}

#[test]
fn verbosity_levels_report_as_pyhop_does() {
    let domain = pyhop_domain();
    let tasks = [Task::new("travel", ("home", "park"))];
    let count = |v: Verbosity| {
        let mut lines = Vec::new();
        domain.plan_traced(&at_home(20.0), &tasks, v, &mut |l| lines.push(l.to_owned())).unwrap();
        lines
    };
    assert!(count(Verbosity::Silent).is_empty());
    let answer = count(Verbosity::Answer);
    assert_eq!(answer.len(), 2);
    assert!(answer[0].starts_with("** pyhop, verbose=1: **"));
    assert!(answer[1].contains("call_taxi"));
    let depths = count(Verbosity::Depths);
    assert!(depths.iter().any(|l| l.starts_with("depth 0 tasks")));
    assert!(!depths.iter().any(|l| l.contains("action")));
    let steps = count(Verbosity::Steps);
    assert!(steps.iter().any(|l| l.starts_with("depth 1 action ('call_taxi'")));
    assert!(steps.iter().any(|l| l.contains("new state")));
    assert!(steps.len() > depths.len());
    assert!(Verbosity::try_from(4).is_err());
}

#[test]
fn redeclaring_replaces() {
    let mut domain = pyhop_domain();
    domain.declare_methods("travel", &[("travel_by_bus", travel_by_bus)]);
    let plan = domain.plan(&at_home(20.0), &[Task::new("travel", ("home", "park"))]).unwrap().unwrap();
    assert_eq!(names(&plan), ["ride_bus"]);
    assert_eq!(domain.operator_names().count(), 5);
}
