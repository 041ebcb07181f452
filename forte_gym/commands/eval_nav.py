"""``forte-gym eval-nav``: the navigation benchmark (the paper's Table I: SR and TTG per scenario).

Runs every (method, scenario, seed) episode and writes a run folder (``runs/eval_nav/NNN``
unless ``--out``):

* ``config.json``: the protocol (scenarios, seed lists, env config, step cap, personal-space
  radius), the resolved configuration of every method, and one record per invocation;
* ``episodes.csv``: one row per episode, appended and flushed as episodes finish (columns
  ``CSV_FIELDS``: outcome, success, TTG, sim time and steps; min distance to a pedestrian and
  to a static obstacle, path length, time in and entries into a pedestrian's personal space,
  collision type; per-stage compute time median, mean and p95 in ms);
* ``trajectories.jsonl``: the robot's path of every episode (for the plots);
* ``summary.json`` and ``table.md``: Table I (SR % with its Wilson 95 % interval and TTG s over
  successes only, per scenario) plus collision / timeout rates, personal-space intrusion and
  compute time per method;
* with ``--plots``: ``plots/paths_<scenario>.png``; with ``--clips``: ``clips/*.gif``; with
  ``--stills``: ``stills/*.png`` (one episode, robot and pedestrian tracks coloured by time).

Protocol: ``--episodes N`` (default 50, the paper's) takes the first N seeds of each
scenario's fixed list (``forte_gym.commands.nav.protocol.PROTOCOL_SEEDS``: seeds 0..49), so
every method meets the same episodes. Methods come from the library's registry
(``policies.registry``: every name ``policies.make_policy`` builds, the baselines' included);
``--list`` prints them.

Resuming: run again with the same ``--out`` and the episodes whose rows exist are skipped; the
rest are appended. Methods, scenarios and episodes may be added; a changed configuration
(env kwargs, step cap, a method's resolved config) is refused with the differences named.

Draws: ``--draws N`` runs the methods N times, draw k with ``ForteConfig.seed`` shifted by k
(the LDM's sampling noise), into ``OUT/draw0`` .. ``OUT/draw{N-1}`` (each a run folder as above;
draw 0 is the run without ``--draws``), and pools them per method in ``OUT/draws.json`` and
``OUT/draws.md`` (:mod:`forte_gym.commands.nav.draws`). One draw of a sampling predictor moved a
60-episode success rate by 12-13 points; ``nav-report`` reads a draws folder as one pooled row.

Backends: ``--backend local`` (``--workers`` processes) or ``--backend ray`` (Ray tasks on a
local instance with ``--workers`` CPUs, or on the cluster at ``--ray-address``); both give
the same rows for the same seeds (only the wall-clock columns differ).

Example::

    forte-gym eval-nav --methods forte-dwa,forte-no-dir,forte-no-tsr,dwa-plain \\
        --episodes 20 --predictor oracle --workers 2 --out runs/eval_nav/oracle --plots
"""
from __future__ import annotations

import argparse
import datetime
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from forte_gym.commands.nav.backends import BACKENDS, make_backend
from forte_gym.commands.nav.episode import CSV_FIELDS, STAGE_KEYS, EpisodeTask, run_episode
from forte_gym.commands.nav.protocol import (
    PAPER_SCENARIOS,
    PROTOCOL_EPISODES,
    PROTOCOL_SEEDS,
    check_envs,
    protocol_seeds,
)
from forte_gym.commands.nav.runfolder import RunFolder, next_run_dir, row_key
from forte_gym.metrics.navigation import PERSONAL_SPACE_RADIUS
from forte_gym.spec import CONTROL_DT
from policies.registry import MethodSpec, available_methods

__all__ = ["CSV_FIELDS", "STAGE_KEYS", "add_arguments", "run", "resolve_methods", "plan_tasks"]

DEFAULT_ENVS = ",".join(PAPER_SCENARIOS)
DEFAULT_METHODS = "forte-dwa,forte-no-dir,forte-no-tsr,dwa-plain"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", default=DEFAULT_METHODS, help="comma-separated method names (see --list)")
    parser.add_argument("--envs", default=DEFAULT_ENVS, help="comma-separated scenario (env) ids")
    parser.add_argument("--episodes", "--seeds", dest="episodes", type=int, default=PROTOCOL_EPISODES,
                        help=f"episodes per (method, scenario): the first N seeds of each scenario's protocol list "
                             f"(default {PROTOCOL_EPISODES}; --seeds is the old name)")
    parser.add_argument("--first-episode", type=int, default=0,
                        help="position in each scenario's protocol list of the first episode (default 0; e.g. 40 with "
                             "--episodes 10 for held-out seeds 40-49)")
    parser.add_argument("--predictor", default=None,
                        help="override the predictor of every method that uses one (e.g. oracle, copy-last, ldm)")
    parser.add_argument("--overrides", default="{}",
                        help='JSON dict of ForteConfig overrides for every FORTE method, e.g. \'{"tsr": {"d_g": 2.0}}\'')
    parser.add_argument("--env-kwargs", default="{}",
                        help='JSON dict of env config overrides, e.g. \'{"ped_speed_range": [0.5, 0.9]}\'')
    parser.add_argument("--max-steps", type=int, default=None, help="cap on env steps per episode (default: the env's)")
    parser.add_argument("--personal-space-radius", type=float, default=PERSONAL_SPACE_RADIUS,
                        help="m, surface to surface: the robot intrudes a pedestrian's personal space closer than this")
    parser.add_argument("--backend", choices=BACKENDS, default="local", help="where episodes run")
    parser.add_argument("--workers", type=int, default=1, help="processes (local) or CPUs of a local Ray instance")
    parser.add_argument("--ray-address", default=None, help="address of a Ray cluster (--backend ray; default: local)")
    parser.add_argument("--torch-threads", type=int, default=1, help="torch threads per worker (forte_gym.threads.set_torch_threads)")
    parser.add_argument("--out", default=None, help="run folder (default: the next runs/eval_nav/NNN); reuse one to resume")
    parser.add_argument("--draws", type=int, default=1,
                        help="N > 1: N draws of the methods' sampling noise (ForteConfig.seed + k) into OUT/draw<k>, "
                             "pooled in OUT/draws.md (forte_gym.commands.nav.draws)")
    parser.add_argument("--plots", action="store_true", help="write plots/paths_<scenario>.png from the run folder")
    parser.add_argument("--clips", default="", help="comma-separated METHOD:ENV:SEED episodes to rerun into clips/*.gif")
    parser.add_argument("--stills", default="", help="comma-separated METHOD:ENV:SEED episodes to rerun into "
                        "stills/*.png (robot and pedestrian tracks, time as colour)")
    parser.add_argument("--still-window", default=None, metavar="START:END",
                        help="stills: draw only seconds START to END of the episode (e.g. 0:8)")
    parser.add_argument("--clip-stride", type=int, default=2, help="keep every k-th frame in clips (played at real time)")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    parser.add_argument("--list", action="store_true", help="print the valid methods and scenarios and exit")


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def resolve_methods(names: list[str]) -> list[MethodSpec]:
    """The registered methods called ``names``; ``SystemExit`` naming the unknown ones and
    listing the valid ones."""
    registry = available_methods()
    unknown = [m for m in names if m not in registry]
    if unknown:
        raise SystemExit(f"unknown method(s) {unknown}; valid methods: {', '.join(sorted(registry))}")
    return [registry[m] for m in names]


def resolve_configs(methods: list[MethodSpec], predictor: str | None,
                    overrides: dict[str, Any]) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """Per method: its ``make`` options and the resolved config of the policy they build (each
    built once here, so a bad override fails before any episode runs)."""
    options, resolved = {}, {}
    for m in methods:
        options[m.name] = m.options(predictor, overrides)
        resolved[m.name] = m.describe(m.make(**options[m.name]), options[m.name])
    return options, json.loads(json.dumps(resolved, default=str))  # as config.json holds it


def build_config(args: argparse.Namespace, methods: list[MethodSpec], envs: list[str],
                 resolved: dict[str, Any], env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """This invocation's config.json content (see :mod:`forte_gym.commands.nav.protocol`)."""
    import forte_gym

    invocation = {"started": datetime.datetime.now().isoformat(timespec="seconds"),
                  "forte_gym_version": forte_gym.__version__, "methods": [m.name for m in methods], "envs": envs,
                  "episodes": args.episodes, "first_episode": args.first_episode, "predictor": args.predictor, "overrides": json.loads(args.overrides),
                  "backend": args.backend, "workers": args.workers, "ray_address": args.ray_address,
                  "torch_threads": args.torch_threads}
    return {"command": "eval-nav", "methods": [m.name for m in methods], "envs": envs,
            "seeds": {e: protocol_seeds(e, args.episodes, args.first_episode) for e in envs}, "env_kwargs": env_kwargs,
            "max_steps": args.max_steps, "personal_space_radius": args.personal_space_radius,
            "resolved": resolved, "invocations": [invocation]}


def plan_tasks(methods: list[MethodSpec], envs: list[str], seeds: dict[str, list[int]],
               options: dict[str, dict[str, Any]], args: argparse.Namespace, env_kwargs: dict[str, Any],
               done: set[tuple[str, str, int]]) -> list[EpisodeTask]:
    """The episodes still to run, seed-major (a run stopped early holds comparable seeds for
    every method), without the (method, env, seed) keys in ``done``."""
    tasks = []
    for i in range(max(len(s) for s in seeds.values())):
        for e in envs:
            if i >= len(seeds[e]):
                continue
            for m in methods:
                t = EpisodeTask(m, options[m.name], e, seeds[e][i], env_kwargs, args.max_steps, args.torch_threads,
                                args.personal_space_radius)
                if t.key not in done:
                    tasks.append(t)
    return tasks


def _run_episodes(folder: RunFolder, tasks: list[EpisodeTask], args: argparse.Namespace,
                  prior_rows: list[dict[str, Any]]) -> None:
    from forte_gym.commands.nav.progress import Progress

    with make_backend(args.backend, args.workers, args.ray_address) as backend, folder.appender() as append:
        progress = Progress(tasks, prior_rows, backend.parallelism, disable=args.no_progress)
        try:
            for result in backend.run(tasks):
                append(result)
                progress.update(result.row)
        finally:
            progress.close()


def _write_report(folder: RunFolder, config: dict[str, Any]) -> str:
    from forte_gym.commands.nav.report import markdown_table, summarize

    registry = available_methods()
    methods, envs = config["methods"], config["envs"]
    summary = summarize(folder.rows(), methods, envs, config["personal_space_radius"])
    summary["run_dir"] = str(folder.path)
    (folder.path / "summary.json").write_text(json.dumps(summary, indent=2))
    table = markdown_table(summary, methods, envs,
                           planners={m: registry[m].local_planner for m in methods if m in registry},
                           descriptions={m: registry[m].description for m in methods if m in registry},
                           seeds=config.get("seeds"))
    (folder.path / "table.md").write_text(table)
    return table


def _write_plots(folder: RunFolder, config: dict[str, Any]) -> list[Path]:
    from forte_gym.commands.nav.plots import plot_paths

    trajectories = list(folder.trajectories().values())
    return [plot_paths(e, trajectories, config["methods"], folder.path / "plots" / f"paths_{e}.png",
                       config["env_kwargs"]) for e in config["envs"]]


def _rerun_episodes(folder: RunFolder, config: dict[str, Any], args: argparse.Namespace, spec: str,
                    make_recorder: Callable[[], Any], write: Callable[[str, str, int, Any, str], Path]) -> list[Path]:
    """Rerun each METHOD:ENV:SEED episode of ``spec`` with ``make_recorder()`` as its frame
    callback, with the folder's options for a method it holds (so the rerun is its row's
    episode), ``write(name, env_id, seed, recorder, outcome)`` its file; check the outcome
    against the episode's CSV row, if any."""
    from forte_gym.commands.nav.plots import parse_clips

    episodes = parse_clips(spec)
    methods = {m.name: m for m in resolve_methods(sorted({c[0] for c in episodes}))}
    check_envs([c[1] for c in episodes])
    rows = {row_key(r): r for r in folder.rows()}
    paths = []
    for name, env_id, seed in episodes:
        m = methods[name]
        opts = (config["resolved"][name]["overrides"] if name in config["resolved"]
                else m.options(args.predictor, json.loads(args.overrides)))
        task = EpisodeTask(m, opts, env_id, seed, config["env_kwargs"], config["max_steps"], args.torch_threads,
                           config["personal_space_radius"])
        recorder = make_recorder()
        result = run_episode(task, recorder)
        path = write(name, env_id, seed, recorder, result.row["outcome"])
        row = rows.get(task.key)
        same = "" if row is None else (" (as its CSV row)" if row["outcome"] == result.row["outcome"]
                                       else f" (CSV row: {row['outcome']}!)")
        print(f"{path}: {result.row['outcome']}{same}")
        paths.append(path)
    return paths


def _write_clips(folder: RunFolder, config: dict[str, Any], args: argparse.Namespace) -> list[Path]:
    """Rerun each ``--clips`` episode with rendering into ``clips/<method>_<env>_s<seed>.gif``."""
    from forte_gym.commands.nav.plots import FrameRecorder, write_gif
    from forte_gym.commands.nav.report import short_env

    def write(name: str, env_id: str, seed: int, rec: FrameRecorder, outcome: str) -> Path:
        return write_gif(rec.frames, folder.path / "clips" / f"{name}_{short_env(env_id)}_s{seed}.gif",
                         seconds_per_frame=rec.stride * CONTROL_DT)

    return _rerun_episodes(folder, config, args, args.clips, lambda: FrameRecorder(args.clip_stride), write)


def _window(text: str | None) -> tuple[float, float] | None:
    """``"0:8"`` -> (0.0, 8.0); None stays None."""
    if not text:
        return None
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise SystemExit(f"--still-window must be START:END in seconds (e.g. 0:8), got {text!r}") from None
    if not 0 <= a < b:
        raise SystemExit(f"--still-window needs 0 <= START < END, got {text!r}")
    return a, b


def _write_stills(folder: RunFolder, config: dict[str, Any], args: argparse.Namespace) -> list[Path]:
    """Rerun each ``--stills`` episode into ``stills/<method>_<env>_s<seed>.png``."""
    from forte_gym.commands.nav.plots import TrackRecorder, plot_episode_still
    from forte_gym.commands.nav.report import short_env

    def write(name: str, env_id: str, seed: int, rec: TrackRecorder, outcome: str) -> Path:
        return plot_episode_still(env_id, rec, outcome, f"{name}, {short_env(env_id)} seed {seed}",
                                  folder.path / "stills" / f"{name}_{short_env(env_id)}_s{seed}.png", CONTROL_DT,
                                  config["env_kwargs"], window_s=_window(args.still_window))

    return _rerun_episodes(folder, config, args, args.stills, TrackRecorder, write)


def _print_registry() -> None:
    for name, m in sorted(available_methods().items()):
        mark = " (privileged)" if m.privileged else ""
        print(f"{name:<16} [{m.local_planner}] {m.description}{mark}")
    print("scenarios:", ", ".join(PROTOCOL_SEEDS))


def _run_folder(args: argparse.Namespace, methods: list[MethodSpec], envs: list[str], out: Path | None,
                extras: bool = True) -> RunFolder:
    """One run folder (one draw): its episodes, summary and table; with ``extras`` the plots,
    clips and stills asked for."""
    overrides, env_kwargs = json.loads(args.overrides), json.loads(args.env_kwargs)
    options, resolved = resolve_configs(methods, args.predictor, overrides)
    folder = RunFolder(out if out is not None else next_run_dir(Path("runs") / "eval_nav"))
    this_run = build_config(args, methods, envs, resolved, env_kwargs)
    config = folder.adopt_config(this_run)
    prior = folder.rows()
    tasks = plan_tasks(methods, envs, this_run["seeds"], options, args, env_kwargs, {row_key(r) for r in prior})
    if len(prior):
        print(f"{folder.path}: {len(prior)} episode(s) done, {len(tasks)} to run")
    if tasks:
        _run_episodes(folder, tasks, args, prior)
    table = _write_report(folder, config)
    print(table)
    written = ["config.json", "episodes.csv", "trajectories.jsonl", "summary.json", "table.md"]
    if extras and args.plots:
        written += [str(p.relative_to(folder.path)) for p in _write_plots(folder, config)]
    if extras and args.clips:
        written += [str(p.relative_to(folder.path)) for p in _write_clips(folder, config, args)]
    if extras and args.stills:
        written += [str(p.relative_to(folder.path)) for p in _write_stills(folder, config, args)]
    print(f"wrote {folder.path}/({', '.join(written)})")
    return folder


def _run_draws(args: argparse.Namespace, methods: list[MethodSpec], envs: list[str]) -> None:
    """``--draws N``: draws 0..N-1 into ``OUT/draw<k>`` (draw k's overrides from
    :func:`~forte_gym.commands.nav.draws.draw_overrides`; plots, clips and stills from draw 0),
    then ``OUT/draws.json`` and ``OUT/draws.md``."""
    from forte_gym.commands.nav.draws import DRAWS_MD, draw_dir, draw_overrides, write_draws_report

    fixed = [m.name for m in methods if not m.accepts_overrides]
    if fixed:
        raise SystemExit(f"--draws needs methods whose seed --overrides can set; {fixed} take none "
                         "(run them once, without --draws)")
    out = Path(args.out) if args.out else next_run_dir(Path("runs") / "eval_nav")
    if (out / "episodes.csv").exists():
        raise SystemExit(f"{out} is a run folder of one draw; --draws writes draw<k> subfolders: give another --out")
    overrides = json.loads(args.overrides)
    for k in range(args.draws):
        draw_args = argparse.Namespace(**{**vars(args), "overrides": json.dumps(draw_overrides(overrides, k))})
        _run_folder(draw_args, methods, envs, draw_dir(out, k), extras=k == 0)
    print(write_draws_report(out, [m.name for m in methods]))
    print(f"wrote {out}/({', '.join(f'draw{k}' for k in range(args.draws))}, draws.json, {DRAWS_MD})")


def run(args: argparse.Namespace) -> int:
    if args.list:
        _print_registry()
        return 0
    methods = resolve_methods(_names(args.methods))
    envs = _names(args.envs)
    check_envs(envs)
    if args.draws < 1:
        raise SystemExit(f"--draws must be at least 1, got {args.draws}")
    if args.draws > 1:
        _run_draws(args, methods, envs)
    else:
        _run_folder(args, methods, envs, Path(args.out) if args.out else None)
    return 0
