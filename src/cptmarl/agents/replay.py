"""A tensor ring buffer on the learner's device, one independent buffer per stacked seed.

Rows are transitions. All seeds step in lockstep (same number ``E`` of env copies), so they share
one write position, but each seed samples its own rows with its own generator.

Every transition knows the discounted return of *its* episode once that episode has ended: rows
store an episode id, and a table (also a ring, indexed by ``id % episode_slots``) holds each
ended episode's return. A slot is reused only after ``episode_slots`` newer episodes; that must
outlast every row of the older episode. ``capacity`` slots do where episodes start one after
another, but not where one env copy runs a long episode while others end many short ones: give
``episode_slots = capacity + E * (longest episode + 2)`` (the runner does, with an iteration's
steps as the longest episode: every iteration starts from a reset).

**Each observation is stored once.** The successor of row ``p`` (env copy ``e``, step ``t``) is
the observation of row ``p + E`` (the same copy at step ``t + 1``), unless the row ended its
episode (the env auto-reset, so that row holds the next episode's first observation) or was the
last step written before sampling (an iteration's last step: the next one starts from a fresh
reset). For those rows, marked ``has_final``, the true successor sits in a second table indexed
like the returns, by episode id: each such row is the last row of its episode, so an episode
needs one slot. Position ``p + E`` is rewritten ``E`` rows after ``p`` is, so while row ``p`` is
in the buffer its successor is too. The derived successors equal what was observed, bit for bit
(float32). Rows' and final observations share one tensor, so a batch's successors are one
gather, as its observations are.

**Memory grows with use.** With ``storage="memory"`` every field is allocated for the rows
written so far and grown by half (at least 1024 rows) when full, up to ``capacity`` rows; the
two episode tables grow with the episode ids seen, up to ``episode_slots`` slots. With
``storage="disk"`` every field is a memory-mapped file of its full size in ``directory``: sparse
on disk, and only the pages written are read into memory (CPU only). ``obs_dtype=float16``
halves the observations (inexact: they are rounded to 11 significant bits when stored, and
sampled back as float32).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

STORAGES = ("memory", "disk")
OBS_DTYPES = {"float32": torch.float32, "float16": torch.float16}
#: the smallest growth step of a field, in rows (a step's rows are added at once)
MIN_GROWTH = 1024


@dataclass
class Batch:
    """A sampled batch, stacked over seeds ``S``; ``N`` agents, ``D``/``A`` padded sizes.

    obs, next_obs: ``[S, B, N, D]``; actions: ``[S, B, N, A]``; rewards: ``[S, B, N]``;
    terminated: ``[S, B]`` (bool: no bootstrap); episode_end: ``[S, B]`` (bool: the row is the
    last of an episode that ended, by termination or truncation); episode_return: ``[S, B, N]``
    (discounted return of the row's episode; meaningful where ``episode_end``); gain:
    ``[S, B, N]`` what the row's episode had gained before the row's step, discounted to the
    episode's start, plus the env's endowment of that episode; gain_discount: ``[S, B]`` the
    discount ``gamma**t`` of the row's step ``t`` within its episode. So the discounted outcome
    of the episode, seen from the row, is ``gain + gain_discount * (return to go)``.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    episode_end: torch.Tensor
    episode_return: torch.Tensor
    gain: torch.Tensor | None = None
    gain_discount: torch.Tensor | None = None


def row_bytes(n_agents: int, obs_dim: int, action_dim: int, obs_dtype: str = "float32") -> int:
    """Bytes one row takes in each seed's buffer (its episode's table slots not counted)."""
    o = OBS_DTYPES[obs_dtype].itemsize
    # obs; actions, rewards, gain; gain_discount; episode id; terminated, episode_end, has_final
    return o * n_agents * obs_dim + 4 * n_agents * (action_dim + 2) + 4 + 8 + 3


def episode_bytes(n_agents: int, obs_dim: int, obs_dtype: str = "float32") -> int:
    """Bytes one episode's table slots take (its return and its final observation)."""
    return OBS_DTYPES[obs_dtype].itemsize * n_agents * obs_dim + 4 * n_agents


class ReplayBuffer:
    """Stacked ring buffers: ``capacity`` rows for each of ``n_seeds`` seeds.

    Args:
        n_seeds, capacity, n_agents, obs_dim, action_dim: sizes ``S``, ``C``, ``N``, ``D``,
            ``A``.
        device: where the rows live (``storage="disk"``: the CPU).
        storage: ``"memory"`` (grown in chunks) or ``"disk"`` (memory-mapped files in
            ``directory``, see the module docstring).
        obs_dtype: ``"float32"`` (exact) or ``"float16"`` (half the memory, inexact).
        directory: where ``storage="disk"`` keeps its files (created if missing).
        store_next_obs: False where no successor is ever read (one-shot envs: every target is
            the reward alone); then no final observation is stored, and a batch's
            ``next_obs`` is its ``obs``.
        episode_slots: the episode tables' ring size (None: ``capacity``), see the module
            docstring.
    """

    def __init__(
        self,
        n_seeds: int,
        capacity: int,
        n_agents: int,
        obs_dim: int,
        action_dim: int,
        device: torch.device | str = "cpu",
        storage: str = "memory",
        obs_dtype: str = "float32",
        directory: str | os.PathLike | None = None,
        store_next_obs: bool = True,
        episode_slots: int | None = None,
    ) -> None:
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {STORAGES}, got {storage!r}")
        if obs_dtype not in OBS_DTYPES:
            raise ValueError(f"obs_dtype must be one of {tuple(OBS_DTYPES)}, got {obs_dtype!r}")
        self.capacity, self.device = capacity, torch.device(device)
        self.slots = capacity if episode_slots is None else max(capacity, episode_slots)
        if storage == "disk" and (self.device.type != "cpu" or directory is None):
            raise ValueError("disk storage needs the CPU and a directory")
        self.storage, self.obs_dtype = storage, OBS_DTYPES[obs_dtype]
        self.directory = None if directory is None else Path(directory)
        self.store_next_obs = store_next_obs
        S, N = n_seeds, n_agents
        f32 = torch.float32
        # name -> (shape after [S, rows], dtype, value of unwritten entries)
        self._row_fields = {
            "actions": ((N, action_dim), f32, 0.0),
            "rewards": ((N,), f32, 0.0),
            "terminated": ((), torch.bool, False),
            "episode_end": ((), torch.bool, False),
            "episode_id": ((), torch.long, 0),
            "gain": ((N,), f32, 0.0),
            "gain_discount": ((), f32, 1.0),
            "has_final": ((), torch.bool, False),
        }
        self._table_fields = {"episode_table": ((N,), f32, 0.0)}
        # The rows' observations and the final ones share one tensor ``[S, R + T, N, D]``:
        # rows ``[0, R)`` (``obs``), then the episode slots ``[R, R + T)`` (``final_obs``,
        # none without store_next_obs), so that a batch's successors are one gather.
        self._obs_shape = (N, obs_dim)
        self.S = S
        self.rows_per_step: int | None = None  # E, fixed by the first add
        self.allocated = 0  # rows allocated per seed
        self.table_allocated = 0  # episode-table slots allocated per seed
        self._empty()
        if storage == "disk":
            self._map_files()
        self.pos = 0  # next row to write
        self.size = 0  # rows filled

    # ------------------------------------------------------------------------------ storage
    @property
    def obs(self) -> torch.Tensor:
        """The rows' observations ``[S, allocated, N, D]`` (a view)."""
        return self.observations[:, : self.allocated]

    @property
    def final_obs(self) -> torch.Tensor:
        """The episodes' final observations ``[S, table_allocated, N, D]`` (a view)."""
        return self.observations[:, self.allocated :]

    def nbytes(self) -> int:
        """Bytes the fields hold now (``disk``: their files' full sizes)."""
        names = (*self._row_fields, *self._table_fields, "observations")
        return sum(getattr(self, n).numel() * getattr(self, n).element_size() for n in names)

    def _fields(self) -> dict:
        """Every field but the observations: name -> (shape after [S, rows], dtype, fill)."""
        return {**self._row_fields, **self._table_fields}

    def _empty(self) -> None:
        """``memory``: every field with no rows."""
        for name, (shape, dtype, _) in self._fields().items():
            setattr(self, name, torch.empty(self.S, 0, *shape, dtype=dtype, device=self.device))
        self.observations = torch.empty(
            self.S, 0, *self._obs_shape, dtype=self.obs_dtype, device=self.device
        )
        self.allocated = self.table_allocated = 0

    def _map_files(self) -> None:
        """``disk``: every field a sparse file of its full size, mapped into memory."""
        assert self.directory is not None
        self.directory.mkdir(parents=True, exist_ok=True)
        obs_rows = self.capacity + (self.slots if self.store_next_obs else 0)
        fields = {
            name: ((self.capacity if name in self._row_fields else self.slots, *shape), dtype)
            for name, (shape, dtype, _) in self._fields().items()
        }
        fields["observations"] = ((obs_rows, *self._obs_shape), self.obs_dtype)
        for name, (shape, dtype) in fields.items():
            path = self.directory / f"{name}.bin"
            path.unlink(missing_ok=True)  # a stale file of an earlier run: start empty
            full = (self.S, *shape)
            t = torch.from_file(str(path), shared=True, size=math.prod(full), dtype=dtype)
            setattr(self, name, t.view(full))  # a sparse file reads as zeros
        self.allocated, self.table_allocated = self.capacity, self.slots

    def _grow(self, fields: dict, allocated: int, needed: int, limit: int) -> int:
        """``memory``: grow ``fields`` to hold at least ``needed`` rows (by half, at least
        ``MIN_GROWTH``, at most ``limit``); returns the rows now allocated."""
        if needed <= allocated:
            return allocated
        rows = min(limit, max(needed, allocated + max(MIN_GROWTH, allocated // 2)))
        for name, (shape, dtype, fill) in fields.items():
            old = getattr(self, name)
            new = torch.empty(self.S, rows, *shape, dtype=dtype, device=self.device)
            new[:, :allocated] = old
            if name in self._table_fields:  # unended episodes' slots are read: zero, not junk
                new[:, allocated:] = fill
            setattr(self, name, None)  # free the old storage before the next field grows
            del old
            setattr(self, name, new)
        return rows

    def _reserve(self, rows: int, id_bound: int) -> None:
        """Room for ``rows`` rows and episode ids below ``id_bound``."""
        R, T = self.allocated, self.table_allocated
        self.allocated = self._grow(self._row_fields, R, rows, self.capacity)
        self.table_allocated = self._grow(
            self._table_fields, T, min(self.slots, id_bound), self.slots
        )
        if (self.allocated, self.table_allocated) == (R, T):
            return
        # both regions move: rows [0, R) stay, the slots [R, R + T) move to [R', R' + T)
        old, R2 = self.observations, self.allocated
        T2 = self.table_allocated if self.store_next_obs else 0
        new = torch.empty(
            self.S, R2 + T2, *self._obs_shape, dtype=self.obs_dtype, device=self.device
        )
        new[:, :R] = old[:, :R]
        if self.store_next_obs:
            new[:, R2 : R2 + T] = old[:, R : R + T]
        self.observations = None
        del old
        self.observations = new

    # ------------------------------------------------------------------------------ writing
    def add(
        self,
        obs: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        next_obs: torch.Tensor,
        terminated: torch.Tensor,
        episode_end: torch.Tensor,
        episode_id: torch.Tensor,
        gain: torch.Tensor | None = None,
        gain_discount: torch.Tensor | None = None,
        last: bool = True,
        any_ended: bool | None = None,
        id_bound: int | None = None,
    ) -> None:
        """Write one step of ``E`` env copies per seed: tensors ``[S, E, ...]`` as in Batch
        (``gain`` None: 0, ``gain_discount`` None: 1).

        ``next_obs`` is each row's true successor (the env's final observation where the
        episode ended). ``last``: no step follows this one before the buffer is sampled (the
        rollout's last step), so its rows keep their successors in the table; False for every
        earlier step of a rollout, whose successors the next ``add`` writes. ``any_ended``:
        whether ``episode_end`` has a True entry, where the caller knows (False skips the
        table write). ``id_bound``: a number above every id in ``episode_id`` (None: computed,
        a host sync).
        """
        E = obs.shape[1]
        if self.capacity < E:
            raise ValueError(f"buffer capacity {self.capacity} is below one step's {E} rows")
        if self.rows_per_step is None:
            self.rows_per_step = E
        elif self.rows_per_step != E:
            raise ValueError(f"a step of {E} rows into a buffer of {self.rows_per_step}-row steps")
        if id_bound is None:
            id_bound = int(episode_id.max()) + 1 if episode_id.numel() else 0
        self._reserve(min(self.capacity, self.pos + E), id_bound)
        if self.pos + E <= self.capacity:  # no wrap: a slice copy, not a scatter
            rows: slice | torch.Tensor = slice(self.pos, self.pos + E)
        else:
            rows = (self.pos + torch.arange(E, device=self.device)) % self.capacity
        self.obs[:, rows] = obs
        self.actions[:, rows] = actions
        self.rewards[:, rows] = rewards
        self.terminated[:, rows] = terminated
        self.episode_end[:, rows] = episode_end
        self.episode_id[:, rows] = episode_id
        self.gain[:, rows] = 0.0 if gain is None else gain
        self.gain_discount[:, rows] = 1.0 if gain_discount is None else gain_discount
        if self.store_next_obs:
            final = torch.ones_like(episode_end) if last else episode_end
            self.has_final[:, rows] = final
            s = torch.arange(self.S, device=self.device).unsqueeze(1)
            slots = episode_id % self.slots
            # only final rows write: a running episode must not overwrite the slot of an
            # older one whose rows are still here (ids C apart); masked, as in finish_episodes
            if last:
                self.final_obs[s, slots] = next_obs.to(self.obs_dtype)
            elif any_ended is not False:
                current = self.final_obs[s, slots]
                view = final.view(*final.shape, *([1] * (next_obs.dim() - 2)))
                self.final_obs[s, slots] = torch.where(view, next_obs.to(self.obs_dtype), current)
        self.pos = (self.pos + E) % self.capacity
        self.size = min(self.size + E, self.capacity)

    def finish_episodes(self, ended: torch.Tensor, episode_id: torch.Tensor, returns: torch.Tensor):
        """Record the discounted returns ``[S, E, N]`` of the episodes ``episode_id`` ``[S, E]``
        that ended (``ended`` ``[S, E]`` bool); their rows must have been added."""
        s = torch.arange(ended.shape[0], device=self.device).unsqueeze(1)
        slots = episode_id % self.slots
        # A masked write rather than indexing by ended.nonzero(): no host sync per step.
        current = self.episode_table[s, slots]
        self.episode_table[s, slots] = torch.where(ended.unsqueeze(-1), returns, current)

    # ------------------------------------------------------------------------------ reading
    def sample(self, batch_size: int, generators: Sequence[torch.Generator]) -> Batch:
        """``batch_size`` rows per seed, uniformly with replacement (seed s uses generators[s])."""
        return next(self.sample_batches(1, batch_size, generators))

    def sample_batches(
        self,
        n_batches: int,
        batch_size: int,
        generators: Sequence[torch.Generator],
        max_rows: int = 1 << 14,
    ) -> Iterator[Batch]:
        """The batches of ``n_batches`` calls of
        [`sample`][cptmarl.agents.replay.ReplayBuffer.sample] (the same draws, in the same
        order), gathered together: one gather per field for every chunk of batches of at
        most ``max_rows`` rows in all, instead of one per batch. The buffer must not change
        while the batches are used (a chunk is gathered when its first batch is asked for)."""
        S = len(generators)
        per_chunk = max(1, max_rows // (S * batch_size))
        s = torch.arange(S, device=self.device).view(1, S, 1)
        for start in range(0, n_batches, per_chunk):
            k = min(per_chunk, n_batches - start)
            idx = torch.stack(
                [
                    torch.stack(
                        [
                            torch.randint(self.size, (batch_size,), generator=g, device=self.device)
                            for _ in range(k)
                        ]
                    )
                    for g in generators
                ],
                dim=1,
            )  # [k, S, B]: batch-major, so that batch u is a contiguous [S, B, ...] block
            fields = self._gather(s, idx)
            for u in range(k):
                yield Batch(**{name: f[u] for name, f in fields.items()})

    def _gather(self, s: torch.Tensor, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        """Every Batch field of rows ``idx`` (``[k, S, B]``) of seeds ``s`` (``[1, S, 1]``)."""
        slots = self.episode_id[s, idx] % self.slots
        obs = self.observations[s, idx]
        if self.store_next_obs:
            # a final row's successor is its episode's slot, the others' the row E later
            succ = (idx + self.rows_per_step) % self.capacity
            where = torch.where(self.has_final[s, idx], self.allocated + slots, succ)
            next_obs = self.observations[s, where]
        else:
            next_obs = obs
        if self.obs_dtype != torch.float32:
            obs, next_obs = obs.float(), next_obs.float()
        return {
            "obs": obs,
            "actions": self.actions[s, idx],
            "rewards": self.rewards[s, idx],
            "next_obs": next_obs,
            "terminated": self.terminated[s, idx],
            "episode_end": self.episode_end[s, idx],
            "episode_return": self.episode_table[s, slots],
            "gain": self.gain[s, idx],
            "gain_discount": self.gain_discount[s, idx],
        }

    def rows(self, seed: int, idx: torch.Tensor) -> Batch:
        """The rows ``idx`` ``[B]`` of seed ``seed`` as a Batch of one seed (``[1, B, ...]``):
        what a sample that drew them returns."""
        s = torch.tensor([seed], device=self.device).view(1, 1, 1)
        fields = self._gather(s, idx.to(self.device).view(1, 1, -1))
        return Batch(**{name: f[0] for name, f in fields.items()})

    def newest_obs(self, n: int) -> torch.Tensor:
        """The observations ``[S, n, N, D]`` of the ``n`` rows written last, oldest first."""
        if not 0 < n <= self.size:
            raise ValueError(f"asked for the newest {n} rows of {self.size}")
        rows = (self.pos - n + torch.arange(n, device=self.device)) % self.capacity
        return self.obs[:, rows].float()

    # ------------------------------------------------------------------------------ state
    # Checkpointing: only the filled rows travel, each field as one compact CPU tensor.
    _FIELDS = ("obs", "actions", "rewards", "terminated", "episode_end", "episode_id")
    #: fields added later: a checkpoint written before them restores their defaults
    _NEWER_FIELDS = {"gain": 0.0, "gain_discount": 1.0}
    #: 2: each observation once, successors of final rows in ``final_obs`` (by episode slot);
    #: 1 (no ``layout`` key): ``obs`` and ``next_obs`` of every row
    LAYOUT = 2

    def state_dict(self) -> dict:
        """Filled rows ``[:, :size]`` of every field, and the episode-table slots ever written.

        Rows fill from 0 and wrap only when the ring is full, so ``[:, :size]`` is exactly the
        filled part. Slices are cloned: saving a view would save the whole ring's storage. The
        tables are written at ``id % episode_slots`` for ids below the largest id in the rows,
        so their first ``min(episode_slots, max id + 1)`` slots hold everything a sample can
        read; the rest is still at its default, as in a fresh buffer. Observations keep their
        dtype.
        """
        rows = slice(0, self.size)
        names = (*self._FIELDS, *self._NEWER_FIELDS, "has_final")
        state = {n: getattr(self, n)[:, rows].to("cpu", copy=True).contiguous() for n in names}
        used = 0
        if self.size:
            used = min(self.slots, int(self.episode_id[:, rows].max()) + 1)
        for name in (*self._table_fields, *(("final_obs",) if self.store_next_obs else ())):
            state[name] = getattr(self, name)[:, :used].to("cpu", copy=True).contiguous()
        state.update(pos=self.pos, size=self.size, layout=self.LAYOUT, episode_slots=self.slots)
        state["rows_per_step"] = self.rows_per_step
        return state

    def load_state_dict(self, state: dict, rows_per_step: int | None = None) -> None:
        """Restore [`state_dict`][cptmarl.agents.replay.ReplayBuffer.state_dict]'s rows, also
        of the layout before observations were stored once (``next_obs`` beside ``obs``): its
        successors are converted, exactly or not at all (ValueError). ``rows_per_step``: the
        run's env copies ``E``, needed for that conversion (newer states carry it)."""
        size, pos = int(state["size"]), int(state["pos"])
        if not (0 <= size <= self.capacity and 0 <= pos < max(self.capacity, 1)):
            raise ValueError(f"buffer state of {size} rows does not fit capacity {self.capacity}")
        legacy = "layout" not in state
        E = state.get("rows_per_step") or rows_per_step
        if size and E is None:
            raise ValueError("the buffer state does not say how many rows a step wrote")
        self.rows_per_step = E
        ids = state["episode_id"]
        id_bound = int(ids.max()) + 1 if ids.numel() else 0
        if self.storage == "memory":  # start from nothing: only the saved rows are allocated
            self._empty()
        else:  # fresh sparse files: the tables read as zeros again
            self._map_files()
        self._reserve(size, id_bound)
        self.pos, self.size = pos, size
        rows = slice(0, size)
        for name in self._FIELDS:
            getattr(self, name)[:, rows] = state[name].to(self.device)
        for name in self._NEWER_FIELDS:
            if name in state:
                getattr(self, name)[:, rows] = state[name].to(self.device)
        # the tables' slots of the rows' episodes, moved where the ring size differs (layout
        # 1 and older states: ``capacity`` slots; version 1 saved the whole table)
        saved_slots = int(state.get("episode_slots", self.capacity))
        s = torch.arange(self.S, device=self.device).unsqueeze(1)
        ids = self.episode_id[:, rows]
        tables = ["episode_table"]
        if self.store_next_obs and not legacy:
            self.has_final[:, rows] = state["has_final"].to(self.device)
            tables.append("final_obs")
        for name in tables:
            saved = state[name].to(self.device)
            if saved_slots == self.slots:
                getattr(self, name)[:, : saved.shape[1]] = saved
            elif size:
                getattr(self, name)[s, ids % self.slots] = saved[s, ids % saved_slots]
        if self.store_next_obs and legacy:
            self._convert_next_obs(state["next_obs"].to(self.device))

    @torch.no_grad()
    def _convert_next_obs(self, next_obs: torch.Tensor) -> None:
        """Layout 1 -> 2: rows whose stored successor is the observation at ``p + E`` derive it
        from there; the others (an episode's last row, the newest step) keep it in their
        episode's slot. Raises ValueError unless every row's successor comes back bit for bit
        (two rows of one episode needing different slots, or float16 storage)."""
        size, E, C = self.size, self.rows_per_step, self.capacity
        if not size:
            return
        p = torch.arange(size, device=self.device)
        succ = (p + E) % C
        newest = ((self.pos - p - 1) % C) < E  # the last step written: no successor yet
        unwritten = succ >= size
        derived = self.obs[:, succ.clamp(max=size - 1)]
        same = (derived == next_obs).flatten(2).all(-1)
        final = ~same | newest | unwritten
        self.has_final[:, :size] = final
        s = torch.arange(self.S, device=self.device).unsqueeze(1).expand(-1, size)
        slots = self.episode_id[:, :size] % self.slots
        self.final_obs[s[final], slots[final]] = next_obs[final].to(self.obs_dtype)
        back = self._gather(s[:, :1].reshape(1, -1, 1), p.expand(self.S, -1).unsqueeze(0))
        if not torch.equal(back["next_obs"][0], next_obs):
            raise ValueError(
                "the checkpoint's replay rows do not convert exactly to the layout that stores "
                "each observation once"
            )
