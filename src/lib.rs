//! What the `perpetua` command and the node programs share.

use std::process::ExitCode;

/// Runs a node program and turns its error into a message and exit code 1.
pub fn node_main(name: &str, args: Vec<String>) -> ExitCode {
    match perpetua_ros::run_node(name, args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {name}: {e:#}");
            ExitCode::FAILURE
        }
    }
}
