"""model list / model info command functions."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ride_sim.core import model as model_module
from ride_sim.cli import main

ROOT = Path(__file__).resolve().parents[3]


def test_model_list_prints_what_the_assembled_models_say_without_assembling_them(monkeypatch, capsys):
    # the lines as model list printed them when it assembled every model
    expected = [f"{name:30s} {m.n_dof:2d} DOF  {m.description}"
                for name, m in ((n, model_module.load_model(n)) for n in model_module.shipped_models())]

    def refuse(*args, **kwargs):
        raise AssertionError("model list assembled a model")

    monkeypatch.setattr(model_module, "build_model", refuse)
    monkeypatch.setattr(model_module, "load_model", refuse)
    monkeypatch.setattr(model_module.Model, "__post_init__", refuse)
    assert main(["model", "list"]) == 0
    assert capsys.readouterr().out.splitlines() == expected


def test_model_list_imports_neither_numpy_nor_the_assembly():
    # a fresh interpreter (this one has both): numpy alone is half of model list's time
    code = ("import io, sys, contextlib; import ride_sim.cli as cli\n"
            "with contextlib.redirect_stdout(io.StringIO()): cli.main(['model', 'list'])\n"
            "print(sorted({'numpy', 'ride_sim.core.model'} & set(sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"


def test_the_check_above_would_see_the_assembly():
    code = ("import io, sys, contextlib; import ride_sim.cli as cli\n"
            "with contextlib.redirect_stdout(io.StringIO()): cli.main(['model', 'info', 'quarter_car_2dof'])\n"
            "print(sorted({'numpy', 'ride_sim.core.model'} & set(sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "['numpy', 'ride_sim.core.model']"
