"""A seated driver rectified onto the wheel, pedal and floor: ``rectipose demo drive``.

The worked example lives in the package (:mod:`rectipose.demos.drive`, where the
layout, the reference posture and the prediction are documented), so that it
runs after ``pip install rectipose`` as ``rectipose demo drive [--out DIR]
[--method exact|paper] [--no-plot]``. This script is the same command:
``python examples/drive.py [--out DIR] ...``.
"""

import sys

from rectipose.cli import main

if __name__ == "__main__":
    sys.exit(main(["demo", "drive", *sys.argv[1:]]))
