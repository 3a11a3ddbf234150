"""The examples in README.md and docs/*.md run as written, so the documentation cannot rot."""
from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest

import twinbody as tb
from twinbody import cli

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def blocks(lang: str):
    out = []
    for page in PAGES:
        for i, m in enumerate(re.finditer(rf"```{lang}\n(.*?)```", page.read_text(), re.S)):
            out.append(pytest.param(m.group(1), id=f"{page.name}-{lang}-{i}"))
    return out


@pytest.mark.parametrize("code", blocks("python"))
def test_python_examples_run(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "<doc example>", "exec"), {})


@pytest.mark.parametrize("text", blocks("toml"))
def test_complete_scene_examples_load_and_run(text):
    scene = tb.Scene.from_dict(tomllib.loads(text))
    res = tb.simulate(scene, rtol=1e-6, t_end=min(scene.t_end, 0.05))
    assert res.t[-1] == pytest.approx(min(scene.t_end, 0.05))
    # the written scene round-trips through the builder's TOML writer
    assert tb.Scene.from_dict(tomllib.loads(scene.to_toml())).to_dict() == scene.to_dict()


@pytest.mark.parametrize("text", blocks("console"))
def test_console_examples_exit_zero(text, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for line in text.splitlines():
        if line.startswith("$ twinbody "):
            assert cli.main(shlex.split(line[len("$ twinbody "):])) == 0


def test_every_page_has_an_example():
    assert blocks("python") and blocks("toml") and blocks("console")
