"""Child processes of the tests: vansdem_util.launch's launcher and environment."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from vansdem_util.launch import ROOT, child_env, mpirun  # noqa: E402,F401
