"""The bring-up: supervisor, graph description, launch file, stop signal (no ROS graph)."""

from __future__ import annotations

import importlib.util
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from handoff_bringup.errors import BringupError
from handoff_bringup.specs import GraphOptions, graph_specs, parameter_text
from handoff_bringup.supervisor import Supervisor, wait_until
from handoff_ros.graph import (
    EXECUTIVE,
    GRAPH_NODES,
    HANDER,
    HANDOFF_NODES,
    MOTION,
    RECEIVER,
    RECORDER,
    SIM,
    default_graph,
    resolve,
)
from handoff_ros.signals import StopSignal

REPO = Path(__file__).resolve().parents[2]

# A child that prints a line, then on SIGINT appends its name to a file and exits 0.
POLITE = """
import signal, sys, time
name, path = sys.argv[1], sys.argv[2]
def stop(*_):
    open(path, "a").write(name + "\\n")
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
print(f"{name} ready", flush=True)
while True:
    time.sleep(0.05)
"""
# A child that ignores SIGINT and SIGTERM.
STUBBORN = """
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("stubborn ready", flush=True)
while True:
    time.sleep(0.05)
"""


def ready(supervisor: Supervisor, label: str) -> bool:
    return any("ready" in line for line in supervisor.child(label).tail())


def test_children_stop_in_reverse_start_order(tmp_path: Path):
    order = tmp_path / "order.txt"
    supervisor = Supervisor(tmp_path / "logs")
    labels = ["first", "second", "third"]
    for label in labels:
        supervisor.start(label, [sys.executable, "-c", POLITE, label, str(order)])
    assert wait_until(lambda: all(ready(supervisor, x) for x in labels), 30.0)
    exits = supervisor.stop()
    assert order.read_text().split() == ["third", "second", "first"]
    assert [(e.label, e.returncode, e.expected) for e in exits] == [(x, 0, True) for x in labels]
    assert supervisor.dead() == []
    assert (tmp_path / "logs" / "first.log").read_text() == "first ready\n"


def test_stop_escalates_to_sigkill(tmp_path: Path):
    supervisor = Supervisor(tmp_path, stop_timeout=0.5)
    supervisor.start("stubborn", [sys.executable, "-c", STUBBORN])
    assert wait_until(lambda: ready(supervisor, "stubborn"), 30.0)
    (exit_,) = supervisor.stop()
    assert exit_.returncode == -signal.SIGKILL and exit_.expected


def test_a_death_is_reported_once_with_its_last_lines(tmp_path: Path):
    supervisor = Supervisor(tmp_path)
    crash = "print('about to fail'); raise SystemExit(3)"
    supervisor.start("crasher", [sys.executable, "-c", crash])
    supervisor.start("sleeper", [sys.executable, "-c", POLITE, "sleeper", str(tmp_path / "o")])
    assert wait_until(lambda: bool(supervisor.dead()), 30.0)
    (death,) = supervisor.poll()
    assert (death.label, death.returncode, death.expected) == ("crasher", 3, False)
    assert death.last_lines == ("about to fail",)
    assert "crasher died (exit status 3)" in death.describe()
    assert "about to fail" in death.describe()
    assert supervisor.poll() == []  # reported once
    assert supervisor.running() == ["sleeper"]
    supervisor.kill("sleeper")
    assert wait_until(lambda: len(supervisor.dead()) == 2, 30.0)
    (killed,) = supervisor.poll()
    assert killed.returncode == -signal.SIGKILL
    assert "killed by SIGKILL" in killed.describe()
    assert [e.label for e in supervisor.stop()] == ["crasher", "sleeper"]


def test_graph_specs_start_order_and_parameter_files(tmp_path: Path):
    specs = graph_specs(GraphOptions(bag_dir=tmp_path), tmp_path / "bag")
    assert [s.label for s in specs] == [RECORDER, *GRAPH_NODES]
    for spec in specs[1:]:
        assert spec.params_file is not None and spec.params_file.name == f"{spec.package}.yaml"
        assert spec.params_file.is_file()
        command = spec.command(Path("/prefix/lib") / spec.package / spec.executable)
        assert command[:4] == [
            f"/prefix/lib/{spec.package}/{spec.executable}",
            "--ros-args",
            "--params-file",
            str(spec.params_file),
        ]
    recorder = specs[0].command(Path("recorder"))
    assert f"output_dir:={tmp_path}" in recorder and "bag_name:=bag" in recorder


def test_several_receivers_get_namespaces_and_the_hander_their_services(tmp_path: Path):
    options = GraphOptions(
        nodes=(HANDER, RECEIVER),
        receivers=3,
        record=False,
        parameters={HANDER: {"n_hander": "5000"}, f"{RECEIVER}_2": {"seed": "7"}},
    )
    specs = {s.label: s for s in graph_specs(options, None)}
    assert list(specs) == [HANDER, f"{RECEIVER}_1", f"{RECEIVER}_2", f"{RECEIVER}_3"]
    services = [f"/receiver_{i}/evaluate_receiver_grasps" for i in (1, 2, 3)]
    for i, service in enumerate(services, start=1):
        spec = specs[f"{RECEIVER}_{i}"]
        assert spec.services == (service,)
        assert ("-r", f"__ns:=/receiver_{i}") == spec.ros_args[:2]
    assert "seed:=7" in specs[f"{RECEIVER}_2"].ros_args
    assert "seed:=7" not in specs[f"{RECEIVER}_1"].ros_args
    hander = specs[HANDER].ros_args
    relative = [s.removeprefix("/") for s in services]  # in the hander's namespace
    assert f"receiver_services:=[{', '.join(relative)}]" in hander
    assert "n_hander:=5000" in hander


def test_unknown_node_is_refused():
    with pytest.raises(BringupError, match="unknown nodes"):
        graph_specs(GraphOptions(nodes=("teapot_planner",), record=False), None)


def test_default_graph_keeps_the_absolute_names(tmp_path: Path):
    specs = {s.label: s for s in graph_specs(GraphOptions(bag_dir=tmp_path), tmp_path / "bag")}
    assert specs[HANDER].services == ("/plan_handoff",)
    assert specs[HANDER].topics == ("/handoff/ranked_grasps",)
    assert specs[RECEIVER].services == ("/evaluate_receiver_grasps",)
    assert specs[MOTION].services == ("/plan_arm_trajectory",)
    assert specs[MOTION].topics == ("/hander/joint_trajectory", "/receiver/joint_trajectory")
    assert specs[SIM].services == (
        "/reset_scene",
        "/hander/gripper_command",
        "/handoff/sim_monitor",
    )
    assert specs[SIM].topics == ("/hander/joint_states", "/hander/execution_result")
    for spec in specs.values():
        assert spec.namespace == "" and "-r" not in spec.ros_args
        assert not any(a.startswith("topic_regex:=") for a in spec.ros_args)


def test_a_namespace_moves_the_whole_graph(tmp_path: Path):
    options = GraphOptions(namespace="lab1", receivers=2, bag_dir=tmp_path)
    specs = {s.label: s for s in graph_specs(options, tmp_path / "bag")}
    assert specs[HANDER].services == ("/lab1/plan_handoff",)
    assert specs[HANDER].ros_args[:2] == ("-r", "__ns:=/lab1")
    # The hander names its receivers relative to its own namespace.
    relative = "[receiver_1/evaluate_receiver_grasps, receiver_2/evaluate_receiver_grasps]"
    assert f"receiver_services:={relative}" in specs[HANDER].ros_args
    for i in (1, 2):
        spec = specs[f"{RECEIVER}_{i}"]
        assert spec.namespace == f"/lab1/receiver_{i}"
        assert spec.services == (f"/lab1/receiver_{i}/evaluate_receiver_grasps",)
        assert resolve(f"receiver_{i}/evaluate_receiver_grasps", "/lab1") == spec.services[0]
    assert specs[SIM].topics == ("/lab1/hander/joint_states", "/lab1/hander/execution_result")
    recorder = specs[RECORDER]
    assert recorder.namespace == "/lab1" and "topic_regex:=^/lab1/" in recorder.ros_args


def _load_launch_file():
    path = Path(__file__).resolve().parents[2] / "handoff_bringup" / "launch" / "handoff.launch.py"
    spec = importlib.util.spec_from_file_location("handoff_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("namespace", ["", "/lab1"])
def test_launch_file_starts_what_the_bringup_starts(tmp_path: Path, namespace: str):
    """The launch file builds its nodes from handoff_ros.graph (checked without launch_ros)."""
    launch = _load_launch_file()
    config = str(tmp_path / "config")
    options = GraphOptions(
        namespace=namespace, receivers=3, bag_dir=tmp_path, config_dir=Path(REPO / "config")
    )
    specs = graph_specs(options, tmp_path / "bag")
    nodes = launch.node_arguments(str(REPO / "config"), 3, True, str(tmp_path), namespace)
    assert [(n["package"], n["executable"]) for n in nodes] == [
        (s.package, s.executable) for s in specs
    ]
    assert [n["namespace"] or "" for n in nodes] == [s.namespace for s in specs]
    for node, spec in zip(nodes, specs, strict=True):
        files = [p for p in node["parameters"] if isinstance(p, str)]
        assert files == ([str(spec.params_file)] if spec.params_file else [])
        overrides = {k: v for p in node["parameters"] if isinstance(p, dict) for k, v in p.items()}
        for name, value in overrides.items():
            if name != "output_dir":
                assert f"{name}:={parameter_text(value)}" in spec.ros_args
    hander = next(n for n in nodes if n["package"] == HANDER)
    assert hander["parameters"][1]["receiver_services"] == [
        f"receiver_{i}/evaluate_receiver_grasps" for i in (1, 2, 3)
    ]
    assert launch.node_arguments(config, 1, False, "bags")[0]["package"] == HANDER
    if importlib.util.find_spec("launch") is None:
        with pytest.raises(ModuleNotFoundError):
            launch.generate_launch_description()


def test_stop_signal_sets_its_event_and_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with StopSignal() as stop:
        assert not stop.is_set()
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(5.0)
        assert stop.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_interrupting_stop_signal_raises_keyboard_interrupt():
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt), StopSignal(interrupt=True) as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
    assert stop.signum == signal.SIGTERM and stop.is_set()
    assert signal.getsignal(signal.SIGINT) is before


def test_the_handoff_graph_adds_the_executive_which_alone_moves_the_arms():
    planning = {n.label: n for n in default_graph(GRAPH_NODES)}
    handoff = {n.label: n for n in default_graph(HANDOFF_NODES)}
    assert EXECUTIVE not in planning and EXECUTIVE in handoff
    assert handoff[EXECUTIVE].services == ("execute_handoff/_action/send_goal",)
    assert dict(planning[MOTION].parameters).get("follow_ranked_grasps", True) is True
    assert dict(handoff[MOTION].parameters)["follow_ranked_grasps"] is False
    with pytest.raises(ValueError):
        default_graph(("no_such_node",))
