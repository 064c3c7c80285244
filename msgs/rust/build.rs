//! Generates the Rust types of perpetua_msgs, and of the standard ROS 2
//! types the graph uses, from their `.msg`, `.srv` and `.action` files, so
//! that the files under `msgs/` stay the one definition of each message.
//!
//! For each type it writes a serde struct (fields in file order, which is
//! the CDR order), its constants, its ROS and DDS type names, its own
//! definition text and the full ros2msg schema text as rosbag2 writes it
//! (the definition, then each dependency once, depth-first, after a line of
//! 80 `=` and `MSG: pkg/Type`), and its REP 2011 type hash (RIHS01) as
//! rosidl_generator_type_description computes it.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
enum Base {
    Primitive(&'static str),
    /// "pkg/msg/Name"
    Message(String),
}

#[derive(Debug, Clone)]
enum Array {
    None,
    Fixed(usize),
    Sequence,
}

#[derive(Debug, Clone)]
struct Field {
    base: Base,
    array: Array,
    name: String,
    /// The field's type as a type description (REP 2011) gives it:
    /// type_id, capacity, string_capacity.
    described: (u8, u64, u64),
}

#[derive(Debug, Clone)]
struct Constant {
    rust_type: &'static str,
    name: String,
    value: String,
}

#[derive(Debug, Clone)]
struct Definition {
    /// "pkg/kind/Name", e.g. "perpetua_msgs/srv/AddModel_Request".
    full_name: String,
    fields: Vec<Field>,
    constants: Vec<Constant>,
    /// The definition text (comments included) as in its file.
    text: String,
}

fn primitive(t: &str) -> Option<&'static str> {
    Some(match t {
        "bool" => "bool",
        "byte" | "char" | "uint8" => "u8",
        "int8" => "i8",
        "int16" => "i16",
        "uint16" => "u16",
        "int32" => "i32",
        "uint32" => "u32",
        "int64" => "i64",
        "uint64" => "u64",
        "float32" => "f32",
        "float64" => "f64",
        "string" => "String",
        _ => return None,
    })
}

fn strip_comment(line: &str) -> &str {
    let mut in_quote = None;
    for (i, c) in line.char_indices() {
        match (c, in_quote) {
            ('"' | '\'', None) => in_quote = Some(c),
            (q, Some(open)) if q == open => in_quote = None,
            ('#', None) => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse(full_name: &str, text: &str, file: &Path) -> Definition {
    let package = full_name.split('/').next().unwrap();
    let mut fields = Vec::new();
    let mut constants = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = strip_comment(raw).trim();
        if line.is_empty() {
            continue;
        }
        let fail = |why: &str| -> ! { panic!("{}:{}: {why}: {raw}", file.display(), n + 1) };
        let (ty, rest) = line.split_once(char::is_whitespace).unwrap_or_else(|| fail("expected 'type name'"));
        let rest = rest.trim();
        // The type as written, bounds included (`string<=8[<=3]`).
        let written = ty;
        // A bounded string is a string on the wire.
        let ty = match ty.split_once("<=") {
            Some(("string", _)) => "string",
            _ => ty,
        };
        if let Some((name, value)) = rest.split_once('=') {
            let rust_type = primitive(ty).unwrap_or_else(|| fail("constants must be of a primitive type"));
            let mut value = value.trim().to_owned();
            if rust_type == "String" {
                if value.len() >= 2 && (value.starts_with('"') || value.starts_with('\'')) {
                    value = value[1..value.len() - 1].to_owned();
                }
                value = format!("{value:?}");
            } else if rust_type == "bool" {
                value = (value == "true" || value == "True" || value == "1").to_string();
            }
            constants.push(Constant { rust_type, name: name.trim().to_owned(), value });
            continue;
        }
        let name = rest.split_whitespace().next().unwrap().to_owned();
        let described = described_type(written).unwrap_or_else(|| fail("bad bound"));
        let (base, array) = match ty.find('[') {
            None => (ty, Array::None),
            Some(i) => {
                let inner = &ty[i + 1..ty.len() - 1];
                let array = if inner.is_empty() || inner.starts_with("<=") {
                    Array::Sequence
                } else {
                    let n: usize = inner.parse().unwrap_or_else(|_| fail("bad array size"));
                    if n > 32 {
                        fail("fixed arrays longer than 32 are not supported by serde's derive");
                    }
                    Array::Fixed(n)
                };
                (&ty[..i], array)
            }
        };
        let base = match primitive(base) {
            Some(p) => Base::Primitive(p),
            None if base == "Header" => Base::Message("std_msgs/msg/Header".into()),
            None => match base.split_once('/') {
                Some((pkg, name)) => Base::Message(format!("{pkg}/msg/{name}")),
                None => Base::Message(format!("{package}/msg/{base}")),
            },
        };
        fields.push(Field { base, array, name, described });
    }
    Definition { full_name: full_name.to_owned(), fields, constants, text: text.to_owned() }
}

/// A field type's `type_id`, `capacity` and `string_capacity` in
/// type_description_interfaces/msg/FieldType: the value type's id, plus 48
/// for a fixed array, 96 for a bounded and 144 for an unbounded sequence.
/// `char` is uint8 and `byte` an octet, as rosidl_adapter maps them.
/// `None` for a bound that is not a number.
fn described_type(written: &str) -> Option<(u8, u64, u64)> {
    let (element, array) = match written.find('[') {
        None => (written, None),
        Some(i) => (&written[..i], Some(&written[i + 1..written.len() - 1])),
    };
    let number = |s: &str| s.parse::<u64>().ok();
    let (base, string_capacity) = match element.split_once("<=") {
        Some((b, n)) => (b, number(n)?),
        None => (element, 0),
    };
    let id: u8 = match base {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" if string_capacity > 0 => 21,
        "string" => 17,
        "wstring" if string_capacity > 0 => 22,
        "wstring" => 18,
        _ => 1,
    };
    let (offset, capacity) = match array {
        None => (0, 0),
        Some("") => (144, 0),
        Some(b) if b.starts_with("<=") => (96, number(&b[2..])?),
        Some(n) => (48, number(n)?),
    };
    Some((id + offset, capacity, string_capacity))
}

/// One field of a type description: name, type_id, capacity,
/// string_capacity, nested type name.
type DescribedField = (String, u8, u64, u64, String);

fn described(name: &str, id: u8, capacity: u64, nested: &str) -> DescribedField {
    (name.to_owned(), id, capacity, 0, nested.to_owned())
}

/// The type descriptions of every type, with those rosidl makes for each
/// service (the service, its event) and action (the action, its two
/// services, their events, the feedback message), and ServiceEventInfo,
/// which every event holds.
fn type_descriptions(
    defs: &BTreeMap<String, Definition>,
    interfaces: &BTreeMap<(String, &str), Vec<(String, String)>>,
) -> BTreeMap<String, Vec<DescribedField>> {
    let mut map: BTreeMap<String, Vec<DescribedField>> = BTreeMap::new();
    for (name, def) in defs {
        let mut fields: Vec<DescribedField> = def
            .fields
            .iter()
            .map(|f| {
                let nested = match &f.base {
                    Base::Message(m) => m.clone(),
                    Base::Primitive(_) => String::new(),
                };
                (f.name.clone(), f.described.0, f.described.1, f.described.2, nested)
            })
            .collect();
        if fields.is_empty() {
            // rosidl gives an empty structure this one member
            fields.push(described("structure_needs_at_least_one_member", 3, 0, ""));
        }
        map.insert(name.clone(), fields);
    }
    const TIME: &str = "builtin_interfaces/msg/Time";
    const UUID: &str = "unique_identifier_msgs/msg/UUID";
    const EVENT_INFO: &str = "service_msgs/msg/ServiceEventInfo";
    map.insert(
        EVENT_INFO.into(),
        vec![
            described("event_type", 3, 0, ""),
            described("stamp", 1, 0, TIME),
            described("client_gid", 51, 16, ""),
            described("sequence_number", 8, 0, ""),
        ],
    );
    let service = |map: &mut BTreeMap<String, Vec<DescribedField>>, s: &str| {
        let (request, response, event) =
            (format!("{s}_Request"), format!("{s}_Response"), format!("{s}_Event"));
        map.insert(
            event.clone(),
            vec![
                described("info", 1, 0, EVENT_INFO),
                described("request", 97, 1, &request),
                described("response", 97, 1, &response),
            ],
        );
        map.insert(
            s.to_owned(),
            vec![
                described("request_message", 1, 0, &request),
                described("response_message", 1, 0, &response),
                described("event_message", 1, 0, &event),
            ],
        );
    };
    for ((package, kind), list) in interfaces {
        for (stem, _) in list {
            let s = format!("{package}/{kind}/{stem}");
            if *kind == "srv" {
                service(&mut map, &s);
                continue;
            }
            let part = |p: &str| format!("{s}_{p}");
            map.insert(
                part("SendGoal_Request"),
                vec![described("goal_id", 1, 0, UUID), described("goal", 1, 0, &part("Goal"))],
            );
            map.insert(
                part("SendGoal_Response"),
                vec![described("accepted", 15, 0, ""), described("stamp", 1, 0, TIME)],
            );
            service(&mut map, &part("SendGoal"));
            map.insert(part("GetResult_Request"), vec![described("goal_id", 1, 0, UUID)]);
            map.insert(
                part("GetResult_Response"),
                vec![described("status", 2, 0, ""), described("result", 1, 0, &part("Result"))],
            );
            service(&mut map, &part("GetResult"));
            map.insert(
                part("FeedbackMessage"),
                vec![described("goal_id", 1, 0, UUID), described("feedback", 1, 0, &part("Feedback"))],
            );
            map.insert(
                s.clone(),
                vec![
                    described("goal", 1, 0, &part("Goal")),
                    described("result", 1, 0, &part("Result")),
                    described("feedback", 1, 0, &part("Feedback")),
                    described("send_goal_service", 1, 0, &part("SendGoal")),
                    described("get_result_service", 1, 0, &part("GetResult")),
                    described("feedback_message", 1, 0, &part("FeedbackMessage")),
                ],
            );
        }
    }
    map
}

/// One type description as Python's `json.dumps(separators=(', ', ': '))`
/// writes it, without default values (they are not hashed).
fn description_json(name: &str, fields: &[DescribedField]) -> String {
    let fields: Vec<String> = fields
        .iter()
        .map(|(n, id, capacity, string_capacity, nested)| {
            format!(
                "{{\"name\": \"{n}\", \"type\": {{\"type_id\": {id}, \"capacity\": {capacity}, \
                 \"string_capacity\": {string_capacity}, \"nested_type_name\": \"{nested}\"}}}}"
            )
        })
        .collect();
    format!("{{\"type_name\": \"{name}\", \"fields\": [{}]}}", fields.join(", "))
}

/// REP 2011's RIHS01 hash of `name`: SHA-256 of its description and those
/// of every type it refers to, directly or not, sorted by name.
fn type_hash(name: &str, map: &BTreeMap<String, Vec<DescribedField>>) -> String {
    use sha2::{Digest, Sha256};
    let mut referenced = std::collections::BTreeSet::new();
    let mut queue = vec![name.to_owned()];
    while let Some(t) = queue.pop() {
        let fields = map.get(&t).unwrap_or_else(|| panic!("no type description of {t}"));
        for (.., nested) in fields {
            if !nested.is_empty() && referenced.insert(nested.clone()) {
                queue.push(nested.clone());
            }
        }
    }
    let references: Vec<String> = referenced.iter().map(|r| description_json(r, &map[r])).collect();
    let json = format!(
        "{{\"type_description\": {}, \"referenced_type_descriptions\": [{}]}}",
        description_json(name, &map[name]),
        references.join(", ")
    );
    let digest = Sha256::digest(json.as_bytes());
    format!("RIHS01_{}", digest.iter().map(|b| format!("{b:02x}")).collect::<String>())
}

/// "pkg/kind/Name" -> "crate::pkg::kind::Name"
fn rust_path(full_name: &str) -> String {
    format!("crate::{}", full_name.replace('/', "::"))
}

/// The spelling in a schema's `MSG:` line: rosbag2 drops the kind.
fn msg_line_name(full_name: &str) -> String {
    let parts: Vec<&str> = full_name.split('/').collect();
    format!("{}/{}", parts[0], parts[2])
}

fn dds_name(full_name: &str) -> String {
    let parts: Vec<&str> = full_name.split('/').collect();
    format!("{}::{}::dds_::{}_", parts[0], parts[1], parts[2])
}

fn collect_dependencies(name: &str, defs: &BTreeMap<String, Definition>, seen: &mut Vec<String>) {
    let def = defs.get(name).unwrap_or_else(|| panic!("unknown type {name}"));
    for f in &def.fields {
        if let Base::Message(dep) = &f.base {
            if !seen.contains(dep) {
                seen.push(dep.clone());
                collect_dependencies(dep, defs, seen);
            }
        }
    }
}

fn with_newline(text: &str) -> String {
    if text.ends_with('\n') {
        text.to_owned()
    } else {
        format!("{text}\n")
    }
}

fn schema(name: &str, defs: &BTreeMap<String, Definition>) -> String {
    let mut deps = Vec::new();
    collect_dependencies(name, defs, &mut deps);
    let mut s = with_newline(&defs[name].text);
    for dep in deps {
        let _ =
            write!(s, "{}\nMSG: {}\n{}", "=".repeat(80), msg_line_name(&dep), with_newline(&defs[&dep].text));
    }
    s
}

fn field_type(f: &Field) -> String {
    let base = match &f.base {
        Base::Primitive(p) => (*p).to_owned(),
        Base::Message(m) => rust_path(m),
    };
    match f.array {
        Array::None => base,
        Array::Fixed(n) => format!("[{base}; {n}]"),
        Array::Sequence => format!("Vec<{base}>"),
    }
}

const KEYWORDS: [&str; 12] =
    ["type", "match", "move", "ref", "self", "struct", "fn", "loop", "use", "mod", "impl", "in"];

fn field_name(name: &str) -> String {
    if KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_owned()
    }
}

fn generate_struct(def: &Definition, defs: &BTreeMap<String, Definition>, hash: &str) -> String {
    let short = def.full_name.rsplit('/').next().unwrap();
    let mut s = String::new();
    let _ = writeln!(s, "/// `{}`, generated from its definition:\n///\n/// ```text", def.full_name);
    for line in def.text.lines() {
        let _ = writeln!(s, "/// {line}");
    }
    let _ = writeln!(s, "/// ```");
    let _ = writeln!(s, "#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]");
    let _ = writeln!(s, "pub struct {short} {{");
    for f in &def.fields {
        let _ =
            writeln!(s, "    #[allow(missing_docs)]\n    pub {}: {},", field_name(&f.name), field_type(f));
    }
    let _ = writeln!(s, "}}\n");
    if !def.constants.is_empty() {
        let _ = writeln!(s, "impl {short} {{");
        for c in &def.constants {
            let ty = if c.rust_type == "String" { "&'static str" } else { c.rust_type };
            let _ = writeln!(s, "    #[allow(missing_docs)]\n    pub const {}: {ty} = {};", c.name, c.value);
        }
        let _ = writeln!(s, "}}\n");
    }
    let _ = writeln!(
        s,
        "impl crate::RosMessage for {short} {{\n    const TYPE_NAME: &'static str = {:?};\n    \
         const DDS_TYPE_NAME: &'static str = {:?};\n    const DEFINITION: &'static str = {:?};\n    \
         const SCHEMA: &'static str = {:?};\n    const TYPE_HASH: &'static str = {hash:?};\n}}\n",
        def.full_name,
        dds_name(&def.full_name),
        def.text,
        schema(&def.full_name, defs)
    );
    let _ = writeln!(s, "#[cfg(feature = \"ros2\")]\nimpl ros2_client::Message for {short} {{}}\n");
    let _ = writeln!(s, "#[cfg(feature = \"samples\")]\nimpl crate::Sample for {short} {{");
    let _ = writeln!(
        s,
        "    fn sample(k: u64) -> Self {{\n        #[allow(unused_imports)]\n        use crate::Sample as _;"
    );
    let _ = writeln!(s, "        Self {{");
    for (i, f) in def.fields.iter().enumerate() {
        let _ = writeln!(
            s,
            "            {}: crate::Sample::sample(k.wrapping_mul(31).wrapping_add({i})),",
            field_name(&f.name)
        );
    }
    let _ = writeln!(s, "        }}\n    }}\n}}\n");
    s
}

/// The marker type of a service or action, tying its parts together.
fn generate_interface(package: &str, kind: &str, stem: &str, text: &str, hash: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "/// The `{package}/{kind}/{stem}` {}, generated from:\n///\n/// ```text",
        if kind == "srv" { "service" } else { "action" }
    );
    for line in text.lines() {
        let _ = writeln!(s, "/// {line}");
    }
    let _ =
        writeln!(s, "/// ```\n#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]\npub struct {stem};\n");
    if kind == "srv" {
        let _ = writeln!(
            s,
            "impl crate::RosService for {stem} {{\n    type Request = {stem}_Request;\n    type Response = {stem}_Response;\n    \
             const PACKAGE: &'static str = {package:?};\n    const NAME: &'static str = {stem:?};\n    \
             const TYPE_HASH: &'static str = {hash:?};\n}}\n"
        );
    } else {
        let _ = writeln!(
            s,
            "impl crate::RosAction for {stem} {{\n    type Goal = {stem}_Goal;\n    type Result = {stem}_Result;\n    \
             type Feedback = {stem}_Feedback;\n    const PACKAGE: &'static str = {package:?};\n    const NAME: &'static str = {stem:?};\n    \
             const TYPE_HASH: &'static str = {hash:?};\n}}\n"
        );
    }
    s
}

fn sections(text: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    for line in text.lines() {
        if line.trim() == "---" {
            out.push(String::new());
        } else {
            let last = out.last_mut().unwrap();
            last.push_str(line);
            last.push('\n');
        }
    }
    out
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    let msgs = root.parent().unwrap().to_path_buf();
    println!("cargo:rerun-if-changed={}", msgs.join("msg").display());
    println!("cargo:rerun-if-changed={}", msgs.join("srv").display());
    println!("cargo:rerun-if-changed={}", msgs.join("action").display());
    println!("cargo:rerun-if-changed={}", root.join("standard").display());

    // (package dir, package name) for perpetua_msgs and each standard package.
    let mut packages = vec![(msgs.clone(), "perpetua_msgs".to_owned())];
    let mut standard: Vec<_> =
        fs::read_dir(root.join("standard")).unwrap().map(|e| e.unwrap().path()).collect();
    standard.sort();
    for dir in standard.into_iter().filter(|p| p.is_dir()) {
        let name = dir.file_name().unwrap().to_str().unwrap().to_owned();
        packages.push((dir, name));
    }

    let mut defs = BTreeMap::new();
    let mut modules: BTreeMap<(String, &str), Vec<String>> = BTreeMap::new();
    // Services and actions by (package, kind): (name, file text).
    let mut interfaces: BTreeMap<(String, &str), Vec<(String, String)>> = BTreeMap::new();
    for (dir, package) in &packages {
        for kind in ["msg", "srv", "action"] {
            let Ok(entries) = fs::read_dir(dir.join(kind)) else { continue };
            let mut files: Vec<_> = entries.map(|e| e.unwrap().path()).collect();
            files.sort();
            for file in files {
                let stem = file.file_stem().unwrap().to_str().unwrap().to_owned();
                let text = fs::read_to_string(&file).unwrap();
                let names: Vec<String> = match kind {
                    "msg" => vec![stem.clone()],
                    "srv" => vec![format!("{stem}_Request"), format!("{stem}_Response")],
                    _ => vec![format!("{stem}_Goal"), format!("{stem}_Result"), format!("{stem}_Feedback")],
                };
                if kind != "msg" {
                    interfaces.entry((package.clone(), kind)).or_default().push((stem.clone(), text.clone()));
                }
                let parts = if kind == "msg" { vec![text] } else { sections(&text) };
                assert_eq!(parts.len(), names.len(), "{}: expected {} sections", file.display(), names.len());
                for (name, part) in names.into_iter().zip(parts) {
                    let full = format!("{package}/{kind}/{name}");
                    defs.insert(full.clone(), parse(&full, &part, &file));
                    modules.entry((package.clone(), kind)).or_default().push(full);
                }
            }
        }
    }

    let descriptions = type_descriptions(&defs, &interfaces);
    let hashes: BTreeMap<&String, String> =
        descriptions.keys().map(|n| (n, type_hash(n, &descriptions))).collect();

    let mut out = String::new();
    let mut by_package: BTreeMap<String, Vec<(&str, &Vec<String>)>> = BTreeMap::new();
    for ((package, kind), names) in &modules {
        by_package.entry(package.clone()).or_default().push((kind, names));
    }
    for (package, kinds) in &by_package {
        let _ = writeln!(out, "/// The `{package}` interface package.\npub mod {package} {{");
        for (kind, names) in kinds {
            let _ = writeln!(
                out,
                "/// `{package}/{kind}` types.\n#[allow(non_camel_case_types)]\npub mod {kind} {{"
            );
            for name in names.iter() {
                out.push_str(&generate_struct(&defs[name], &defs, &hashes[name]));
            }
            for (stem, file_text) in interfaces.get(&(package.clone(), kind)).into_iter().flatten() {
                let hash = &hashes[&format!("{package}/{kind}/{stem}")];
                out.push_str(&generate_interface(package, kind, stem, file_text, hash));
            }
            let _ = writeln!(out, "}}");
        }
        let _ = writeln!(out, "}}");
    }
    // Every type, for tests, recorders and tools that iterate over them.
    let _ = writeln!(out, "/// Calls `$m!(path::Type)` for every generated type.\n#[macro_export]\nmacro_rules! for_each_type {{ ($m:ident) => {{");
    for name in defs.keys() {
        let _ = writeln!(out, "    $m!($crate::{});", name.replace('/', "::"));
    }
    let _ = writeln!(out, "}}; }}");
    let _ =
        writeln!(out, "/// The ROS type names of every generated type.\npub const TYPE_NAMES: &[&str] = &[");
    for name in defs.keys() {
        let _ = writeln!(out, "    {name:?},");
    }
    let _ = writeln!(out, "];");
    let _ = writeln!(
        out,
        "/// The REP 2011 type hash (RIHS01) of every type, the services' and\n/// actions' implicit ones (events, goals' services, feedback messages) too,\n/// by ROS type name.\npub const TYPE_HASHES: &[(&str, &str)] = &["
    );
    for (name, hash) in &hashes {
        let _ = writeln!(out, "    ({name:?}, {hash:?}),");
    }
    let _ = writeln!(out, "];");
    fs::write(PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("generated.rs"), out).unwrap();
}
