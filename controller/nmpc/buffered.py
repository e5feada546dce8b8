"""A CasADi function called through buffers of its own (:meth:`casadi.Function.buffer`).

Calling a :class:`casadi.Function` from Python converts every argument to a ``DM`` and every
result back, about 60 us per call on the NMPC's step function even where the function itself
(compiled C) takes a few. :class:`BufferedFunction` binds NumPy arrays to the function's inputs
and outputs once and evaluates in place: the same compiled code on the same numbers (the results
are bit for bit those of the plain call) in about 3 us.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["BufferedFunction"]


class BufferedFunction:
    """``fn`` evaluated through bound NumPy buffers (module docstring).

    Every input and output of ``fn`` must be dense. An input is given as anything NumPy
    broadcasts into its shape read column-major (CasADi's order): a vector, a scalar, or a
    matrix's transpose laid out row by row (``X.T`` for a ``(rows, cols)`` input, ``X`` of shape
    ``(cols, rows)``). Each result is a fresh array (the buffers are overwritten by the next
    call) of the output's shape (column vectors and scalars as 1-D arrays). Not for concurrent
    calls from several threads (one set of buffers); a copy (pickle) binds buffers of its own.

    Raises:
        ValueError: an input or output of ``fn`` is sparse.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._bind()

    def _bind(self) -> None:
        fn = self.fn
        sp_in = [fn.sparsity_in(i) for i in range(fn.n_in())]
        sp_out = [fn.sparsity_out(i) for i in range(fn.n_out())]
        if not all(sp.is_dense() for sp in (*sp_in, *sp_out)):
            raise ValueError(f"{fn.name()}: BufferedFunction needs dense inputs and outputs")
        # inputs laid out column-major: the transpose's shape, row-major
        self._in = [np.zeros((sp.size2(), sp.size1()) if sp.size2() > 1 else sp.size1())
                    for sp in sp_in]
        self._out = [np.zeros((sp.size2(), sp.size1()) if sp.size2() > 1 else sp.size1())
                     for sp in sp_out]
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args: object) -> np.ndarray | tuple[np.ndarray, ...]:
        """The outputs of ``fn`` at ``args`` (one array, or a tuple for several outputs)."""
        for a, v in zip(self._in, args, strict=True):
            a[...] = v
        self._eval()
        out = tuple(o.T.copy() for o in self._out)
        return out[0] if len(out) == 1 else out

    def __getstate__(self) -> dict:
        """Pickled as its function (the buffers are bound again on unpickling)."""
        return {"fn": self.fn}

    def __setstate__(self, state: dict) -> None:
        self.fn = state["fn"]
        self._bind()
