"""The package's layers import only downwards: envs <- rollout <- learning <- runs <- experiment."""

import ast
import subprocess
import sys
from pathlib import Path

import amtc

PACKAGE = Path(amtc.__file__).parent
LAYERS = ["envs", "rollout", "learning", "runs", "experiment"]


def amtc_imports(path: Path) -> set[str]:
    """The amtc modules a file imports, at any depth (imports inside functions count too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("amtc"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names if alias.name.startswith("amtc"))
    return names


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_each_layer_imports_only_itself_and_the_layers_below():
    wrong = []
    for layer in LAYERS:
        allowed = set(LAYERS[: LAYERS.index(layer) + 1])
        for path in sorted((PACKAGE / layer).glob("*.py")):
            for module in amtc_imports(path):
                if module == "amtc" or layer_of(module) not in allowed:
                    wrong.append(f"{path.relative_to(PACKAGE)} imports {module}")
    assert not wrong, "\n".join(wrong)


def test_the_envs_need_no_torch():
    code = ("import sys\nfrom amtc import teacher_student_v0\nimport amtc.envs.goal_reaching\n"
            "import amtc.envs.reachability\nassert 'torch' not in sys.modules\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
