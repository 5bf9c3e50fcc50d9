"""``python -m core build``: PLY with per-face symbol plus the JSON summary, read back; errors exit 2."""

import json
import os
import subprocess
import sys

import numpy as np

from core.__main__ import main
from core.meshio import read_ply
from core.presets import preset_path

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_build_writes_ply_and_summary(tmp_path, capsys):
    out = tmp_path / "house.ply"
    summary = tmp_path / "house.json"
    code = main(["build", preset_path("buildings", "mudbrick_house"), "-o", str(out), "--json", str(summary)])
    assert code == 0
    assert "mudbrick_house" in capsys.readouterr().out
    info = json.loads(summary.read_text())
    mesh = read_ply(str(out))
    assert info["faces"] == mesh.n_faces
    assert info["symbols"] == mesh.symbol_counts()
    assert info["inserts"]["window"] == 3 and info["inserts"]["door"] == 1 and info["inserts"]["tile"] > 1000
    assert set(info["symbols"]) == {"wall", "window", "door", "tile", "ground"}
    assert mesh.points.shape[1] == 3 and np.isfinite(mesh.points).all()


def test_seed_option_changes_the_stochastic_choices(tmp_path):
    runs = []
    for seed in ("3", "3", "11"):
        out, summary = tmp_path / f"c{seed}.ply", tmp_path / f"c{seed}.json"
        assert main(["build", preset_path("buildings", "cga_example"), "-o", str(out), "--json", str(summary),
                     "--seed", seed]) == 0
        runs.append((out.read_bytes(), json.loads(summary.read_text())))
    assert runs[0][0] == runs[1][0]
    assert runs[0][0] != runs[2][0]
    assert runs[0][1]["inserts"]["tile"] == runs[2][1]["inserts"]["tile"]


def test_errors_exit_2_naming_file_key_and_value(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[nodes]]\ntype = "box"\n\n[[nodes]]\ntype = "subdivide_facade"\ninput = "walls"\n')
    code = main(["build", str(bad), "-o", str(tmp_path / "x.ply")])
    err = capsys.readouterr().err
    assert code == 2
    assert str(bad) in err and "nodes[1].input" in err and "'walls'" in err
    assert not (tmp_path / "x.ply").exists()
    code = main(["build", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "x.ply")])
    assert code == 2 and "missing.toml" in capsys.readouterr().err
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder")
    code = main(["build", preset_path("buildings", "shed_house"), "-o", str(blocker / "dir" / "x.ply")])
    err = capsys.readouterr().err
    assert code == 2 and str(blocker / "dir" / "x.ply") in err and "folder" in err


def test_python_dash_m_core_build(tmp_path):
    out = tmp_path / "shed.ply"
    res = subprocess.run([sys.executable, "-m", "core", "build", preset_path("buildings", "shed_house"), "-o",
                          str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert read_ply(str(out)).symbol_counts()["tile"] > 0
    bad = subprocess.run([sys.executable, "-m", "core", "build", str(tmp_path / "none.toml"), "-o", str(out)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "none.toml" in bad.stderr and "Traceback" not in bad.stderr
