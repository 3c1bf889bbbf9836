"""The current code's privileged play on the default scene with camera noise and light drift off.

    python noiseless_play.py OUT [ATTEMPTS] [DEMOS]

Seed 7, symbolic planner, sim judge and detector: the scene the before-seam code played (v3) had
no camera noise, so this is the like-for-like run of play_rate/ (``after_noiseless``).
"""

import dataclasses
import sys
from pathlib import Path

from tether.play.config import PlayConfig
from tether.sim.config import LightingConfig, load_config
from tether.sim.play import sim_play_loop

out = Path(sys.argv[1])
attempts = int(sys.argv[2]) if len(sys.argv) > 2 else 20
demos = Path(sys.argv[3]) if len(sys.argv) > 3 else None  # None: record them under OUT/demos
scene = load_config()
scene = dataclasses.replace(
    scene, lighting=LightingConfig(),
    cameras={k: dataclasses.replace(c, read_noise=0.0, gain_jitter=0.0) for k, c in scene.cameras.items()})
cfg = PlayConfig(out=out, attempts=attempts, seed=7, demos=demos, planner="symbolic",
                 fallback_planner="symbolic", evaluator="sim", detector="sim")
loop = sim_play_loop(cfg, scene, log=print)
loop.run()
