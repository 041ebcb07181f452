"""The evaluation protocol: which scenarios, which episodes, and what a run folder fixes.

Seeds: every scenario has a fixed list of ``PROTOCOL_EPISODES`` = 50 reset seeds (the paper's
50 trials per scenario), ``PROTOCOL_SEEDS[env_id]`` = seeds 0 .. 49 for every registered env
id. An episode is ``env.reset(seed=s)`` with s from that list; ``--episodes N`` takes the
first N, so every method meets the same episodes and a shorter run is a prefix of the full
protocol (the README's earlier 20-seed tables are the first 20 episodes of it);
``--first-episode K`` starts at position K instead (held-out episodes: the README's fresh-seed
rows are positions 40-49, which no tuning run met).

A run folder's ``config.json`` fixes what a row depends on (``PROTOCOL_KEYS`` and each
method's resolved configuration); a resumed run must agree on all of them
(:func:`config_differences`), and may add methods, scenarios and episodes. A configuration
field added after a folder was written (``ADDED_FIELDS``) is absent from its config; it agrees
when the resumed run sets it to the value that reproduces the behaviour before the field existed.
A field removed since (``REMOVED_FIELDS``) agrees when the folder has it at the value that gives
today's behaviour, and a planner knob renamed since (``forte_gym.planning.registry.RENAMED_KNOBS``)
is compared under its new name.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from forte_gym.planning.registry import REMOVED_KNOBS, planner_names, upgrade_knobs
from forte_gym.registration import ENV_IDS, PROBE_ENV_IDS

PROTOCOL_EPISODES = 50  # episodes per (method, scenario), as the paper's Table I
PROTOCOL_SEEDS: dict[str, tuple[int, ...]] = {env_id: tuple(range(PROTOCOL_EPISODES))
                                              for env_id in ENV_IDS + PROBE_ENV_IDS}
PAPER_SCENARIOS: tuple[str, ...] = tuple(f"ForteScenario{i}-v0" for i in range(1, 7))
# config.json keys every row depends on (besides each method's "resolved" entry)
PROTOCOL_KEYS = ("env_kwargs", "max_steps", "personal_space_radius")

# ForteConfig fields added after run folders existed -> the value that reproduces the earlier
# behaviour (each was added switched off); a folder without the field agrees with that value
ADDED_FIELDS: dict[str, Any] = {"forecast_grid": "forward", "forecast_every": 1, "horizon_extension": "none",
                                "forecast_calibration": ""}
# ForteConfig fields removed since run folders were written (experiments measured and not adopted)
# -> the value that gives today's behaviour; a dotted name is a key of a nested entry. A folder
# with the field at that value agrees with today's config, one with it on differs
REMOVED_FIELDS: dict[str, Any] = {
    "sample_base": False, "teb_fallback": False, "teb_risk_speed": False,
    "predictor_kwargs.with_base": False, "predictor_kwargs.residual_gain": None,
    **{f"planners.{planner}.{knob}": off for (planner, knob), off in REMOVED_KNOBS.items()},
}
# ForteConfig's one field per planner before the planner namespaces (ForteConfig.planners)
LEGACY_PLANNER_FIELDS = ("tsr", "dwa", "teb", "astar")

__all__ = ["ADDED_FIELDS", "REMOVED_FIELDS", "PROTOCOL_EPISODES", "PROTOCOL_SEEDS", "PAPER_SCENARIOS", "PROTOCOL_KEYS", "check_envs",
           "protocol_seeds", "config_differences", "merge_config", "used_planner_config"]


def check_envs(envs: Sequence[str]) -> None:
    """Raise ``SystemExit`` naming the unknown env ids and listing the valid ones."""
    unknown = [e for e in envs if e not in PROTOCOL_SEEDS]
    if unknown:
        raise SystemExit(f"unknown scenario(s) {unknown}; valid scenarios: {', '.join(PROTOCOL_SEEDS)}")


def protocol_seeds(env_id: str, episodes: int, first: int = 0) -> list[int]:
    """``episodes`` seeds of ``env_id``'s protocol list from position ``first`` (default: the
    first ones; ``first`` > 0 gives held-out episodes that a study on the first ones never met)."""
    seeds = PROTOCOL_SEEDS[env_id]
    if not 0 <= first < len(seeds):
        raise SystemExit(f"--first-episode must be in 0..{len(seeds) - 1} (the protocol list of {env_id}), got {first}")
    if not 0 < episodes <= len(seeds) - first:
        raise SystemExit(f"--episodes must be in 1..{len(seeds) - first} (the protocol list of {env_id} from "
                         f"position {first}), got {episodes}")
    return list(seeds[first:first + episodes])


def _diff(old: Any, new: Any, path: str) -> list[str]:
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        out = []
        for k in sorted(set(old) | set(new), key=str):
            sub = f"{path}.{k}" if path else str(k)
            if k not in old and k in new and k in ADDED_FIELDS and new[k] == ADDED_FIELDS[k]:
                continue  # added later, at the value a folder without it was run with
            if k not in old or k not in new:
                out.append(f"{sub}: {old.get(k, '<absent>')!r} in the run folder, {new.get(k, '<absent>')!r} now")
            else:
                out += _diff(old[k], new[k], sub)
        return out
    return [] if old == new else [f"{path}: {old!r} in the run folder, {new!r} now"]


def used_planner_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A recorded ForteConfig (``asdict``) as far as rows depend on it, in today's shape: only the
    namespaces of the planners it runs (guidance and local), their renamed knobs under today's
    names (``upgrade_knobs``), removed fields at their off value dropped (``REMOVED_FIELDS``),
    and a folder written before the planner namespaces (one field per planner, ``aggregate`` /
    ``tau`` in ``predictor_kwargs``) in today's shape. Anything else is returned as it is."""
    if not isinstance(cfg, Mapping) or "guidance" not in cfg or "local_planner" not in cfg:
        return dict(cfg) if isinstance(cfg, Mapping) else cfg
    out = {k: v for k, v in cfg.items() if k not in LEGACY_PLANNER_FIELDS}
    planners = dict(cfg.get("planners") or {k: cfg[k] for k in LEGACY_PLANNER_FIELDS if k in cfg})
    used = {cfg["guidance"], cfg["local_planner"]}
    out["planners"] = {k: upgrade_knobs(k, v) for k, v in planners.items() if k in used and v}
    kw = dict(cfg.get("predictor_kwargs") or {})
    if "aggregate" in kw:
        out["sample_aggregate"] = kw.pop("aggregate")
    if kw.get("tau") == cfg.get("tau"):
        kw.pop("tau", None)
    out["predictor_kwargs"] = kw
    out = _without_removed(out)
    out["planners"] = {k: v for k, v in out["planners"].items() if v}  # a namespace left empty is the defaults
    return out


def _without_removed(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg`` without the ``REMOVED_FIELDS`` it holds at their off value (copies of the entries
    it changes)."""
    out = dict(cfg)
    for name, off in REMOVED_FIELDS.items():
        *outer, key = name.split(".")
        entry = out
        for k in outer:  # copy the nested entries on the way down
            if not isinstance(entry.get(k), Mapping):
                break
            entry[k] = dict(entry[k])
            entry = entry[k]
        else:
            if key in entry and entry[key] == off:
                del entry[key]
    return out


def _upgraded_overrides(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A method's recorded ``--overrides`` with renamed planner knobs under today's names and
    removed fields at their off value dropped, as :func:`used_planner_config` treats the config."""
    out = {k: upgrade_knobs(k, v) if k in planner_names() and isinstance(v, Mapping) else v
           for k, v in overrides.items()}
    if isinstance(out.get("planners"), Mapping):
        out["planners"] = {k: upgrade_knobs(k, v) if isinstance(v, Mapping) else v for k, v in out["planners"].items()}
    return _without_removed(out)


def _resolved(entry: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(entry, Mapping):
        return entry
    out = {**entry, "config": used_planner_config(entry.get("config"))}
    if isinstance(entry.get("overrides"), Mapping):
        out["overrides"] = _upgraded_overrides(entry["overrides"])
    return out


def config_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Where a resumed run's config ``new`` disagrees with the folder's ``old`` on what its rows
    depend on: ``PROTOCOL_KEYS``, the resolved config of every method in both, and the seed
    lists of every scenario in both (on their common prefix). One line per difference."""
    out: list[str] = []
    for k in PROTOCOL_KEYS:
        out += _diff(old.get(k), new.get(k), k)
    for m in set(old["resolved"]) & set(new["resolved"]):
        out += _diff(_resolved(old["resolved"][m]), _resolved(new["resolved"][m]), f"resolved.{m}")
    for e in set(old["seeds"]) & set(new["seeds"]):
        a, b = old["seeds"][e], new["seeds"][e]
        n = min(len(a), len(b))
        if a[:n] != b[:n]:
            out.append(f"seeds.{e}: {a[:n]} in the run folder, {b[:n]} now")
    return out


def _union(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    return list(a) + [x for x in b if x not in a]


def merge_config(old: Mapping[str, Any], new: Mapping[str, Any]) -> dict[str, Any]:
    """The folder's config after a compatible resumed run: methods, scenarios, seed lists and
    resolved configs united (first-seen order), the invocations appended."""
    merged = dict(old)
    merged["methods"] = _union(old["methods"], new["methods"])
    merged["envs"] = _union(old["envs"], new["envs"])
    merged["seeds"] = {e: max(old["seeds"].get(e, []), new["seeds"].get(e, []), key=len) for e in merged["envs"]}
    merged["resolved"] = {**old["resolved"],
                          **{m: r for m, r in new["resolved"].items() if m not in old["resolved"]}}
    merged["invocations"] = list(old.get("invocations", [])) + list(new.get("invocations", []))
    return merged
