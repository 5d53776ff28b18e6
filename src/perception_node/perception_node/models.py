"""Where the trained weights live, and how they are written with their model card.

Weights ship inside the package (src/perception_node/models, installed to
share/perception_node/models), each with a model card saying what data, seed and command made
it and what it scored, so a number in a report can be traced to a file. Loading prefers the
installed share directory (ament index) and falls back to the source folder, so an un-rebuilt
checkout and an installed workspace both work.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import torch

from perception_node.frames import PerceptionError

PACKAGE = "perception_node"
FILES = {"matching": "matching.pt", "autoencoder": "shape_autoencoder.pt"}
REPO = Path(__file__).resolve().parents[3]
SOURCE_MODELS = Path(__file__).resolve().parents[1] / "models"
DATA_DIR = REPO / "data" / "perception"
WORK_DIR = REPO / "out" / "perception"


def share_models() -> Path | None:
    """share/perception_node/models of the installed package, if there is one."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "models"
    except (ImportError, LookupError, ValueError):
        return None


def find_weights(name: str, folder: str | Path | None = None) -> Path:
    """The weight file of model ``name`` ("matching" or "autoencoder")."""
    if name not in FILES:
        raise ValueError(f"model {name!r} is not one of {sorted(FILES)}")
    candidates = [Path(folder)] if folder else [p for p in (share_models(), SOURCE_MODELS) if p]
    for base in candidates:
        path = base / FILES[name]
        if path.is_file():
            return path
    where = ", ".join(str(c) for c in candidates)
    raise PerceptionError(f"no {name} weights ({FILES[name]}) in {where}: run "
                          f"`python -m perception_node.train_{name}` (or rebuild the workspace)")


def load_state(name: str, folder: str | Path | None = None) -> dict[str, Any]:
    """The saved dictionary (``state_dict``, ``hparams``, ``card``) of a model."""
    path = find_weights(name, folder)
    return torch.load(path, map_location="cpu", weights_only=True)


def command_line() -> str:
    """The command that is running, to write into a model card."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    prog = f"python -m {spec.name}" if spec else Path(sys.argv[0]).name
    return f"{prog} {shlex.join(sys.argv[1:])}".strip()


def save_model(name: str, model: torch.nn.Module, hparams: dict, card: dict,
               folder: str | Path | None = None) -> Path:
    """Write the weights and the model card (JSON and Markdown) next to each other."""
    out = Path(folder or SOURCE_MODELS)
    out.mkdir(parents=True, exist_ok=True)
    card = {"model": name, "file": FILES[name], "created": time.strftime("%Y-%m-%d %H:%M:%S"),
            "parameters": int(sum(p.numel() for p in model.parameters())), **card}
    path = out / FILES[name]
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save({"state_dict": state, "hparams": hparams, "card": card}, path)
    stem = FILES[name].rsplit(".", 1)[0]
    (out / f"{stem}.card.json").write_text(json.dumps(card, indent=2) + "\n")
    (out / f"{stem}.card.md").write_text(_markdown(card))
    return path


def _markdown(card: dict) -> str:
    lines = [f"# Model card: {card['model']} ({card['file']})", ""]
    for key, value in card.items():
        if key in ("model", "file"):
            continue
        if isinstance(value, dict):
            lines.append(f"- **{key}**:")
            lines += [f"  - {k}: {v}" for k, v in value.items()]
        else:
            lines.append(f"- **{key}**: {value}")
    return "\n".join(lines) + "\n"


def save_checkpoint(path: Path, **state: Any) -> None:
    """Atomically write a resumable training checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    return torch.load(path, map_location="cpu", weights_only=False)
