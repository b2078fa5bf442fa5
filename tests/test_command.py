"""The console command's dispatch (sphysics_rough.command): a case name alone is `run CASE`, a typo
of a subcommand or case is answered with the nearest names instead of being run, and
`--version` answers without loading numpy, pandas, h5py or the Fortran core."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from sphysics_rough import case, command


@pytest.fixture
def ran(monkeypatch):
    """The arguments the case runner (`run`) was called with, or None if it was not."""
    calls = []
    monkeypatch.setattr(case, "main", lambda argv, parser=None: calls.append(list(argv)) or 0)
    return calls


@pytest.mark.parametrize("argv", [["condition8", "--quick"], ["run", "condition8", "--quick"],
                                  ["--list"], ["still_water3d"], ["my/case.toml"], ["case.toml", "--quick"]])
def test_a_case_or_an_option_first_is_run(ran, argv):
    assert command.main(argv) == 0
    assert ran == [argv[1:] if argv[0] == "run" else argv]


@pytest.mark.parametrize("word, nearest", [("swep", "sweep"), ("reprt", "report"), ("exprot", "export"),
                                           ("conditon8", "condition8"), ("stil_water", "still_water")])
def test_a_typo_is_answered_with_the_nearest_names_and_not_run(ran, capsys, word, nearest):
    assert command.main([word, "--quick"]) == 2
    assert ran == []
    err = capsys.readouterr().err
    assert f"did you mean {nearest!r}?" in err and f"{word!r} is neither a subcommand nor a case" in err
    assert "sweep" in err and "condition8" in err   # the allowed names, all of them
    assert err.count("\n") == 1   # one line


def test_a_word_near_nothing_lists_the_subcommands_and_cases(ran, capsys):
    assert command.main(["xyzzy"]) == 2 and ran == []
    err = capsys.readouterr().err
    assert "did you mean" not in err and "the subcommands are run, sweep" in err and "still_water3d" in err


def test_an_existing_case_file_without_the_toml_suffix_is_run(ran, tmp_path, monkeypatch):
    (tmp_path / "mycase").write_text('name = "x"\n')
    monkeypatch.chdir(tmp_path)
    assert command.main(["mycase"]) == 0 and ran == [["mycase"]]


_PROBE = ("import sys, time; t = time.perf_counter(); from sphysics_rough import command; "
          "command.main(['--version']); heavy = ('numpy', 'pandas', 'h5py', 'scipy', 'matplotlib', "
          "'sphysics_rough._fortran', 'sphysics_rough.core'); "
          "print(sorted(m for m in heavy if m in sys.modules))")


def test_version_loads_no_heavy_module():
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.split("\n")[0].startswith("sphysics-rough ") and out.stdout.split("\n")[1] == "[]"


def _best_of(args, n=3) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run(args, capture_output=True, timeout=60, check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def test_version_answers_within_0_3_s_of_a_bare_interpreter():
    """`python -m sphysics_rough --version` against `python -c pass` (the best of three each, so
    that a busy machine does not decide)."""
    bare = _best_of([sys.executable, "-c", "pass"])
    version = _best_of([sys.executable, "-m", "sphysics_rough", "--version"])
    assert version - bare < 0.3, (version, bare)


def test_the_package_names_load_on_first_use():
    code = ("import sys, sphysics_rough as sr; assert 'numpy' not in sys.modules; "
            "print(sr.Simulation.__name__, sr.CaseConfig.__name__, sr.core.io.__name__, 'Simulation' in dir(sr)); "
            "from sphysics_rough import ConfigError, set_num_threads; print(ConfigError.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-500:]
    assert out.stdout.split() == ["Simulation", "CaseConfig", "sphysics_rough.core.io", "True", "ConfigError"]
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        import sphysics_rough
        sphysics_rough.no_such_name


@pytest.mark.parametrize("name", list(command.SUBCOMMANDS))
def test_every_subcommand_has_its_true_usage_line(name, capsys):
    """Through the console command a subcommand's usage says `sphysics-rough NAME`; its module's
    own command line keeps its own (python -m sphysics_rough.case)."""
    with pytest.raises(SystemExit) as exc:
        command.main([name, "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: sphysics-rough {name} ")


def test_a_module_keeps_its_own_usage_line(capsys):
    with pytest.raises(SystemExit) as exc:
        case.main(["--no-such-option"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("usage: python -m sphysics_rough.case ")
    with pytest.raises(SystemExit):
        command.main(["--no-such-option"])   # (an option first is `run`'s)
    assert capsys.readouterr().err.startswith("usage: sphysics-rough run ")


def test_the_parser_tree_holds_every_subcommand_and_its_options():
    tree = command.parser(load="all")
    assert list(tree.subcommands) == list(command.SUBCOMMANDS)
    options = {name: {o for a in sub._actions for o in a.option_strings} for name, sub in tree.subcommands.items()}
    assert {"--set", "--resume", "--until", "--warm-start"} <= options["run"]
    assert {"--set", "--fix", "--members", "--scheduler"} <= options["sweep"]
    assert "--json-schema" in options["describe"] and "--vtk" in options["export"]


def _string_constants(tree):
    """(string, node) of every string constant of a module that is not a docstring."""
    import ast
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docstrings.add(id(first.value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
            yield node.value, node


def test_hints_name_the_console_command_not_module_paths():
    """A message that tells the user what to type says `sphysics-rough ...`; `python -m
    sphysics_rough.X` stays only as a module's own program name (cli.parser's prog) and in docstrings."""
    import ast
    from pathlib import Path
    from sphysics_rough import cli
    pkg = Path(command.__file__).parent
    bad = []
    for path in pkg.rglob("*.py"):
        tree = ast.parse(path.read_text())
        progs = {id(call.args[1]) for call in ast.walk(tree) if isinstance(call, ast.Call)
                 and getattr(call.func, "attr", "") == "parser" and len(call.args) > 1}
        for text, node in _string_constants(tree):
            if "python -m sphysics_rough" in text and id(node) not in progs and "--run-job" not in text:
                bad.append(f"{path.relative_to(pkg)}:{node.lineno}: {text[:80]}")
    assert not bad, bad
    assert cli.command_line("run", "--resume runs/c8") == "sphysics-rough run --resume runs/c8"


def _complete(script: str, words: list[str]) -> list[str]:
    """What bash completes for the command line ``words`` (the last one being typed)."""
    import shlex
    line = " ".join(shlex.quote(w) for w in words)
    probe = (f"{script}\nCOMP_WORDS=({line}); COMP_CWORD={len(words) - 1}; _sphysics_rough; "
             "printf '%s\\n' \"${COMPREPLY[@]}\"")
    out = subprocess.run(["bash", "-c", probe], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


def test_bash_completion_is_valid_bash_and_completes_subcommands_options_cases_and_keys(tmp_path, capsys):
    assert command.main(["completion", "bash"]) == 0
    script = capsys.readouterr().out
    path = tmp_path / "sphysics-rough.bash"
    path.write_text(script)
    check = subprocess.run(["bash", "-n", str(path)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stderr
    assert "complete -o filenames -F _sphysics_rough sphysics-rough" in script
    assert _complete(script, ["sphysics-rough", "swe"]) == ["sweep"]
    assert "condition8" in _complete(script, ["sphysics-rough", "run", "condit"])
    assert _complete(script, ["sphysics-rough", "condition8", "--unt"]) == ["--until"]
    assert _complete(script, ["sphysics-rough", "run", "--dim", ""]) == ["2", "3"]
    assert "bed.drag_cd=" in _complete(script, ["sphysics-rough", "sweep", "condition8", "--set", "bed.dr"])
    assert "--members" in _complete(script, ["sphysics-rough", "sweep", "--mem"])
    assert "geometry.dx" in _complete(script, ["sphysics-rough", "describe", "geometry.d"])
    assert command.main(["completion", "zsh"]) == 0
    assert capsys.readouterr().out.startswith("autoload -U +X bashcompinit && bashcompinit\n")
