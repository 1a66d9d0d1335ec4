"""The closed loops are compiled without numba's reference counting (issue 16): the option is
there on the installed numba, every loop asks for it, a compiled loop holds no reference count,
and on a numba without the option njit asks for the counting instead (the same results, slower)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")  # a dependency; this names the failure if it is missing
from tensionctl import _jit  # noqa: E402


def _loops():
    from tensionctl import _kernels, _kernels_post, _kernels_ss

    return [_kernels.run_pi, _kernels._run_pi_damped, _kernels.run_lqr, _kernels._run_lqr_damped,
            _kernels_ss.run_ss, _kernels_ss._run_ss_damped, _kernels_post.rows_into, _kernels_post.tensions_into,
            _kernels_post.elastodynamic_into]


def test_every_loop_is_compiled_without_reference_counting():
    assert _jit.refcount_off_supported()  # else the loops run counted: 5-11x slower (issue 16)
    for f in _loops():
        assert f.targetoptions.get("_nrt") is False, f.__name__


def test_without_reference_counting_the_machine_code_holds_none():
    """A loop taking a named tuple of arrays into inlined helpers (the post-processing's tensions),
    compiled anew with its options (numba shows no code it loaded from the cache): no reference
    count in it; and with the counting, the same source has them (so the check can see them)."""
    import numba

    from tensionctl import NonlinearPlant
    from tensionctl._kernels_post import tensions_into
    from tensionctl.studies.bench import generated_line

    plant = NonlinearPlant(generated_line(3))
    args = (np.tile(plant.x0[:, None], (1, 4)), 4, plant.kernel_arrays(), np.empty(plant.n_states),
            np.empty((plant.n_spans, 4)))
    sig = tuple(numba.typeof(a) for a in args)

    def llvm(options):
        f = numba.njit(**{k: v for k, v in options.items() if k != "nopython"})(tensions_into.py_func)
        f.compile(sig)
        return f.inspect_llvm(sig)

    off = llvm(tensions_into.targetoptions)
    on = llvm({k: v for k, v in tensions_into.targetoptions.items() if k != "_nrt"})
    assert "define" in off and "NRT_incref" in on and "NRT_decref" in on
    assert "NRT_incref" not in off and "NRT_decref" not in off


def _total(a: np.ndarray) -> float:
    s = 0.0
    for v in a:
        s += v
    return s


def test_without_the_option_njit_keeps_the_counting(monkeypatch):
    assert _jit.njit(_total, refcount=False).targetoptions.get("_nrt") is False
    monkeypatch.setattr(_jit, "refcount_off_supported", lambda: False)
    assert "_nrt" not in _jit.njit(_total, refcount=False).targetoptions  # not compiled here: no cache entry
