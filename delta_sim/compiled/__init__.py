"""The compiled inner loops: numba kernels of the model terms, the fuzzy supervisor, the control
law and the closed loop's per-step checks, with a numpy fallback selected by ENABLED.

One module on purpose: numba's on-disk cache does not notice when a jitted function that a
cached caller uses changes in another module, so every kernel lives in `kernels`.

May import: numpy, numba and `delta_sim._types`; nothing else of delta_sim.
"""

__all__ = ["kernels"]
