"""Per-slot traces of episodes as CSV files in SI units, with the resolved parameters beside them.

A :class:`TraceWriter` writes three files into its output directory:

``config.yaml``
    ``yaml.safe_dump(dataclasses.asdict(params), sort_keys=False)``: the parameters the trace was made
    with; read it back with :func:`read_params`.

``trace_mu.csv`` — one row per slot and *present* MU (``mu_mask`` True), columns in this order:

==============  ======  ===========================================================
column          unit    meaning
==============  ======  ===========================================================
episode         —       episode index, as given to :meth:`TraceWriter.record`
scenario        —       scenario index k within the batch of K
slot            —       slot index n (0-based)
uav             —       UAV index v serving the MU
mu              —       global MU index u (``SlotResult.mu_index``)
uav_x_m         m       UAV position after this slot's move, x
uav_y_m         m       UAV position, y
mu_x_m          m       MU position, x
mu_y_m          m       MU position, y
distance_m      m       UAV–MU distance d (includes the altitude H)
task_bits       bit     task size D_pre
alpha           —       offloaded fraction α ∈ [0, 1]
w_ul            —       uplink share ω_ul of B_ul (after budget scaling)
w_dl            —       downlink share ω_dl of B_dl (after budget scaling)
p_dl_w          W       downlink power p (after budget scaling)
c_local_hz      Hz      MU CPU frequency c_in (P1.1)
c_mec_hz        Hz      UAV CPU frequency c_mec given to the MU (P1.1)
rate_ul_bps     bit/s   uplink rate R_ul (no floor applied)
rate_dl_bps     bit/s   downlink rate R_dl (no floor applied)
t_local_s       s       local computation delay t_loc
t_ul_s          s       uplink delay t_ul = D_mec / max(R_ul, rate_floor)
t_mec_s         s       UAV computation delay t_mec
t_dl_s          s       downlink delay t_dl = δ D_mec / max(R_dl, rate_floor)
delay_s         s       task delay T (``compute.delay_model``)
e_local_j       J       local computation energy E_loc
e_ul_j          J       uplink energy E_ul
e_mec_j         J       UAV computation energy E_mec
e_dl_j          J       downlink energy E_dl
arrived         —       1 if the MU arrived at the start of this slot (dynamic network), else 0
handover_from   —       the UAV it was handed over from at the start of this slot, −1 if none
==============  ======  ===========================================================

``trace_uav.csv`` — one row per slot and UAV:

==============  ======  ===========================================================
column          unit    meaning
==============  ======  ===========================================================
episode         —       episode index
scenario        —       scenario index k
slot            —       slot index n
uav             —       UAV index v
x_m, y_m        m       UAV position after this slot's move
speed_mps       m/s     speed flown in this slot (after the C15 limit and area bounds)
e_fly_j         J       flight energy E_fly of the slot
energy_j        J       E_v = E_fly + Σ_u (E_loc + E_ul + E_mec + E_dl)
delay_sum_s     s       Σ_u T_u over the UAV's MUs
cost            —       c_v = η E_v + (1 − η) Σ_u T_u + unserved_cost (J and s mixed by η, as in the objective)
excess_w_ul     —       amount by which the requested Σ ω_ul exceeded 1 (0 if within budget)
excess_w_dl     —       amount by which the requested Σ ω_dl exceeded 1
excess_power_w  W       amount by which the requested Σ p exceeded P_max
too_close       —       1 if this UAV was closer than L_min to another UAV (C14), else 0
served_mus      —       MUs this UAV served in this slot
arrivals        —       MUs that joined it by arrival at the start of this slot (dynamic network; else 0)
departures      —       MUs that left it (lifetime over) at the start of this slot
handovers_in    —       MUs handed over to it at the start of this slot
handovers_out   —       MUs handed over from it to another UAV
blocked         —       arrivals it refused because its M slots were full
unserved        —       MUs it refused that are still in the network (they compute locally until they leave)
unserved_cost   —       their cost, each task computed locally (``network.unserved_cost=local``; else 0)
==============  ======  ===========================================================

Floats are written by Python's ``repr`` (the shortest string that round-trips exactly), so a trace
read back with :func:`read_trace` holds the very doubles the simulator computed. Rows are buffered
as numpy arrays per slot and written in bulk on :meth:`TraceWriter.flush` (automatic every
``flush_rows`` rows) and :meth:`TraceWriter.close`.
"""
from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from thz_uav.params import Params, from_dict, read_yaml

MU_COLUMNS = (
    "episode", "scenario", "slot", "uav", "mu", "uav_x_m", "uav_y_m", "mu_x_m", "mu_y_m", "distance_m",
    "task_bits", "alpha", "w_ul", "w_dl", "p_dl_w", "c_local_hz", "c_mec_hz", "rate_ul_bps", "rate_dl_bps",
    "t_local_s", "t_ul_s", "t_mec_s", "t_dl_s", "delay_s", "e_local_j", "e_ul_j", "e_mec_j", "e_dl_j",
    "arrived", "handover_from",
)
"""Columns of ``trace_mu.csv``, in file order."""

UAV_COLUMNS = (
    "episode", "scenario", "slot", "uav", "x_m", "y_m", "speed_mps", "e_fly_j", "energy_j", "delay_sum_s",
    "cost", "excess_w_ul", "excess_w_dl", "excess_power_w", "too_close",
    "served_mus", "arrivals", "departures", "handovers_in", "handovers_out", "blocked", "unserved", "unserved_cost",
)
"""Columns of ``trace_uav.csv``, in file order."""

MU_FILE, UAV_FILE, CONFIG_FILE = "trace_mu.csv", "trace_uav.csv", "config.yaml"

_MU_FIELDS = MU_COLUMNS[9:-2]  # per-MU [K, V, M] float fields of SlotResult copied as they are (distance_m ... e_dl_j)
_UAV_FIELDS = UAV_COLUMNS[6:14]  # per-UAV [K, V] float fields of SlotResult (speed_mps ... excess_power_w)
_UAV_EVENTS = UAV_COLUMNS[16:-1]  # per-UAV [K, V] int counts of the dynamic network (arrivals ... unserved)


def _plain(obj: Any) -> Any:
    """Tuples -> lists, recursively, so that ``yaml.safe_dump`` accepts any params dict."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


class TraceWriter:
    """Record every slot of episodes to ``trace_mu.csv`` / ``trace_uav.csv`` (plus ``config.yaml``).

    Args:
        out_dir: directory to write into (created if missing; existing trace files are overwritten).
        params: the :class:`~thz_uav.params.Params` the simulator runs with (written as ``config.yaml``).
        scenarios: indices k of the batch to record (an int or an iterable of ints); None records all.
        flush_rows: write the buffered rows to disk once this many MU rows are pending.

    Use as a context manager, or call :meth:`close` at the end::

        with TraceWriter("runs/trace", params) as tw:
            core.reset(seed=0)
            while not core.truncated:
                tw.record(core.step(actions), episode=core.episode)
    """

    def __init__(self, out_dir, params: Params, scenarios: int | Iterable[int] | None = None,
                 flush_rows: int = 200_000):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.params = params
        if scenarios is None:
            self.scenarios = None
        else:
            ks = np.atleast_1d(np.asarray(list(scenarios) if not np.isscalar(scenarios) else [scenarios]))
            if ks.size == 0 or not np.issubdtype(ks.dtype, np.integer) or (ks < 0).any():
                raise ValueError(f"scenarios must be non-negative integer indices (or None for all), got {scenarios!r}")
            self.scenarios = np.unique(ks).astype(np.int64)
        self.flush_rows = int(flush_rows)
        with open(self.out_dir / CONFIG_FILE, "w", encoding="utf-8") as fh:
            yaml.safe_dump(_plain(dataclasses.asdict(params)), fh, sort_keys=False, allow_unicode=True)
        self._mu_fh = open(self.out_dir / MU_FILE, "w", newline="", encoding="utf-8")
        self._uav_fh = open(self.out_dir / UAV_FILE, "w", newline="", encoding="utf-8")
        self._mu_csv = csv.writer(self._mu_fh, lineterminator="\n")
        self._uav_csv = csv.writer(self._uav_fh, lineterminator="\n")
        self._mu_csv.writerow(MU_COLUMNS)
        self._uav_csv.writerow(UAV_COLUMNS)
        self._mu_buf: list[list[np.ndarray]] = []
        self._uav_buf: list[list[np.ndarray]] = []
        self._pending_rows = 0
        self.closed = False

    # ------------------------------------------------------------------ recording
    def record(self, result, episode: int) -> None:
        """Append one slot (a :class:`~thz_uav.core.SlotResult`) of episode ``episode``."""
        if self.closed:
            raise RuntimeError("TraceWriter is closed")
        K, V = result.cost.shape
        ks = np.arange(K) if self.scenarios is None else self.scenarios
        if ks.max() >= K:
            raise ValueError(f"recording scenarios {ks.tolist()} but the slot has only K = {K} scenarios")
        episode, slot = int(episode), int(result.slot)

        # per MU: only present ones, in (scenario, uav, padded slot) order
        mask = np.asarray(result.mu_mask)[ks]
        ki, v, m = np.nonzero(mask)
        k = ks[ki]
        n = k.size
        uav_xy = np.asarray(result.uav_xy_m)[k, v]
        mu_xy = np.asarray(result.mu_xy_m)[k, v, m]
        ints = [np.full(n, episode, np.int64), k, np.full(n, slot, np.int64), v.astype(np.int64),
                np.asarray(result.mu_index)[k, v, m].astype(np.int64)]
        floats = [uav_xy[:, 0], uav_xy[:, 1], mu_xy[:, 0], mu_xy[:, 1]]
        floats += [np.asarray(getattr(result, name), dtype=np.float64)[k, v, m] for name in _MU_FIELDS]
        events = [np.asarray(result.arrived)[k, v, m].astype(np.int64),
                  np.asarray(result.handover_from)[k, v, m].astype(np.int64)]
        self._mu_buf.append(ints + floats + events)

        # per UAV
        kk, vv = np.meshgrid(ks, np.arange(V), indexing="ij")
        kk, vv = kk.ravel(), vv.ravel()
        nu = kk.size
        pos = np.asarray(result.uav_xy_m)[kk, vv]
        cols = [np.full(nu, episode, np.int64), kk, np.full(nu, slot, np.int64), vv, pos[:, 0], pos[:, 1]]
        cols += [np.asarray(getattr(result, name), dtype=np.float64)[kk, vv] for name in _UAV_FIELDS]
        cols.append(np.asarray(result.too_close)[kk, vv].astype(np.int64))
        cols.append(np.asarray(result.mu_mask).sum(axis=-1)[kk, vv].astype(np.int64))
        cols += [np.asarray(getattr(result, name))[kk, vv].astype(np.int64) for name in _UAV_EVENTS]
        cols.append(np.asarray(result.unserved_cost, dtype=np.float64)[kk, vv])
        self._uav_buf.append(cols)

        self._pending_rows += n
        if self._pending_rows >= self.flush_rows:
            self.flush()

    # ------------------------------------------------------------------ output
    @staticmethod
    def _write(writer, buffer: list[list[np.ndarray]], ncols: int) -> None:
        if not buffer:
            return
        # Python ints and floats via tolist(): csv writes floats with repr (exact round trip).
        columns = [np.concatenate([slot_cols[j] for slot_cols in buffer]).tolist() for j in range(ncols)]
        writer.writerows(zip(*columns))

    def flush(self) -> None:
        """Write the buffered rows to disk."""
        if self.closed:
            return
        self._write(self._mu_csv, self._mu_buf, len(MU_COLUMNS))
        self._write(self._uav_csv, self._uav_buf, len(UAV_COLUMNS))
        self._mu_buf.clear()
        self._uav_buf.clear()
        self._pending_rows = 0
        self._mu_fh.flush()
        self._uav_fh.flush()

    def close(self) -> None:
        """Flush and close the files (idempotent)."""
        if self.closed:
            return
        try:
            self.flush()
        finally:
            self._mu_fh.close()
            self._uav_fh.close()
            self.closed = True

    def __enter__(self) -> "TraceWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort if the user forgot close()
        try:
            self.close()
        except Exception:
            pass


def read_trace(out_dir):
    """Read a trace directory back as ``(mu_df, uav_df)`` pandas DataFrames (floats exact, round trip)."""
    import pandas as pd

    out_dir = Path(out_dir)
    mu = pd.read_csv(out_dir / MU_FILE, float_precision="round_trip")
    uav = pd.read_csv(out_dir / UAV_FILE, float_precision="round_trip")
    return mu, uav


def read_params(out_dir) -> Params:
    """The :class:`~thz_uav.params.Params` stored in ``out_dir/config.yaml``."""
    return from_dict(Params, read_yaml(Path(out_dir) / CONFIG_FILE))  # bounded, strict YAML
