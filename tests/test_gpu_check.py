"""benchmarks/gpu_check.py runs end to end on the CPU at narrow widths (the GPU run is the same code)."""

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow  # the quick tier (-m 'not slow') leaves it out
def test_gpu_check_runs_on_cpu_at_tiny_size(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.getcwd()}
    out = tmp_path / "gpu_check.json"
    proc = subprocess.run([sys.executable, "benchmarks/gpu_check.py", "--tiny", "--device", "cpu", "--layers", "1,2",
                           "--render-size", "32", "--render-steps", "3", "--out", str(out)],
                          env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads(out.read_text())
    assert r["device"] == "cpu" and r["layers"] == [1, 2]
    for name in ("student", "teacher"):
        t = r["train"][name]
        assert t["params"] > 0 and t["step_s"] > 0 and t["peak_gib"] is None and t["plan_gib"] > 0
    assert set(r["latency_ms"]) == {"fastwam", "vid2wam", "teacher+idm"}
    for k, v in r["latency_ms"].items():
        assert v["short"] > 0 and v["long"] > 0 and v["paper_depth"] in (30, 40)
    for variant in ("fastwam", "vid2wam"):
        per = r["batched_ms"][variant]
        assert set(per) == {"1", "2", "4", "8"} and all(v["ms_per_call"] > 0 for v in per.values())
        assert per["1"]["x_vs_one_at_a_time"] == 1.0
    g = r["rendering"]
    assert g["egl"]["steps_per_s"] > 0 and g["cpu"]["steps_per_s"] > 0 and g["cameras"] == 2
    assert "llvmpipe" in g["cpu"]["renderer"]
    if "llvmpipe" in g["egl"]["renderer"]:  # no GPU here: the same renderer twice, frame for frame
        assert g["mae_vs_cpu"] == 0.0
    from importlib import util

    spec = util.spec_from_file_location("gpu_check", "benchmarks/gpu_check.py")
    mod = util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    md = mod.to_markdown(r)
    assert "| teacher+idm |" in md and "| student |" in md and "4894.5" in md
    assert "| vid2wam | 8 |" in md and "Frame MAE, EGL vs CPU" in md
