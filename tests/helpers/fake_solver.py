"""A stand-in for an external solver, used by the SubprocessEvaluator tests.

Usage: python fake_solver.py MODE [ARGS...]; it runs in its working directory.

Modes:
  sphere INPUT OUTPUT      read the JSON input, write -(sum of x^2) to OUTPUT
  stdout INPUT             print a log, then the objective on the last line
  template INPUT OUTPUT    read "name = value" lines, write the sum of the values
  fail                     write to stderr and exit with code 3
  garbage OUTPUT           write text that is not a number
  nooutput                 exit 0 without writing anything
  sleep SECONDS            sleep, then write 1.0 to output.txt
  grandchild               start a sleeping grandchild, write its pid to grandchild.pid, sleep
  stubborn                 ignore SIGTERM, write stubborn.pid, sleep
  argv OUTPUT ARGS...      write the JSON list ARGS to argv.json and 1.0 to OUTPUT
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    mode, args = sys.argv[1], sys.argv[2:]
    if mode == "sphere":
        data = json.loads(Path(args[0]).read_text())
        Path(args[1]).write_text(f"{-sum(v * v for v in data['x'])!r}\n")
    elif mode == "stdout":
        data = json.loads(Path(args[0]).read_text())
        print("iteration 1 residual 1e-3")
        print("iteration 2 residual 1e-6")
        print(repr(sum(data["x"])))
    elif mode == "template":
        total = 0.0
        for line in Path(args[0]).read_text().splitlines():
            if "=" in line:
                total += float(line.split("=")[1])
        Path(args[1]).write_text(f"{total!r}\n")
    elif mode == "fail":
        sys.stderr.write("reading mesh\nerror: negative cell volume in cell 42\n")
        return 3
    elif mode == "garbage":
        Path(args[0]).write_text("converged: yes\n")
    elif mode == "nooutput":
        pass
    elif mode == "sleep":
        time.sleep(float(args[0]))
        Path("output.txt").write_text("1.0\n")
    elif mode == "grandchild":
        child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
        Path("grandchild.pid").write_text(str(child.pid))
        time.sleep(120)
    elif mode == "stubborn":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        Path("stubborn.pid").write_text(str(os.getpid()))
        time.sleep(120)
    elif mode == "argv":
        Path("argv.json").write_text(json.dumps(args[1:]))
        Path(args[0]).write_text("1.0\n")
    else:
        sys.stderr.write(f"unknown mode {mode}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
