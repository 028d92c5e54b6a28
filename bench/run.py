"""`make bench`: run every bench/*_bench.py in turn (each prints its own figures)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "91")
    only = sys.argv[1:]
    failed = []
    for script in sorted(HERE.glob("*_bench.py")):
        if only and not any(o in script.name for o in only):
            continue
        print(f"== {script.name}", flush=True)
        if subprocess.run([sys.executable, str(script)], env=env, check=False).returncode != 0:
            failed.append(script.name)
    if failed:
        print(f"benchmarks that failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
