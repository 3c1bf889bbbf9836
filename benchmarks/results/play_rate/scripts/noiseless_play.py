import dataclasses, sys
from pathlib import Path
from tether.play.config import PlayConfig
from tether.sim.config import load_config, LightingConfig
from tether.sim.play import sim_play_loop
scene = load_config()
scene = dataclasses.replace(scene, lighting=LightingConfig(),
    cameras={k: dataclasses.replace(c, read_noise=0.0, gain_jitter=0.0) for k, c in scene.cameras.items()})
cfg = PlayConfig(out=Path(sys.argv[1]), attempts=int(sys.argv[2]) if len(sys.argv) > 2 else 20, seed=7, demos=Path("/work/main/runs/bench/rate2/after_noiseless/play/demos"),
                 planner="symbolic", fallback_planner="symbolic", evaluator="sim", detector="sim")
loop = sim_play_loop(cfg, scene, log=print)
loop.run()
