//! The ROS 2 command line: `--ros-args` with `-p name:=value`,
//! `--params-file FILE`, `-r from:=to` (including `__ns` and `__node`) and
//! `--log-level`, as rcl parses it, and ROS 2 parameter YAML files.
//! ros2-client parses none of this itself.

use std::path::{Path, PathBuf};

use ros2_client::ParameterValue;
use yaml_rust2::{Yaml, YamlLoader};

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value`, in order (later wins).
    pub params: Vec<(String, ParameterValue)>,
    /// `--params-file FILE`, in order (before `-p`).
    pub params_files: Vec<PathBuf>,
    /// `-r from:=to` other than `__ns` and `__node`.
    pub remaps: Vec<(String, String)>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `-r __node:=name`.
    pub node_name: Option<String>,
    /// `--log-level LEVEL`.
    pub log_level: Option<String>,
    /// Arguments outside `--ros-args ... [--]`.
    pub other: Vec<String>,
}

/// A YAML scalar or flow sequence as ROS 2 reads a parameter value.
pub fn parse_value(text: &str) -> Result<ParameterValue, String> {
    let docs = YamlLoader::load_from_str(text).map_err(|e| format!("'{text}' is not a YAML value: {e}"))?;
    match docs.into_iter().next() {
        None => Ok(ParameterValue::String(String::new())),
        Some(y) => from_yaml(&y).map_err(|e| format!("'{text}': {e}")),
    }
}

fn from_yaml(y: &Yaml) -> Result<ParameterValue, String> {
    Ok(match y {
        Yaml::Boolean(b) => ParameterValue::Boolean(*b),
        Yaml::Integer(i) => ParameterValue::Integer(*i),
        Yaml::Real(r) => ParameterValue::Double(r.parse().map_err(|_| format!("bad number {r}"))?),
        Yaml::String(s) => ParameterValue::String(s.clone()),
        Yaml::Null => ParameterValue::String(String::new()),
        Yaml::Array(items) => {
            let values: Vec<ParameterValue> = items.iter().map(from_yaml).collect::<Result<_, _>>()?;
            array(values)?
        }
        Yaml::Hash(_) => return Err("a map is not a parameter value".into()),
        other => return Err(format!("unsupported YAML value {other:?}")),
    })
}

fn array(values: Vec<ParameterValue>) -> Result<ParameterValue, String> {
    use ParameterValue as P;
    if values.iter().all(|v| matches!(v, P::Boolean(_))) && !values.is_empty() {
        return Ok(P::BooleanArray(values.into_iter().map(|v| matches!(v, P::Boolean(true))).collect()));
    }
    if values.iter().all(|v| matches!(v, P::Integer(_))) && !values.is_empty() {
        return Ok(P::IntegerArray(
            values.into_iter().map(|v| if let P::Integer(i) = v { i } else { 0 }).collect(),
        ));
    }
    if values.iter().all(|v| matches!(v, P::Integer(_) | P::Double(_))) {
        return Ok(P::DoubleArray(
            values
                .into_iter()
                .map(|v| match v {
                    P::Integer(i) => i as f64,
                    P::Double(d) => d,
                    _ => 0.0,
                })
                .collect(),
        ));
    }
    if values.iter().all(|v| matches!(v, P::String(_))) {
        return Ok(P::StringArray(
            values.into_iter().map(|v| if let P::String(s) = v { s } else { String::new() }).collect(),
        ));
    }
    Err("array elements must all be of one type (bool, integer, double or string)".into())
}

fn assignment(flag: &str, text: Option<String>) -> Result<(String, String), String> {
    let text = text.ok_or_else(|| format!("{flag} needs an argument of the form name:=value"))?;
    let (a, b) = text.split_once(":=").ok_or_else(|| format!("{flag} {text}: expected name:=value"))?;
    if a.is_empty() {
        return Err(format!("{flag} {text}: empty name"));
    }
    Ok((a.to_owned(), b.to_owned()))
}

/// Parses a node program's arguments (without the program name).
pub fn parse(args: impl IntoIterator<Item = String>) -> Result<RosArgs, String> {
    let mut out = RosArgs::default();
    let mut args = args.into_iter();
    let mut in_ros = false;
    while let Some(arg) = args.next() {
        if !in_ros {
            if arg == "--ros-args" {
                in_ros = true;
            } else {
                out.other.push(arg);
            }
            continue;
        }
        match arg.as_str() {
            "--" => in_ros = false,
            "--ros-args" => {}
            "-p" | "--param" => {
                let (name, value) = assignment(&arg, args.next())?;
                out.params.push((name.clone(), parse_value(&value).map_err(|e| format!("-p {name}: {e}"))?));
            }
            "-r" | "--remap" => {
                let (from, to) = assignment(&arg, args.next())?;
                // A rule for one node only (node:from:=to) applies to it alone;
                // each program runs one node, so the prefix is dropped.
                let from = from.rsplit_once(':').map_or(from.as_str(), |(_, f)| f).to_owned();
                match from.as_str() {
                    "__ns" => out.namespace = Some(to),
                    "__node" | "__name" => out.node_name = Some(to),
                    _ => out.remaps.push((from, to)),
                }
            }
            "--params-file" => {
                out.params_files.push(args.next().ok_or("--params-file needs a file")?.into());
            }
            "--log-level" => out.log_level = Some(args.next().ok_or("--log-level needs a level")?),
            "--enclave" | "-e" => {
                args.next();
            }
            "--disable-rosout-logs"
            | "--disable-stdout-logs"
            | "--enable-rosout-logs"
            | "--enable-stdout-logs" => {}
            other => {
                return Err(format!(
                    "unknown ROS argument '{other}'; allowed: -p/--param name:=value, -r/--remap from:=to, \
                     --params-file FILE, --log-level LEVEL"
                ))
            }
        }
    }
    Ok(out)
}

/// The parameters a ROS 2 YAML parameter file gives the node `fqn`
/// (`/ns/name`): from its `/**` entry, its `name` entry and its `/ns/name`
/// entry, in file order, nested maps flattened with dots.
pub fn params_file(path: &Path, fqn: &str) -> Result<Vec<(String, ParameterValue)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let docs =
        YamlLoader::load_from_str(&text).map_err(|e| format!("{} is not YAML: {e}", path.display()))?;
    let base = fqn.rsplit('/').next().unwrap_or(fqn);
    let mut out = Vec::new();
    for doc in &docs {
        let Yaml::Hash(nodes) = doc else {
            return Err(format!("{}: expected a map of node names to ros__parameters", path.display()));
        };
        for (key, value) in nodes {
            let key = key.as_str().unwrap_or_default();
            let key_fqn = if key.starts_with('/') { key.to_owned() } else { format!("/{key}") };
            if !(key == "/**" || key == base || key_fqn == fqn || key == "**") {
                continue;
            }
            let params = &value["ros__parameters"];
            if params.is_badvalue() {
                return Err(format!("{}: '{key}' has no ros__parameters", path.display()));
            }
            flatten("", params, &mut out).map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    Ok(out)
}

fn flatten(prefix: &str, y: &Yaml, out: &mut Vec<(String, ParameterValue)>) -> Result<(), String> {
    match y {
        Yaml::Hash(map) => {
            for (k, v) in map {
                let k = match k {
                    Yaml::String(s) => s.clone(),
                    other => format!("{other:?}"),
                };
                let name = if prefix.is_empty() { k } else { format!("{prefix}.{k}") };
                flatten(&name, v, out)?;
            }
            Ok(())
        }
        other => {
            out.push((prefix.to_owned(), from_yaml(other).map_err(|e| format!("parameter {prefix}: {e}"))?));
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ParameterValue as P;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_owned).collect()
    }

    #[test]
    fn parameters_remaps_namespace_and_node_name() {
        let a = parse(args(
            "--verbose --ros-args -p uav_id:=1 -p algorithm:=q_htn -p eps:=0.5 -p on:=true \
             -p starts:=[-2.0,0,2] -r uav_0:=/robot/state -r __ns:=/team -r __node:=brain --log-level debug -- tail",
        ))
        .unwrap();
        assert_eq!(a.other, vec!["--verbose", "tail"]);
        assert_eq!(a.params[0], ("uav_id".into(), P::Integer(1)));
        assert_eq!(a.params[1], ("algorithm".into(), P::String("q_htn".into())));
        assert_eq!(a.params[2], ("eps".into(), P::Double(0.5)));
        assert_eq!(a.params[3], ("on".into(), P::Boolean(true)));
        assert_eq!(a.params[4], ("starts".into(), P::DoubleArray(vec![-2.0, 0.0, 2.0])));
        assert_eq!(a.remaps, vec![("uav_0".into(), "/robot/state".into())]);
        assert_eq!(a.namespace.as_deref(), Some("/team"));
        assert_eq!(a.node_name.as_deref(), Some("brain"));
        assert_eq!(a.log_level.as_deref(), Some("debug"));
    }

    #[test]
    fn bad_arguments_say_what_is_allowed() {
        assert!(parse(args("--ros-args -p uav_id")).unwrap_err().contains("name:=value"));
        assert!(parse(args("--ros-args -x")).unwrap_err().contains("allowed: -p/--param"));
        assert!(parse(args("--ros-args -p")).unwrap_err().contains("needs an argument"));
        assert!(parse(args("--ros-args -p a:=[1,x]")).unwrap_err().contains("one type"));
    }

    #[test]
    fn values_follow_yaml() {
        assert_eq!(parse_value("42").unwrap(), P::Integer(42));
        assert_eq!(parse_value("-1.5e3").unwrap(), P::Double(-1500.0));
        assert_eq!(parse_value("'42'").unwrap(), P::String("42".into()));
        assert_eq!(parse_value("[a, b]").unwrap(), P::StringArray(vec!["a".into(), "b".into()]));
        assert_eq!(parse_value("[1, 2]").unwrap(), P::IntegerArray(vec![1, 2]));
        assert_eq!(parse_value("[]").unwrap(), P::DoubleArray(vec![]));
    }

    #[test]
    fn params_files_select_the_node_and_flatten() {
        let dir = std::env::temp_dir().join(format!("perpetua-params-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("p.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    seed: 3\nuav_controller_0:\n  ros__parameters:\n    algorithm: q\n    \
             nested:\n      depth: 2\nphysics:\n  ros__parameters:\n    real_time_factor: 2.0\n",
        )
        .unwrap();
        let p = params_file(&f, "/uav_controller_0").unwrap();
        assert_eq!(
            p,
            vec![
                ("seed".into(), P::Integer(3)),
                ("algorithm".into(), P::String("q".into())),
                ("nested.depth".into(), P::Integer(2))
            ]
        );
        assert_eq!(params_file(&f, "/physics").unwrap().len(), 2);
        std::fs::write(&f, "physics:\n  other: 1\n").unwrap();
        assert!(params_file(&f, "/physics").unwrap_err().contains("no ros__parameters"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
