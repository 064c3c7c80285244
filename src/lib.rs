//! What the `perpetua` command and the node programs share.

use std::process::ExitCode;

/// Runs a node program and turns its error into a message and exit code 1.
pub fn node_main(name: &str, args: Vec<String>) -> ExitCode {
    perpetua_ros::runtime::exit_on_panic();
    match perpetua_ros::run_node(name, args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {name}: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Makes the child get SIGTERM when this process dies, whatever kills it
/// (SIGKILL included), so that no node outlives its launcher (or the test
/// that started it); the node then leaves the graph as on any SIGTERM.
pub fn die_with_parent(cmd: &mut std::process::Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: prctl and getppid are async-signal-safe, as a function run
    // between fork and exec must be.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent died before the death signal was armed.
            if libc::getppid() != parent {
                return Err(std::io::Error::other("the parent is gone"));
            }
            Ok(())
        });
    }
}
