"""Issue 11 diagnosis: does the DP fail for lack of image detail or of its head? Variants of the
dp-play row (pineapple-table-bowl, same 6000-step schedule): + the wrist camera ("wrist"), static
cameras at 192x256 ("hires"), the flatten head ("flat"). Run from the repository root as
``runs/downstream/exp/run.py NAME``."""
import json
import sys
from dataclasses import replace
from pathlib import Path

from tether.learn.config import DataConfig, EncoderConfig, PolicyConfig, TrainConfig
from tether.learn.train import train
from tether.sim.learn_eval import evaluate_checkpoint, write_log

name = sys.argv[1]
task = sys.argv[2] if len(sys.argv) > 2 else "pineapple-table-bowl"
data = DataConfig()
if name == "wrist":
    data = replace(data, cameras=("left", "right", "wrist"))
elif name == "hires":
    data = replace(data, image_size=(192, 256))
enc = EncoderConfig(head="flatten") if name == "flat" else EncoderConfig()
out = Path(f"runs/downstream/exp/{task}-{name}")
res = train([Path("runs/bench/v11/play_vision_s0/play")], out, PolicyConfig(task, data, enc),
            replace(TrainConfig(), steps=6000, threads=1, checkpoint_every=250))
print(json.dumps(res.to_dict()), flush=True)
log = out.parent / f"{task}-{name}-eval.json"
if not log.is_file():
    r = evaluate_checkpoint(out, task, trials=20, seed=0,
                            progress=lambda t: print(f"trial {t.trial}: {t.success or t.reason}", flush=True))
    write_log(log, r)
print(json.loads(log.read_text())["successes"], "of 20", flush=True)
