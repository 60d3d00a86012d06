#!/usr/bin/env python
"""Write a Meshcat replay of the seven-link robot moving between its IK postures.

The motion: standing -> walking posture (double support, step 0.5 m) -> standing, a smooth
cosine blend of the two configurations found by the posture IK, while the base drifts forward
so that the side camera visibly follows. CoM, CoP (here: the CoM's ground projection),
footholds and a short push arrow are drawn as in a simulation replay.

    python scripts/view_robot.py /tmp/replay.html          # then open it in a browser
    python scripts/view_robot.py --live                    # also drive a live Meshcat viewer
"""

from __future__ import annotations

import sys
import time

import numpy as np

from pinwalk import (
    check_out_file,
    check_range,
    check_zmq_url,
    LiveViewer,
    load_robot,
    Parser,
    ReplayFrames,
    script_entry,
    ViewerUnavailable,
    write_replay_html,
)


def posture_blend(duration_s: float, dt_s: float = 1e-3, drift_mps: float = 0.3):
    """(robot, t, q): standing -> walking -> standing over ``duration_s`` [s], base drifting."""
    robot = load_robot()
    t = np.arange(0.0, duration_s + 1e-12, dt_s)
    s = 0.5 - 0.5 * np.cos(2.0 * np.pi * t / duration_s)  # 0 -> 1 -> 0
    q = (1.0 - s)[:, None] * robot.q_standing + s[:, None] * robot.q_walking
    q[:, robot.idx_q["base_x"]] += drift_mps * t
    return robot, t, q


def main(argv: list[str] | None = None) -> int:
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="replay.html", help="output HTML (replay.html)")
    ap.add_argument("--duration", type=float, default=3.0, help="motion length [s] (3)")
    ap.add_argument("--live", action="store_true", help="also play it in a live Meshcat viewer")
    ap.add_argument("--zmq-url", default=None, help="attach to this meshcat-server instead")
    args = ap.parse_args(argv)
    check_range("--duration", args.duration, 0.0, 600.0, lo_open=True, unit="s")
    check_zmq_url(args.zmq_url, args.live, needs="--live")
    check_out_file(args.out, "out")

    robot, t, q = posture_blend(args.duration)
    com = np.array([robot.com(qk)[0] for qk in q])
    push = np.zeros((len(t), 2))
    push[(t > 0.4 * args.duration) & (t < 0.45 * args.duration)] = (150.0, 0.0)
    frames = ReplayFrames.from_robot_log(
        robot, t, q, com=com, cop=com[:, 0], dcm=com[:, 0],
        footsteps_planned=[0.25, 0.25 + 0.3 * args.duration],
        footsteps_taken=[-0.25, 0.25], push_force=push, label="seven-link posture blend")
    print(write_replay_html(args.out, frames))

    if args.live:
        try:
            viewer = LiveViewer(args.zmq_url)
        except ViewerUnavailable as exc:
            print(f"live viewer unavailable: {exc}")
            return 0
        print(f"Meshcat live view: {viewer.url}")
        with viewer:
            for k in range(0, len(t), 33):  # ~30 fps
                viewer.show(frames, k)
                time.sleep(0.033)
            viewer.flush()
    return 0


if __name__ == "__main__":
    sys.exit(script_entry(main))
