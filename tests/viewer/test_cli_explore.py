"""``motionlatent explore FILE``: a subprocess serves an export on 127.0.0.1."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from motionlatent.export import export_latent_space

pytest.importorskip("dash", reason='needs the viewer extra: pip install ".[viewer]"')

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_explore_serves_an_export_with_its_robot_and_policy(planar_space, tmp_path):
    model, robot = planar_space
    path = tmp_path / "space.pt"
    policy = {"_target_": "motionlatent.dmp.DiscreteDMP", "num_basis": 20}
    export_latent_space(model, path, metadata={
        "urdf": robot.urdf_text, "config": {"policy": policy}, "dt": 0.02,
        "demonstration_names": ["a", "b", "c"]})
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "motionlatent", "explore", str(path),
                             "--port", str(port)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        layout = None
        for _ in range(300):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/_dash-layout",
                                            timeout=2) as response:
                    layout = json.loads(response.read())
                break
            except OSError:
                if proc.poll() is not None:
                    break
                time.sleep(0.2)
        assert layout is not None, proc.communicate(timeout=5)[0] if proc.poll() else "no page"
        text = json.dumps(layout)
        # The demonstrations' names, the heat map and the planar arm's name are on the page.
        assert '"name": "a"' in text and '"type": "heatmap"' in text and "planar3" in text
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_explore_rejects_a_missing_file(tmp_path, capsys):
    from motionlatent.cli.explore import main

    with pytest.raises((FileNotFoundError, OSError, ValueError), match="nothing.pt"):
        main([str(tmp_path / "nothing.pt")])
