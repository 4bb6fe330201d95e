"""``python -m swarmrt.run._boot PARENT_PID MODULE ARGS...``: how the launcher starts every child.

Its first statements, before anything else is imported, arm PR_SET_PDEATHSIG (SIGTERM when the parent
dies) and then check that the parent is still the launcher (``PARENT_PID``): if the launcher died between
fork and this line, the child has already been re-parented and the death signal would never come, so it
exits at once (code 75). Only then is ``MODULE`` run as ``__main__`` with ``ARGS`` (``runpy``), so a
launcher killed at any moment of its spawning leaves no orphan behind. ``swarmrt`` and ``swarmrt.run``,
imported by ``-m`` before this file, are empty packages.
"""

import ctypes
import os
import signal
import sys

ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG, Linux
if len(sys.argv) < 3 or not sys.argv[1].isdigit():
    sys.exit("usage: python -m swarmrt.run._boot PARENT_PID MODULE [ARGS...]")
if os.getppid() != int(sys.argv[1]):
    os._exit(75)  # the launcher is already gone

import runpy  # noqa: E402  (after the death signal is armed: that is the point)

_module = sys.argv[2]
sys.argv = [_module, *sys.argv[3:]]
runpy.run_module(_module, run_name="__main__", alter_sys=True)
