//! The `uav_controller` node program: `uav_controller --ros-args -p name:=value ...`
//! (also `perpetua node uav_controller ...`). The node itself is in perpetua-ros.

fn main() -> std::process::ExitCode {
    perpetua::node_main("uav_controller", std::env::args().skip(1).collect())
}
