"""`memory` stands alone: importing it loads none of our other packages, nor textual."""

from __future__ import annotations

import json
import subprocess
import sys


def test_importing_memory_loads_no_other_package_of_ours() -> None:
    code = (
        "import json, sys, memory; "
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    loaded = set(json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                           check=True).stdout))
    assert "memory" in loaded
    assert not loaded & {"sim", "agents", "recordings", "labconsole", "textual", "mujoco"}
