"""perpetua for reinforcement-learning researchers: the thesis's perpetual
sparse reward problem (UAVs collecting reward bubbles that reappear a few
seconds after being popped) as PettingZoo environments over perpetua's Rust
core, the engine the experiment runs.

    import perpetua
    env = perpetua.parallel_env(duration_s=60.0)   # or perpetua.env(): AEC
    observations, infos = env.reset(seed=1)

See docs/python-environment.md.
"""

from importlib.metadata import PackageNotFoundError, version

from . import agents
from ._core import check_config, compare, experiment
from .env import PerpetuaAECEnv, PerpetuaParallelEnv, ResetNeeded, env, parallel_env
from .gym import PerpetuaGymEnv, register

register()

try:
    __version__ = version("perpetua")
except PackageNotFoundError:  # imported from a source tree, not installed
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "PerpetuaAECEnv",
    "PerpetuaGymEnv",
    "PerpetuaParallelEnv",
    "ResetNeeded",
    "agents",
    "check_config",
    "compare",
    "env",
    "experiment",
    "parallel_env",
]
