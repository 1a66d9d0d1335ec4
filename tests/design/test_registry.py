"""The method registry: every method has one entry, every consumer finds it, and an unknown
method fails by name (never a fall-through to another method)."""

from __future__ import annotations

import pytest

from lines import FILM, build
from tensionctl.design import METHODS, Method, design_controller, method_entry
from tensionctl.design.base import Controller
from tensionctl.design.settings import _BY_METHOD, LQRSettings, MPCSettings, PISettings
from tensionctl.verify.simulate import runs_compiled


def test_every_method_has_one_entry_matching_the_settings_schema():
    assert set(METHODS) == set(Method)
    assert {m.value: e.settings for m, e in METHODS.items()} == _BY_METHOD


@pytest.mark.parametrize("settings", [PISettings(name="c"), LQRSettings(name="c"), MPCSettings(name="c")],
                         ids=lambda s: s.method.value)
def test_settings_and_controller_find_the_same_entry(settings):
    line = build(FILM)
    ctrl = design_controller(settings, line)
    entry = method_entry(settings)
    assert method_entry(ctrl) is entry is method_entry(settings.method.value) is METHODS[settings.method]
    assert isinstance(ctrl, entry.controller)
    assert runs_compiled(ctrl) == (entry.compiled and runs_compiled(ctrl, "compiled"))


def test_unknown_methods_fail_by_name():
    with pytest.raises(KeyError, match="unknown design method 'hinf'; methods: pi, lqr, mpc, statespace"):
        method_entry("hinf")

    class Other(Controller):  # a controller no method builds
        measurement_names = ()

        def _reset_state(self):
            pass

        def step(self, measurements, references, dt=None):
            return None

        def as_statespace(self, discrete=None, radii=None):
            return None

    with pytest.raises(KeyError, match="no design method builds a Other"):
        method_entry(Other.__new__(Other))


def test_every_tuning_knob_is_a_numeric_setting_of_its_method():
    """A method's tuning knobs (its package's TUNING_KNOBS, in the registry) are fields of its
    settings with a number default, so the tuner cannot scale a setting that is not there."""
    for method, entry in METHODS.items():
        if not entry.tuning_knobs:
            continue
        fields = entry.settings.model_fields
        for knob in entry.tuning_knobs:
            assert knob in fields, (method, knob)
            assert isinstance(fields[knob].default, float), (method, knob, fields[knob].default)
    assert METHODS[Method.STATESPACE].tuning_knobs is None and METHODS[Method.PI].tuning_knobs == ()


def test_a_method_is_compiled_exactly_when_its_controller_packs_kernel_arrays():
    """The base Controller's kernel_arrays/restore_kernel_memory raise NotImplementedError: the
    registry's ``compiled`` flag must name exactly the controllers that override both."""
    for method, entry in METHODS.items():
        own = all(getattr(entry.controller, f) is not getattr(Controller, f)
                  for f in ("kernel_arrays", "restore_kernel_memory"))
        assert own == entry.compiled, method
