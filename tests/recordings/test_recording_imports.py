"""recordings imports nothing else of ours, and not Rerun until an export asks for it."""

from __future__ import annotations

import json
import subprocess
import sys


def test_importing_recordings_loads_no_other_package_of_ours_nor_rerun(subprocess_env):
    code = ("import sys, json, recordings; from recordings import Recording, read_events, recover;"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=subprocess_env, check=True).stdout
    loaded = set(json.loads(out))
    assert "recordings" in loaded
    assert not loaded & {"sim", "agents", "memory", "labconsole", "textual", "rerun"}
