"""Command-line plumbing shared by ``pinwalk`` (:mod:`pinwalk.cli`) and the ``scripts/``.

* :class:`Parser`: argparse whose usage errors are one line and exit status 2;
* :func:`add_walker_args` / :func:`walker_limits`: the thesis walker options (Table 3-1);
* :func:`add_viz_args`: how a walk is viewed (``--viz``, ``--realtime-factor``, ``--fps``,
  ``--zmq-url``);
* :func:`script_entry`: runs a script's ``main``; bad input is one line on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pinwalk.errors import CliError, ModelError, ParameterError
from pinwalk.params import Limits, WalkerParams

__all__ = ["Parser", "add_viz_args", "add_walker_args", "script_entry", "walker_limits"]

#: errors that are the user's (bad input): one line on stderr and exit status 2
USER_ERRORS = (ParameterError, ModelError, CliError)


class Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (exit status 2), like pinwalk's own errors."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def walker_limits(args) -> tuple[WalkerParams, Limits]:
    """The walker and step limits of parsed :func:`add_walker_args` options."""
    return WalkerParams(g=args.g, h=args.h), Limits(L_max=args.L_max, V_max=args.V_max,
                                                     T_0=args.T_0)


def add_walker_args(p: argparse.ArgumentParser) -> None:
    """Options of the thesis walker (Table 3-1 defaults): h, g, L_max, V_max, T_0."""
    g = p.add_argument_group("walker (thesis Table 3-1 defaults)")
    g.add_argument("--h", type=float, default=1.0, help="nominal CoM height h [m] (default 1.0)")
    g.add_argument("--g", type=float, default=9.8, help="gravity g [m/s^2] (default 9.8)")
    g.add_argument("--L-max", dest="L_max", type=float, default=0.75,
                   help="maximum step length L_max [m] (default 0.75)")
    g.add_argument("--V-max", dest="V_max", type=float, default=3.0,
                   help="maximum mean swing-foot speed V_max [m/s] (default 3)")
    g.add_argument("--T0", dest="T_0", type=float, default=0.05,
                   help="swing lift-off + touch-down time T_0 [s] (default 0.05)")


def add_viz_args(p: argparse.ArgumentParser) -> None:
    """Options of how a walk is viewed: the replay file and the live Meshcat view."""
    g = p.add_argument_group("viewing")
    g.add_argument("--viz", default="html", metavar="MODE",
                   help="html (default): write replay.html | live: also draw the walk on a "
                        "Meshcat server while it simulates (one is started, or --zmq-url); "
                        "its URL is printed before the walk starts, a browser may join at any "
                        "time; Ctrl-C stops the walk and keeps the outputs; falls back to html "
                        "if no server can be started | none: no replay")
    g.add_argument("--realtime-factor", dest="realtime_factor", type=float, default=1.0,
                   metavar="F",
                   help="with --viz live: pace the walk at F x real time, 0 < F <= 100 "
                        "(default 1); 0 or inf: as fast as it simulates")
    g.add_argument("--fps", type=float, default=30.0,
                   help="with --viz live: display frames per second of wall time, 1..120 "
                        "(default 30)")
    g.add_argument("--zmq-url", dest="zmq_url", default=None,
                   help="with --viz live: attach to this running meshcat-server "
                        "(e.g. tcp://127.0.0.1:6000) instead of starting one")


def script_entry(main, argv=None, prog: str | None = None) -> int:
    """Run a script's ``main(argv)``: bad input is one line on stderr and exit status 2."""
    prog = prog or Path(sys.argv[0]).name
    try:
        return int(main(argv) or 0)
    except USER_ERRORS as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
