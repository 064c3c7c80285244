#!/usr/bin/env bash
# The one test command (README): installs what the tests need beyond cargo
# (the independent Python readers, pinned, in .venv), then runs every test
# of the workspace. Safe to run again: the venv is rebuilt only when
# tests/python/requirements.txt changes.
set -euo pipefail
cd "$(dirname "$0")/.."

# ROS 2's own interface tools, from Debian, for the system Python: they
# check msgs/ as colcon's rosidl_generate_interfaces would read it. And
# iproute2, whose `ip netns` makes the multi-host test's hosts.
debian_packages="python3-rosidl rosidl-tools python3-catkin-pkg python3-empy iproute2"
if ! /usr/bin/python3 -c "import rosidl_adapter.msg, rosidl_parser.parser, em, catkin_pkg" 2>/dev/null \
  || ! command -v ip >/dev/null; then
  echo "tests/run.sh: installing $debian_packages"
  if [ "$(id -u)" -eq 0 ]; then sudo=""; else sudo="sudo"; fi
  $sudo apt-get update -qq
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $debian_packages >/dev/null
fi

venv=.venv
stamp=$venv/.requirements
if ! cmp -s tests/python/requirements.txt "$stamp" 2>/dev/null; then
  echo "tests/run.sh: installing the Python test peers into $venv"
  python3 -m venv "$venv" || {
    echo "tests/run.sh: python3 -m venv failed; install Python 3 with venv (Debian: apt-get install python3-venv)" >&2
    exit 1
  }
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/python/requirements.txt
  cp tests/python/requirements.txt "$stamp"
fi
export PERPETUA_PYTHON="$PWD/$venv/bin/python"

# The PettingZoo environment, built from this tree as a user's
# `pip install ./python` builds it (maturin, already in the venv, is the
# build backend; without build isolation pip does not fetch it again).
echo "tests/run.sh: pip install ./python"
PATH="$PWD/$venv/bin:$PATH" "$venv/bin/pip" install --quiet --disable-pip-version-check \
  --no-build-isolation --no-deps --force-reinstall ./python

# Tests run in release: the experiment-level tests simulate hours of
# episodes, which takes seconds optimised and minutes in debug.
cargo test --release --workspace --all-features --all-targets "$@"
cargo test --release --workspace --all-features --doc

# The environment's tests, PettingZoo's own among them; the CLI they
# compare error messages with is the one cargo just built.
PERPETUA_BIN="$PWD/target/release/perpetua" "$venv/bin/python" -m pytest -q python/tests
