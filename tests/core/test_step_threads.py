"""handoff_core.step_threads: the batch steps take the thread count that ran them faster,
measured on the process's own calls (simulated machines here)."""

from __future__ import annotations

import itertools

from handoff_core import step_threads
from handoff_core.step_threads import SERIAL_PROBES, SPLIT_PROBES, ThreadChoice


class Machine:
    """Calls that take `per_step[threads]` seconds per step."""

    def __init__(self, serial: float, split: float) -> None:
        self.per_step = {1: serial, 2: split}

    def run(self, choice: ThreadChoice, calls: int, steps: int = 16) -> list[int]:
        given = []
        for _ in range(calls):
            n = choice.threads()
            choice.record(n, steps, steps * self.per_step[n])
            given.append(n)
        return given


IDLE = dict(serial=80e-6, split=55e-6)
BUSY = dict(serial=100e-6, split=8e-3)  # the split waits for a thread every step


def test_an_idle_machine_keeps_the_split_but_for_its_probes():
    given = Machine(**IDLE).run(ThreadChoice(2), 140)
    probes = [i for i, n in enumerate(given) if n == 1]
    assert probes[:2] == [1, 2 + SERIAL_PROBES[0]]  # the second call tries one thread
    gaps = [b - a for a, b in itertools.pairwise(probes)]
    assert gaps == sorted(gaps) and max(gaps) <= SERIAL_PROBES[1] + 1
    assert len(probes) == 5  # calls 1, 10, 27, 60, 125


def test_a_busy_machine_steps_serially_but_for_rare_probes():
    machine = Machine(**BUSY)
    choice = ThreadChoice(2)
    given = machine.run(choice, 140)
    assert given[:3] == [2, 1, 1]
    split = [i for i, n in enumerate(given) if n == 2]
    assert split == [0, 2 + SPLIT_PROBES[0], 19 + 2 * SPLIT_PROBES[0], 52 + 4 * SPLIT_PROBES[0]]
    # the next runs of the process share the choice: a split call every 256 at most
    later = machine.run(choice, 1000)
    assert 3 <= later.count(2) <= 6


def test_a_machine_that_frees_up_goes_back_to_the_split():
    machine = Machine(**BUSY)
    choice = ThreadChoice(2)
    machine.run(choice, 12)
    machine.per_step[2] = IDLE["split"]  # the other process finished
    given = machine.run(choice, 40)  # the split's probe at call 18 (the 7th here) sees it
    assert 2 not in given[:6] and given[6:].count(2) == 34 - 2  # but for 2 serial probes


def test_a_machine_that_gets_busy_goes_serial_at_the_next_probe():
    machine = Machine(**IDLE)
    choice = ThreadChoice(2)
    machine.run(choice, 30)  # probes at 1, 10, 27; the next at 60
    machine.per_step[2] = BUSY["split"]
    given = machine.run(choice, 10)
    assert given[:1] == [2] and given[1:] == [1] * 9  # the split, once timed slow, is left


def test_one_thread_allowed_is_always_one():
    choice = ThreadChoice(1)
    assert not choice.active
    assert set(Machine(serial=100e-6, split=1e-6).run(choice, 30)) == {1}


def test_the_process_keeps_one_choice_per_thread_count(monkeypatch):
    monkeypatch.setattr(step_threads, "_CHOICES", {})
    two = step_threads.process_choice(2)
    assert step_threads.process_choice(2) is two and two.active
    assert step_threads.process_choice(1) is not step_threads.process_choice(1)
    assert not step_threads.process_choice(1).active
