//! The `action_server` node program: `action_server --ros-args -p name:=value ...`
//! (also `perpetua node action_server ...`). The node itself is in perpetua-ros.

fn main() -> std::process::ExitCode {
    perpetua::node_main("action_server", std::env::args().skip(1).collect())
}
