"""Downstream learning: a Diffusion Policy trained on tether's LeRobot v3 datasets.

Modules, one concept each: :mod:`config` (dataclass configs, also the CLI defaults),
:mod:`representation` (world actions/state <-> model vectors), :mod:`normalize` (dataset
statistics), :mod:`cache` (per-frame pixels or frozen embeddings cached beside a dataset),
:mod:`windows` (episode selection and training windows), :mod:`encoders` and
:mod:`efficientnet` (image encoders), :mod:`unet` (the conditional 1-D U-Net), :mod:`policy`
(the diffusion policy and its chunk predictor), :mod:`checkpoint`, :mod:`train`, :mod:`rollout`
(closed-loop execution through any :class:`tether.world.World`) and :mod:`cli`.

Nothing here imports :mod:`tether.sim`: scoring rollouts in simulation lives in
:mod:`tether.sim.learn_eval`.
"""
