"""Inference-only modules as traced, frozen TorchScript graphs, for the shapes they are called with.

On these CPUs a policy step is dominated by per-layer overhead, not arithmetic: a U-Net evaluation
on a (1, 16, 10) chunk is a hundred-odd small kernels, and eager PyTorch spends as long in Python and
dispatch as in the kernels. :func:`torch.jit.trace` records the kernels once, and
:func:`torch.jit.freeze` inlines the weights and folds batch norm into the preceding convolution,
which takes a U-Net evaluation from 2.1 to 1.2 CPU-ms with the same output bit for bit
(``benchmarks/results/downstream/first_pass/README.md``). ``torch.compile`` was measured too: 83 s of
compilation on these 2 cores and 4.6 CPU-ms per evaluation afterwards, so it is not used. TorchScript is
deprecated in torch 2.13 (it warns; the warning is silenced here): if a later torch cannot trace,
the module itself runs, with one warning, and ``InferenceConfig(freeze=False)`` is the eager path.

A trace is only valid for what it saw: Python branches and sizes computed from shapes (the
encoder's TensorFlow-style padding) are baked in. :class:`FrozenGraph` therefore keys its graphs
by the shapes and dtypes of the call and traces again (or, past ``max_graphs``, runs the module
itself) for anything new, so a call is never answered by a graph traced for other shapes.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor, nn

Signature = tuple[tuple[tuple[int, ...], torch.dtype, torch.device], ...]


class _Method(nn.Module):
    """One method of a module as a module's forward, so that it can be traced on its own."""

    def __init__(self, module: nn.Module, method: str) -> None:
        super().__init__()
        self.inner = module
        self.method = method

    def forward(self, *args: Tensor) -> Tensor:
        return getattr(self.inner, self.method)(*args)


class FrozenGraph:
    """Calls ``module`` (or its ``method``; tensor arguments only) through a frozen trace per
    argument signature."""

    def __init__(self, module: nn.Module, max_graphs: int = 4, method: str = "forward") -> None:
        module.eval()
        self.module = module if method == "forward" else _Method(module, method)
        self.max_graphs = max_graphs
        self.graphs: dict[Signature, torch.jit.ScriptModule | None] = {}  # None: could not trace

    @staticmethod
    def signature(args: tuple[Tensor, ...]) -> Signature:
        return tuple((tuple(a.shape), a.dtype, a.device) for a in args)

    def __call__(self, *args: Tensor) -> Tensor:
        key = self.signature(args)
        if key not in self.graphs:
            if len(self.graphs) >= self.max_graphs:
                return self.module(*args)
            self.graphs[key] = self._trace(args)
        graph = self.graphs[key]
        return self.module(*args) if graph is None else graph(*args)

    def _trace(self, args: tuple[Tensor, ...]) -> torch.jit.ScriptModule | None:
        # trace outside inference mode (its tensors cannot be recorded), without autograd
        with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.simplefilter("ignore", DeprecationWarning)
            try:
                traced = torch.jit.trace(self.module, tuple(a.clone() for a in args), check_trace=False)
                return torch.jit.freeze(traced.eval())
            except Exception as exc:  # any failure to trace falls back to the module
                failure = exc
        inner = self.module.inner if isinstance(self.module, _Method) else self.module
        name = type(inner).__name__
        warnings.warn(f"could not trace {name} ({failure}); running it eagerly",
                      RuntimeWarning, stacklevel=3)
        return None
