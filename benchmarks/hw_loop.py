"""The hardware leader loop's own cost per tick, against the fake station.

A `factr` session runs on two DYNAMIXEL leaders (fake buses, driven through the real
dynamixel_sdk) and two xArm followers (fake controllers, each on its own thread), as
`teleguide teleop` will on hardware. Each tick's time is measured with the time spent
inside the fake buses taken out (on hardware that is the wire's), so what is left is the
host's work: the SDK's packet handling, the conversions, gravity compensation and force
feedback, and the session. The loop keeps wall-clock time with the rate keeper, as on
hardware (the followers' threads run while it sleeps). The budget is the 2 ms period.
Beside it, the part of that work the servo-rate precursors take (the session's window of
contact torques and tracking errors, each tick, and its close, each frame), timed inside
the same ticks.

    .venv/bin/python benchmarks/hw_loop.py --ticks 5000
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from teleguide.arms import SIDES
from teleguide.hw.rate import RateKeeper
from teleguide.hw.testing.station import fake_followers, fake_leaders
from teleguide.sim.backend import SimPlatform
from teleguide.teleop.gravity import GravityCompensation
from teleguide.teleop.methods import ForceFeedbackConfig, make_leader_law
from teleguide.teleop.session import Session

BUDGET = 0.002  # s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=5000)
    args = parser.parse_args()
    platform = SimPlatform()  # for the leaders' model (gravity) and the couplings
    lm = platform.leader_model
    dofs = {s: platform.dadr(lm, platform.leader_joints[s]) for s in SIDES}
    gravity = GravityCompensation(platform.gravity_model, dofs)
    leader, buses = fake_leaders()
    followers, _ = fake_followers(leader.faults)
    # Time spent on the (fake) wire and waiting for the next tick, taken out of the work.
    outside = [0.0]

    def timed(inner):
        return _timed(inner, lambda seconds: outside.__setitem__(0, outside[0] + seconds))

    for bus in buses.values():
        bus.write, bus.read = timed(bus.write), timed(bus.read)  # type: ignore[method-assign]
    keeper = RateKeeper(BUDGET)
    leader.connect()
    followers.connect()
    session = Session(
        robot=followers,
        teleop=leader,
        method=make_leader_law("factr", gravity, platform.couplings, ForceFeedbackConfig()),
        couplings=platform.couplings,
        advance=timed(keeper),  # on wall-clock time, as on hardware
    )
    # The precursors' share: the window's update each tick, its close each frame.
    window: list[float] = []
    closes: list[float] = []
    for name, times in (("_watch", window), ("_close_window", closes)):
        setattr(session, name, _timed(getattr(session, name), times.append))
    work = np.zeros(args.ticks)
    try:
        for k in range(args.ticks):
            start, before = time.perf_counter(), outside[0]
            session.tick()
            work[k] = time.perf_counter() - start - (outside[0] - before)
    finally:
        followers.disconnect()
        leader.disconnect()
    p50, p99, worst = *np.quantile(work, [0.5, 0.99]), work.max()
    print(f"{args.ticks} ticks of factr on the fake station, bus and wait excluded")
    ms = [f"{x * 1e3:.3f} ms" for x in (p50, p99, worst)]
    print(f"work per tick: p50 {ms[0]}, p99 {ms[1]}, max {ms[2]}")
    print(f"budget {BUDGET * 1e3:.1f} ms: {'within' if p99 <= BUDGET else 'OVER'}")
    print("rate keeper:", keeper.report().line(BUDGET))
    w50, w99 = np.quantile(window, [0.5, 0.99]) * 1e6
    c50, c99 = np.quantile(closes, [0.5, 0.99]) * 1e6
    share = (np.sum(window) + np.sum(closes)) / work.sum()
    print(f"precursor window per tick: p50 {w50:.1f} us, p99 {w99:.1f} us")
    print(f"precursor close per frame: p50 {c50:.1f} us, p99 {c99:.1f} us ({len(closes)} frames)")
    print(f"precursors' share of the work: {share:.1%}")
    print(f"tick p99 ms: {p99 * 1e3:.3f}")


def _timed(inner, on_time):
    """``inner``, each call's duration (s) handed to ``on_time``."""

    def call(*a):
        start = time.perf_counter()
        try:
            return inner(*a)
        finally:
            on_time(time.perf_counter() - start)

    return call


if __name__ == "__main__":
    main()
