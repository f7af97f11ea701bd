"""One period of the simulator's streams, after a pause as in the running driver (issue 14).

jaco_sim_driver publishes both arms' joint states every 10 ms (and the object's pose
every other period) from a thread that sleeps in between. On these VMs code run after
such a pause costs many times what the same code costs run back to back, so this
section times one period's work both ways: the thread's CPU time (`time.thread_time`)
of one period, after a `PAUSE` sleep ("cold") and back to back ("warm"), median of
`PERIODS` periods, for

- `messages`: the messages built and converted by rclpy (`joint_state_msg`,
  `object_pose_msg`, stamps from the node clock): the driver before stop 32;
- `serialized`: `handoff_ros.serialized` streams refilled with new values, stamps from
  `time.time_ns`;
- `restamped`: the same streams restamped only (the driver at rest keeps its snapshot).

Publishers without subscribers (the middleware's share of a send is not in it).
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

from benchmarks.hander import print_yardstick

PAUSE, PERIODS, ARMS = 0.01, 300, 2
NAMES = [f"joint_{i}" for i in range(1, 7)] + [f"finger_{i}" for i in range(1, 7)]


def _periods(work, pause: float) -> float:
    """Median CPU time [us] of `work()` over `PERIODS` calls, each after `pause` [s]."""
    times = []
    for _ in range(PERIODS):
        if pause:
            time.sleep(pause)
        start = time.thread_time()
        work()
        times.append(time.thread_time() - start)
    return 1e6 * statistics.median(times)


def main() -> None:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import JointState

    from handoff_core.sim.robot import JointStateSnapshot
    from handoff_ros import conversions, sim_conversions

    print_yardstick()
    rclpy.init()
    node = rclpy.create_node(f"streams_benchmark_{os.getpid()}")
    try:
        states = [
            node.create_publisher(JointState, f"/streams_benchmark_{os.getpid()}/arm{i}", 10)
            for i in range(ARMS)
        ]
        pose = node.create_publisher(PoseStamped, f"/streams_benchmark_{os.getpid()}/pose", 10)
        rng = np.random.default_rng(0)
        snaps = [JointStateSnapshot(NAMES, *rng.normal(size=(3, len(NAMES)))) for _ in states]
        X_WO = np.eye(4)
        clock = node.get_clock()
        streams = [conversions.joint_state_stream(NAMES) for _ in states]
        pose_stream = sim_conversions.object_pose_stream()

        def messages() -> None:
            stamp = clock.now().to_msg()
            for pub, snap in zip(states, snaps, strict=True):
                pub.publish(conversions.joint_state_msg(snap, stamp))
            pose.publish(sim_conversions.object_pose_msg(X_WO, clock.now().to_msg()))

        def serialized(refill: bool = True) -> None:
            stamp_ns = time.time_ns()
            for pub, snap, stream in zip(states, snaps, streams, strict=True):
                blocks = (snap.positions, snap.velocities, snap.efforts) if refill else None
                pub.publish(stream.fill(stamp_ns, blocks))
            block = (sim_conversions.pose_block(X_WO),) if refill else None
            pose.publish(pose_stream.fill(time.time_ns(), block))

        print(
            f"one period: {ARMS} JointStates of {len(NAMES)} joints and a PoseStamped; thread "
            f"CPU time, median of {PERIODS} periods [us], cold = after a {1e3 * PAUSE:.0f} ms "
            "sleep, warm = back to back"
        )
        print(f"{'':>12} {'cold':>8} {'warm':>8}")
        variants = {
            "messages": messages,
            "serialized": serialized,
            "restamped": lambda: serialized(refill=False),
        }
        for _ in range(2):  # a second round: the spread between rounds
            for name, work in variants.items():
                cold, warm = _periods(work, PAUSE), _periods(work, 0.0)
                print(f"{name:>12} {cold:>8.0f} {warm:>8.0f}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print_yardstick()


if __name__ == "__main__":
    main()
