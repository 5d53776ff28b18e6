"""The benchmark's sampled tasks: drawn once per scene and trial, kept, and shared by methods.

Trial i of a scene is ``sample_task(scene, N, "test", seed S + i)`` with two achievability
tests: a draw in which a push-only object could not be pushed to its goal even alone among
the constraints (a plate in a bin; ``actor_node.achievability.unpushable``), or for which the
expert's search finds no move sequence at all (``expert_unsolvable``: the shelf task of seed
4 had none, and HetGNN failed it in all 12 runs of it, 2026-12-22 to 24), is re-initialised,
as the paper re-initialises a rearrangement that is not achievable (Sec. V-A; its expert
succeeds in every trial). The tests read the true geometry, as the sampler does; they decide
which tasks are posed, never how one is solved. Such a draw takes up to a minute in the
bins, so each task is drawn once, in parallel, and kept in ``OUT.tasks/`` (a rerun reuses
the files: delete the folder with the episodes log when the sampler or its config changes).
"""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path

from tqdm import tqdm

Item = tuple[str, int, int, dict | None]  # (scene key, trial, seed, task dict or None)


def expert_unsolvable(task) -> str | None:
    """Why the expert's optimal search (full state, the paper's costs) finds no sequence of
    moves that brings every object of ``task`` to its goal (none exists, or none within
    ``planner.max_expansions``, where the expert baseline would find none either), or None
    where it finds one (a fifth of a second for six objects)."""
    from sim_bridge.expert import INF, astar, build_problem

    if astar(build_problem(task).problem).cost < INF:
        return None
    return "expert: no move sequence brings every object to its goal"


def _achievable(task) -> str | None:
    """Why ``task`` is not achievable (the actors' test first, it names the object), or
    None."""
    from actor_node.achievability import unpushable

    return unpushable(task) or expert_unsolvable(task)


def sample_achievable_task(scene: str, n_objects: int, seed: int):
    """The achievable task of a scene, N objects and seed (identical for every caller)."""
    from sim_bridge.sampler import sample_task

    return sample_task(scene, n_objects, "test", seed=seed, accept=_achievable)


def _sample(job: tuple[str, int, str, int, int, str]) -> tuple[str, int, dict | str]:
    """Worker: draw one task and write it to its file; the task dict, or why it failed."""
    from sim_bridge.sampler import SamplingError

    key, trial, scene, n, seed, path = job
    try:
        task = sample_achievable_task(scene, n, seed).to_dict()
    except SamplingError as err:
        return key, trial, str(err)
    tmp = Path(path).with_suffix(".tmp")
    tmp.write_text(json.dumps(task))
    tmp.replace(path)  # atomic: a killed run leaves whole task files or none
    return key, trial, task


def task_file(folder: Path, key: str, trial: int, seed: int) -> Path:
    return folder / f"{key}-{trial:03d}-seed{seed}.json"


def fill_tasks(items: list[Item], scenes: dict[str, tuple[str, int]], folder: Path,
               workers: int) -> list[tuple[str, int, int, dict | str]]:
    """``items`` with every missing task dict drawn (or read from ``folder``); where a draw
    failed (``SamplingError``), its message in the task's place, so that no episode draws
    it again."""
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[tuple[str, int], dict | str | None] = {}
    jobs = []
    for key, trial, seed, task in items:
        path = task_file(folder, key, trial, seed)
        if task is None and path.is_file():
            task = json.loads(path.read_text())
        out[(key, trial)] = task
        if task is None:
            jobs.append((key, trial, *scenes[key], seed, str(path)))
    if jobs:
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for key, trial, task in tqdm(pool.imap_unordered(_sample, jobs), total=len(jobs),
                                         desc="tasks"):
                out[(key, trial)] = task
    return [(k, t, s, out[(k, t)]) for k, t, s, _ in items]


def redraws(items: list[Item], folder: Path) -> dict[str, dict]:
    """Per scene: the draws re-initialised as unachievable, over the tasks of ``items``
    kept in ``folder``, and the objects that made them so."""
    out: dict[str, dict] = {}
    for key, trial, seed, _ in items:
        path = task_file(folder, key, trial, seed)
        if not path.is_file():
            continue
        stats = json.loads(path.read_text()).get("meta", {}).get("sampler", {})
        row = out.setdefault(key, {"tasks": 0, "redraws": 0, "objects": {}})
        row["tasks"] += 1
        row["redraws"] += stats.get("configuration_rejections", {}).get("unachievable", 0)
        for name, n in stats.get("unachievable_objects", {}).items():
            row["objects"][name] = row["objects"].get(name, 0) + n
    return out
