"""Cache keys: one function for every memo of simulated results.

A cached J, optimum or reference is valid only for what was simulated, what was set and
the code that did it. :func:`cache_key` is the one place those are put together; the
scalar and vector oracles (their on-disk :class:`~gfm_env.experiments.oracle.SealedCache`
files) and the reference terms of :mod:`gfm_env.evaluate` (a memo in memory) key on it:

- **what was simulated** (:func:`simulated`): the grid's data, the model configuration,
  the cost, the window and the penalty rule; the event itself is keyed per entry by its content
  (:func:`gfm_env.experiments.oracle.event_hash`) or passed here;
- **what was set** (:func:`setting`): the action kind by name, with the ranges that map
  its actions onto settings, so two kinds of the same size never share an entry;
- **the code** (:func:`gfm_env.provenance.code_hash` of the function that computes the
  value); an in-memory memo passes none, as the code cannot change under it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from gfm_env.codehash import Entry
from gfm_env.provenance import code_hash, content_hash

if TYPE_CHECKING:
    from gfm_env.config import EnvConfig


def simulated(cfg: EnvConfig) -> dict[str, Any]:
    """What an env configuration simulates and charges, besides the event: model, cost, window,
    penalty, and the grid (by its name and data hash; the default 68-bus left out, so its keys
    are what they were before grids)."""
    from gfm_env.grid import is_default

    out = {"model": cfg.model, "cost": cfg.cost, "t_end": cfg.t_end, "penalty": cfg.penalty,
           "unstable_penalty": cfg.unstable_penalty}
    if not is_default(cfg.grid):
        out["grid"] = cfg.the_grid
    return out


def setting(cfg: EnvConfig, ranges: bool = True) -> dict[str, Any]:
    """The action kind of ``cfg`` by name (``"zonal"``, ``"per_gfm+mq"``, ...) and, with
    ``ranges``, the ranges that map its actions onto gains (what an action vector means)."""
    from gfm_env.actions import action_kind

    kind = action_kind(cfg)
    name = cfg.action + ("+mq" if cfg.tune_mq else "")
    out: dict[str, Any] = {"kind": name, "n_actions": kind.n_actions}
    if ranges:
        out["mp_range"] = tuple(cfg.mp_range)
        if cfg.tune_mq:
            out["mq_range"] = tuple(cfg.mq_range)
    return out


def cache_key(purpose: str, *, simulated: Mapping[str, Any], setting: Mapping[str, Any],
              code: Sequence[Entry] | None, **extra: Any) -> str:
    """The key of a memo of simulated results.

    Args:
        purpose: What the memo holds and its layout version (``"oracle-v3"``).
        simulated: What was simulated (:func:`simulated`, or an event's own fields).
        setting: What was set (:func:`setting`, or the gain).
        code: The functions that compute the values (their closure's hash enters the
            key); None for a memo in memory.
        **extra: The rest that shapes the values (a search's sizes).
    """
    return content_hash(purpose, dict(simulated), dict(setting), None if code is None else code_hash(code), extra)


__all__ = ["simulated", "setting", "cache_key"]
