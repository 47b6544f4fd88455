"""The README's examples run as written (at the README's own small budgets)."""

import ast
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def _python_block(section: str) -> str:
    text = README.read_text()
    body = text[text.index(f"## {section}"):]
    body = body[: body.index("\n## ", 3)]
    return re.search(r"```python\n(.*?)```", body, re.S).group(1)


@pytest.mark.slow
def test_your_own_plant_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = _python_block("Your own plant").replace("design(cart,", "design(cart, progress=False, jobs=1,")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    run = namespace["run"]
    assert (tmp_path / "runs" / "double_integrator" / "results.json").exists()
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].endswith(f"coverage {run.results.best_proxy.coverage:.1%}")
    assert float(printed[1].split()[1]) == run.results.baseline.evaluation.average_return


def test_reading_results_safely_example_runs(monkeypatch, capsys):
    monkeypatch.chdir(README.parent)
    exec(compile(_python_block("Reading results safely"), "README.md", "exec"), {})
    names, variables = capsys.readouterr().out.strip().split("] ")
    # the parsed string uses exactly the graph's variables (magman: y, v)
    assert ast.literal_eval(names + "]") == sorted(ast.literal_eval(variables)) == ["v", "y"]
