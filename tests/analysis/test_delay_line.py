"""The one delay line (:class:`fbl.analysis.composition.DelayLine`): out[k] = x[k - d] per member and channel,
with the first value standing in for the missing past; it serves both the delayed torque and the delayed plant."""

from __future__ import annotations

import numpy as np

from fbl.analysis.composition import DelayedPlant, DelayLine, TorqueModifier


def test_each_channel_is_its_own_number_of_ticks_late():
    delay = np.array([[0, 1, 3], [2, 0, 5]])
    line = DelayLine(delay)
    xs = [np.arange(6, dtype=float).reshape(2, 3) + 10 * k for k in range(8)]
    outs = [line.push(x) for x in xs]
    for k, out in enumerate(outs):
        for b in range(2):
            for c in range(3):
                past = xs[max(k - delay[b, c], 0)][b, c]  # before d ticks: the first value
                assert out[b, c] == past


def test_reset_forgets_and_keep_follows_the_members():
    line = DelayLine(np.array([[2], [1]]))
    line.push(np.array([[1.0], [2.0]]))
    line.reset()
    assert np.array_equal(line.push(np.array([[5.0], [6.0]])), [[5.0], [6.0]])  # a fresh constant history
    line.keep(np.array([1]))
    assert line.delay.tolist() == [[1]]
    assert np.array_equal(line.push(np.array([[7.0]])), [[6.0]])  # member 1, one tick late


def test_the_delayed_plant_receives_each_members_commands_its_ticks_late():
    class Recorder:
        """A stand-in plant that keeps the commands it is stepped with."""

        batch_size, sequence = 2, "ZYX"
        vehicle = type("V", (), {"n_rotors": 4})()

        def __init__(self) -> None:
            self.got: list[np.ndarray] = []

        def step(self, w: np.ndarray, dt: float) -> None:
            self.got.append(np.array(w))

    inner = Recorder()
    plant = DelayedPlant(inner, np.array([2, 0]))
    assert plant.ticks.tolist() == [2, 0]
    cmds = [np.full((2, 4), 100.0 + k) for k in range(5)]
    for w in cmds:
        plant.step(w, 1e-3)
    for k, got in enumerate(inner.got):
        assert np.all(got[0] == cmds[max(k - 2, 0)][0]) and np.all(got[1] == cmds[k][1])


def test_the_torque_modifier_keeps_its_delays_per_member_and_channel():
    mod = TorqueModifier("cel", 2, delay=np.array([[0, 1, 2], [3, 0, 0]]))
    assert mod.delay.tolist() == [[0, 1, 2], [3, 0, 0]]
    mod.keep(np.array([1]))
    assert mod.delay.tolist() == [[3, 0, 0]]
