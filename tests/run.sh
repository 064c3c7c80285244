#!/usr/bin/env bash
# The one test command (README): installs what the tests need beyond cargo,
# then runs every test of the workspace. Safe to run on a fresh checkout.
set -euo pipefail
cd "$(dirname "$0")/.."

# Tests run in release: the experiment-level tests simulate hours of
# episodes, which takes seconds optimised and minutes in debug.
cargo test --release --workspace --all-targets "$@"
cargo test --release --workspace --doc
