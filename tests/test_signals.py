"""Typed signals (:mod:`tensionctl.signals`) and the plant's state layout (:mod:`tensionctl.layout`)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, strategies as st

from tensionctl import NonlinearPlant, signals as sig
from tensionctl.layout import PlantLayout
from tensionctl.signals import Signal, SignalKind, signal

from lines import FILM, NONWOVEN, build

ELEMENT = st.from_regex(r"[A-Za-z][A-Za-z0-9_-]{0,12}", fullmatch=True)


@given(kind=st.sampled_from([k for k in SignalKind if k is not SignalKind.SPEED_REFERENCE]), element=ELEMENT)
def test_a_name_parses_back_to_its_signal(kind, element):
    s = Signal(kind, element)
    assert signal(s.name) == s
    assert s.name.startswith(kind.value + "_") and s.name.endswith(element)


def test_the_constructors_write_the_convention():
    assert (sig.speed("lead"), sig.stretch("s1"), sig.radius("unwind"), sig.tension("s1")) == \
        ("v_lead", "lambda_s1", "R_unwind", "t_s1")
    assert (sig.motor_input("lead"), sig.disturbance("lead"), sig.tension_reference("s1"), sig.SPEED_REFERENCE) == \
        ("u_lead", "d_lead", "r_t_s1", "r_v")
    # an element may itself look like a prefix: the longest prefix wins, the rest is the element
    assert signal("r_t_t_1") == Signal(SignalKind.TENSION_REFERENCE, "t_1")
    assert signal("t_r_v") == Signal(SignalKind.TENSION, "r_v")
    assert signal("r_v") == Signal(SignalKind.SPEED_REFERENCE)
    assert (signal("t_s1").unit, signal("v_a").unit, signal("lambda_s").unit) == ("N", "m/s", "1")


@pytest.mark.parametrize("bad", ["y_s1", "t_", "s1", "", "lambda", "r_t_", "T_s1", "x_", "xdot_"])
def test_a_name_outside_the_convention_is_an_error_that_names_it(bad):
    with pytest.raises(ValueError, match="is not a signal name"):
        signal(bad)


def test_a_signal_knows_whether_it_has_an_element():
    with pytest.raises(ValueError):
        Signal(SignalKind.TENSION)
    with pytest.raises(ValueError):
        Signal(SignalKind.SPEED_REFERENCE, "lead")


@pytest.mark.parametrize("base", [FILM, NONWOVEN], ids=["film", "nonwoven"])
def test_the_layout_places_each_state_where_the_plant_holds_it(base):
    """Independent of the layout: the plant's steady state holds the operating point's speeds
    and stretches and the line's roll radii, so each position the layout gives reads back its
    own element's value."""
    line = build(base)
    plant = NonlinearPlant(line)
    op, lay = plant.operating_point, plant.layout
    assert lay.names == plant.state_names and len(lay) == plant.n_states
    for r in line.rollers:
        assert plant.x0[lay.speed(r.name)] == op.speed[r.name]
    for s in line.spans:
        assert plant.x0[lay.stretch(s.name)] == op.stretch[s.name]
    for r in line.rolls:
        assert plant.x0[lay.radius(r.name)] == r.radius
    assert [r.name for r in line.rolls] == [line.unwind.name, line.rewind.name] == list(lay.elements(SignalKind.RADIUS))
    with pytest.raises(ValueError, match="no state 'R_lead'"):
        lay.radius("lead")  # a driven roller is no roll: it declares no radius


def test_the_layout_is_the_concatenation_of_what_the_components_declare_in_any_order():
    line = build(FILM)
    declared = [s for r in line.rollers for s in r.states] + [s for sp in line.spans for s in sp.states]
    assert sorted(declared, key=str) == sorted(line.layout.signals, key=str)
    shuffled = declared[:]
    random.Random(3).shuffle(shuffled)
    kinds = [s.kind for s in PlantLayout.of(shuffled).signals]
    assert kinds == sorted(kinds, key=[SignalKind.SPEED, SignalKind.STRETCH, SignalKind.RADIUS].index)
    for kind in (SignalKind.SPEED, SignalKind.STRETCH, SignalKind.RADIUS):
        block = line.layout.block(kind)
        assert all(s.kind is kind for s in line.layout.signals[block])
    with pytest.raises(ValueError, match="declared twice"):
        PlantLayout.of(declared + declared[:1])
    with pytest.raises(ValueError, match="not a plant state"):
        PlantLayout.of(declared + [Signal(SignalKind.TENSION, "s1")])
