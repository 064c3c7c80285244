//! The `physics` node program: `physics --ros-args -p name:=value ...`
//! (also `perpetua node physics ...`). The node itself is in perpetua-ros.

fn main() -> std::process::ExitCode {
    perpetua::node_main("physics", std::env::args().skip(1).collect())
}
