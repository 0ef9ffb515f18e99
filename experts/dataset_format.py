"""The on-disk format of expert-labelled datasets: its definition, names and limits, and the strict JSON
parsing its readers share.

Writing a dataset (shard tasks, workers, atomic writes, resume) is :mod:`experts.generate`; reading it:
:mod:`experts.manifest` (the manifest), :mod:`experts.shard_reader` (shard files), :mod:`experts.records`
(one record), :mod:`experts.table_codec` (the stored validity table), :mod:`experts.dataset` (the loaded
:class:`~experts.dataset.Dataset`).

On-disk format ``asp_gym.expert_dataset``, version 1
====================================================

A dataset is a directory::

    manifest.json
    shard-00000.jsonl.gz
    shard-00001.jsonl.gz
    ...

``manifest.json`` (UTF-8 JSON object):

=====================  =================================================================================
key                    content
=====================  =================================================================================
``format``             ``"asp_gym.expert_dataset"``
``format_version``     ``1``
``package_version``    version of ``asp_gym`` that generated the data (generator + simulator)
``params``             everything a shard's content depends on: ``num_assemblies``, ``infeasible_fraction``
                       (``null``: the generator's natural mix, no rebalancing), ``min_parts``,
                       ``max_parts``, ``size_weights`` (normalised, one per size), ``robot`` (name),
                       ``robot_spec`` (``base_pos_m``, ``base_yaw_deg``, ``mjcf``; with ``robot`` it gives
                       :attr:`~experts.dataset.Dataset.robot`), ``seed``, ``shard_size``, ``generator`` (the
                       :class:`~asp_gym.generator.AssemblyGenerator` parameters, or on frames3d the
                       :class:`~asp_gym.generator3d.FrameGenerator` ones), ``max_draws_per_record``; a
                       ``frames3d`` dataset adds ``level`` (``"frames3d"``) and ``hold_budget``, a flat one has
                       neither (``"flat"`` is implied)
``requested``          ``num_assemblies``, ``num_feasible``, ``num_infeasible`` (null without rebalancing)
``num_shards``         number of shards when complete
``shards``             completed shards, sorted by index: ``index``, ``file``, ``num_records``,
                       ``num_feasible``, ``num_infeasible``, ``draws`` (assemblies drawn from the natural
                       mix to fill the quotas), ``drawn_by_size`` (``{size: [feasible, infeasible]}``
                       of all draws, i.e. the natural mix), ``sha256`` of the shard file; on frames3d
                       also ``drawn_by_kind`` (``{kind: [feasible, infeasible]}`` of all draws)
``complete``           whether every shard is done
=====================  =================================================================================

Each shard is gzip (mtime 0, no file name, so bytes are reproducible) of JSON Lines, one object per
assembly, in record-index order:

* ``index``: global record index (``shard * shard_size + position``);
* ``num_parts``: N;
* ``feasible``: bool;
* ``num_sequences``: number of complete orders, as a decimal string (exact; may exceed 2**53);
* ``assembly``: the assembly spec, :meth:`asp_gym.assembly.Assembly.to_dict` (schema ``asp_gym.assembly``
  version 1), or on frames3d :meth:`asp_gym.assembly3d.Assembly3D.to_dict` (version 2, ``"level": "frames3d"``);
* ``table``: the validity table, compact: ``variants`` (K, grasp-variant slots per part),
  ``reachable`` (per part an int bitmask over its K variants), ``blocked_by`` (per part K int bitmasks
  of blocking parts), ``neighbours`` (per part an int bitmask), ``first_allowed`` (per part 0/1); on
  frames3d ``first_allowed`` gives way to ``grounded`` and ``level``, ``holder_blocked``, ``hold_budget`` and
  the stability facts join (:mod:`experts.frames_codec`);
* ``kind`` (frames3d only): the generator's construction kind of the assembly.

Every label (feasibility, expert actions of every state, counts, sequences, failure states) is
recovered exactly by :func:`experts.search.solve_table` on the stored table;
:class:`~experts.records.Record` does that lazily and checks it against the stored ``feasible`` /
``num_sequences``.

Generation (how shard ``i``'s content follows from ``params`` and ``i``, atomic writes, resume) is
described in :mod:`experts.generate`.
"""

from __future__ import annotations

import json
from typing import Any

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MANIFEST",
    "MAX_MANIFEST_BYTES",
    "MAX_RECORD_BYTES",
    "MAX_VARIANTS",
    "json_loads",
    "short",
]

FORMAT_NAME = "asp_gym.expert_dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
"""File name of the manifest inside a dataset directory."""

MAX_MANIFEST_BYTES = 64 << 20
"""Largest manifest accepted [bytes] (a 20,000-assembly dataset's is ~30 KB)."""

MAX_RECORD_BYTES = 256 << 10
"""Largest decompressed shard line accepted, per record [bytes] (a 24-part record is ~5 KB); bounds the
memory a corrupt or hostile shard can make the reader allocate."""

MAX_VARIANTS = 64
"""Largest number of grasp-variant slots per part a stored table may declare."""


def short(v: Any) -> str:
    """``repr(v)``, cut to 40 characters, for error messages."""
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def json_loads(text: str | bytes) -> Any:
    """``json.loads`` whose every failure is a ValueError with a one-line reason."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"line {exc.lineno}: invalid JSON: {exc.msg}") from None
    except RecursionError:
        raise ValueError("invalid JSON: nested too deeply") from None
    except ValueError as exc:  # an integer longer than int() converts
        raise ValueError(f"invalid JSON: {str(exc).split(';')[0]}") from None
