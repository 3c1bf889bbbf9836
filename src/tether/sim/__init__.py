"""The simulated play world (MuJoCo): a :class:`tether.world.World` with a privileged truth handle.

Importing this package registers the simulator's privileged components by name, so that
``make_matcher("oracle", truth=...)``, ``make_policy("pose-oracle", ..., truth=...)`` and the
play registries' ``symbolic`` / ``sim`` entries exist. The method itself never imports it.
"""

from tether.sim import register as _register  # noqa: F401
