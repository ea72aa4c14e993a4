"""What a user without an extra sees: one error naming the extra, never a traceback.

Each check runs in a fresh interpreter in which the extra's module is hidden (a
``sys.meta_path`` finder refuses it and its submodules before anything of stlverify is
imported), so it holds whether or not the extra is installed here, and nothing this process
imported already can leak into it.
"""

import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

MODELS = Path(__file__).resolve().parent / "models"

HIDE = """
import importlib.abc, sys

class Hidden(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == {module!r} or name.startswith({module!r} + "."):
            raise ModuleNotFoundError(f"No module named {{name!r}} (hidden)", name=name)
        return None

sys.meta_path.insert(0, Hidden())
"""


def without(module, code):
    """Run `code` in a new interpreter where `module` cannot be imported."""
    script = HIDE.format(module=module) + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, check=False)  # the timeout: a hang guard


def test_the_hiding_works():
    result = without("json", """
        try:
            import json
        except ModuleNotFoundError as error:
            print("hidden:", error.name)
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "hidden: json"


def test_without_stormpy_the_library_names_the_extra():
    result = without("stormpy", f"""
        import json
        from stlverify.errors import StlVerifyError
        from stlverify.mdp.prism import load_jani, load_prism
        from stlverify.storm import check_drn

        messages = []
        for call, path in ((load_prism, {str(MODELS / "grid6x6.prism")!r}),
                           (load_jani, {str(MODELS / "counter.jani")!r}),
                           (check_drn, "x.drn")):
            try:
                call(path) if call is not check_drn else call(path, 'P=? [F "accept"]')
            except StlVerifyError as error:
                messages.append([type(error).__name__, str(error)])
        print(json.dumps(messages))
    """)
    assert result.returncode == 0, result.stderr
    messages = json.loads(result.stdout)
    assert len(messages) == 3, messages
    for _, message in messages[:2]:
        assert "needs Storm: pip install 'stlverify[storm]'" in message
    assert "pip install 'stlverify[storm]'" in messages[2][1]


def test_without_stormpy_the_cli_prints_one_line_and_exits_2():
    result = without("stormpy", f"""
        import sys
        from stlverify.cli import main
        sys.exit(main(["solve", "--prism", {str(MODELS / "grid6x6.prism")!r}, "--spec",
                       "F[0,3] goal > 0.5"]))
    """)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert "stlverify[storm]" in result.stderr


def test_without_stormpy_everything_else_works():
    # the core needs no extra: import the package and solve case study 1
    result = without("stormpy", """
        import stlverify
        from stlverify import GridWorld, Problem
        world = GridWorld(6, 6)
        problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
        print(round(problem.max_probability().probability, 6))
    """)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "0.999887"  # the README's number


def test_without_gymnasium_only_the_environments_are_missing():
    # stlverify.envs imports gymnasium at its top (its docstring says so); every other
    # module of the package imports without it, and without stormpy
    for module in ("gymnasium", "stormpy"):
        result = without(module, """
            import importlib, pkgutil
            import stlverify
            failed = []
            for info in pkgutil.walk_packages(stlverify.__path__, "stlverify."):
                try:
                    importlib.import_module(info.name)
                except ImportError as error:
                    failed.append(f"{info.name}: {error.name}")
            print(" | ".join(failed))
        """)
        assert result.returncode == 0, result.stderr
        absent = module == "gymnasium" or importlib.util.find_spec("gymnasium") is None
        expected = ["stlverify.envs: gymnasium"] if absent else []
        assert result.stdout.strip() == " | ".join(expected), result.stdout
