//! docs/graph.md's table of topics says what the graph's one table in code
//! (`recorder::graph_topics`, which the recorder, replay and the nodes'
//! message builders use) says: every topic's name, type, durability and
//! depth. A drift between the two fails here.

use perpetua_graph::recorder::graph_topics;

/// The rows of the topics table: (names, type, QoS text).
fn documented_rows() -> Vec<(Vec<String>, String, String)> {
    let docs = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/graph.md"))
        .expect("docs/graph.md");
    let section = docs.split("## Messages").next().expect("the graph section");
    section
        .lines()
        .filter(|l| l.starts_with("| `/"))
        .map(|l| {
            let cols: Vec<&str> = l.trim_matches('|').split(" | ").map(str::trim).collect();
            let names = cols[0].split(", ").map(|n| n.trim_matches('`').to_owned()).collect();
            (names, cols[1].trim_matches('`').to_owned(), cols[3].to_owned())
        })
        .collect()
}

#[test]
fn every_recorded_topic_is_in_the_docs_with_its_type_and_qos() {
    let rows = documented_rows();
    assert!(rows.len() >= 9, "the topics table of docs/graph.md: {rows:?}");
    for spec in graph_topics(2) {
        let generic = spec.name.replace("/uav_0/", "/uav_N/").replace("/uav_1/", "/uav_N/");
        let (names, type_name, qos) = rows
            .iter()
            .find(|(names, _, _)| names.iter().any(|n| *n == spec.name || *n == generic))
            .unwrap_or_else(|| panic!("{} is not in docs/graph.md's table", spec.name));
        assert_eq!(type_name, &spec.type_name, "{}'s type ({names:?})", spec.name);
        let durability = if spec.qos.transient_local { "transient-local" } else { "volatile" };
        assert!(
            qos.starts_with(&format!("reliable, {durability}, depth {}", spec.qos.depth)),
            "{}: the docs say {qos:?}; the code offers reliable, {durability}, depth {}",
            spec.name,
            spec.qos.depth
        );
    }
}
