"""A pool of seeded instances, generated once: an env reset becomes a lookup instead of a settle.

The instance of seed s in a pool is exactly ``sample_instance(np.random.default_rng(s), config)``,
the instance ``env.reset(seed=s)`` gives without a pool. Generating one costs about 14 ms (73 per
second on the 2-core machine), which dominated the env's reset + step; a pool lookup costs
microseconds. A pool is saved as a compressed ``.npz`` of plain float and int arrays and a JSON
string of the generator config (read with ``allow_pickle=False``; no pickle anywhere):

    pool = InstancePool.generate(range(1500))        # seeds 0..1499, N = 3, about 20 s
    pool.save("pool_n3_1500.npz")
    env = gym.make("BookPlace-v0", instance_pool="pool_n3_1500.npz")
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from bookshelf_env.generator import GeneratorConfig, sample_instance
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance

POOL_FORMAT = "bookplace-instance-pool-1"  # the .npz layout below; bump it when the layout changes
_KEYS = ("format", "seeds", "sizes", "stored_poses", "before_placement", "shelf", "generator_config")


def config_fingerprint(config: GeneratorConfig) -> str:
    """The generator config as canonical JSON (the shelf resolved), so equal distributions compare equal."""
    return json.dumps(asdict(replace(config, shelf=config.resolved_shelf)), sort_keys=True)


class InstancePool:
    """Instances by seed, held in memory; their Θ precomputed as float32 observations.

    Attributes:
        seeds: (K,) int64, the seed of each entry, all different.
        instances: the K instances, in the order of ``seeds``.
        generator_config: the JSON of the config that generated them (:func:`config_fingerprint`),
            or "" for instances of unknown origin.
        thetas: (K, 5N+2) float32, each instance's observation Θ (read-only).
    """

    def __init__(
        self, seeds: Iterable[int], instances: Sequence[Instance], generator_config: str = ""
    ) -> None:
        self.seeds = np.array([int(s) for s in seeds], dtype=np.int64)
        self.instances = tuple(instances)
        if len(self.instances) == 0 or len(self.seeds) != len(self.instances):
            raise ValueError(
                f"an InstancePool needs one seed per instance and at least one, got {len(self.seeds)} "
                f"seeds for {len(self.instances)} instances"
            )
        if len(set(self.seeds.tolist())) != len(self.seeds):
            raise ValueError("an InstancePool's seeds must all be different")
        first = self.instances[0]
        for seed, inst in zip(self.seeds.tolist(), self.instances, strict=True):
            if not isinstance(inst, Instance):
                raise TypeError(f"pool entry of seed {seed} is a {type(inst).__name__}, not an Instance")
            if inst.n_books != first.n_books or inst.shelf != first.shelf:
                raise ValueError(
                    f"an InstancePool holds one N and shelf: seed {seed} has N = {inst.n_books} on "
                    f"{inst.shelf}, seed {int(self.seeds[0])} N = {first.n_books} on {first.shelf}"
                )
        self.generator_config = generator_config
        self.thetas = np.stack([inst.theta for inst in self.instances]).astype(np.float32)
        self.seeds.setflags(write=False)
        self.thetas.setflags(write=False)
        self._row = {s: i for i, s in enumerate(self.seeds.tolist())}

    @classmethod
    def generate(
        cls, seeds: Iterable[int], config: GeneratorConfig | None = None, progress: bool = False
    ) -> InstancePool:
        """``sample_instance(np.random.default_rng(s), config)`` for every seed s (ints >= 0)."""
        config = config or GeneratorConfig()
        seeds = [int(s) for s in seeds]
        if any(s < 0 for s in seeds):
            raise ValueError(f"pool seeds must be ints >= 0, got {min(seeds)}")
        if progress:
            from tqdm import tqdm

            seeds_iter: Iterable[int] = tqdm(seeds, desc="instance pool", unit="inst")
        else:
            seeds_iter = seeds
        instances = [sample_instance(np.random.default_rng(s), config) for s in seeds_iter]
        return cls(seeds, instances, config_fingerprint(config))

    def __len__(self) -> int:
        return len(self.instances)

    @property
    def n_books(self) -> int:
        """N of every instance in the pool."""
        return self.instances[0].n_books

    @property
    def shelf(self) -> Shelf:
        """The shelf of every instance in the pool."""
        return self.instances[0].shelf

    def row_of(self, seed: int) -> int | None:
        """The entry of ``seed``, or None when the pool does not hold it."""
        return self._row.get(int(seed))

    def check_fits(self, n_books: int, config: GeneratorConfig, source: str = "the pool") -> None:
        """Raise ValueError, naming what differs, unless the pool's instances are what an env of
        ``n_books`` generating with ``config`` would give for the same seeds."""
        if self.n_books != n_books:
            raise ValueError(
                f"instance_pool {source} holds instances of N = {self.n_books} stored books; this env "
                f"has n_books = {n_books} (make a pool with GeneratorConfig(n_books={n_books}))"
            )
        if self.shelf != config.resolved_shelf:
            raise ValueError(
                f"instance_pool {source} holds instances on {self.shelf}; this env's shelf is "
                f"{config.resolved_shelf}"
            )
        if self.generator_config and self.generator_config != config_fingerprint(config):
            mine, theirs = json.loads(config_fingerprint(config)), json.loads(self.generator_config)
            diff = sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))
            raise ValueError(
                f"instance_pool {source} was generated with another GeneratorConfig (fields {diff} "
                "differ): its seeds would not give this env's instances"
            )

    def save(self, path: str | os.PathLike) -> Path:
        """Write the pool as a compressed ``.npz`` (appended to the name if missing); returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        has_before = all(inst.before_placement is not None for inst in self.instances)
        n = self.n_books
        before = (
            np.stack([inst.before_placement for inst in self.instances])
            if has_before
            else np.full((len(self), n + 1, 3), np.nan)
        )
        np.savez_compressed(
            path,
            format=np.array(POOL_FORMAT),
            seeds=self.seeds,
            sizes=np.stack([inst.sizes for inst in self.instances]),
            stored_poses=np.stack([inst.stored_poses for inst in self.instances]),
            before_placement=before,
            shelf=np.array([self.shelf.width, self.shelf.height]),
            generator_config=np.array(self.generator_config),
        )
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> InstancePool:
        """A pool written by :meth:`save`.

        Raises:
            FileNotFoundError: no file at ``path``, with how to make one.
            ValueError: the file is not a pool of this format.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"instance_pool file {str(path)!r} does not exist; write one with "
                f"bookshelf_env.InstancePool.generate(range(1500)).save({str(path)!r})"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = [k for k in _KEYS if k not in data.files]
                if missing:
                    raise ValueError(f"it lacks the arrays {missing}")
                if str(data["format"]) != POOL_FORMAT:
                    raise ValueError(f"its format is {str(data['format'])!r}, not {POOL_FORMAT!r}")
                arrays = {k: data[k] for k in _KEYS}
        except (OSError, ValueError, zipfile.BadZipFile) as e:  # what np.load raises for a non-.npz
            raise ValueError(
                f"{str(path)!r} is not an instance pool written by InstancePool.save: {e}"
            ) from e
        shelf = Shelf(*(float(v) for v in arrays["shelf"]))
        instances = []
        for sizes, poses, before in zip(
            arrays["sizes"], arrays["stored_poses"], arrays["before_placement"], strict=True
        ):
            books = [Book(float(w), float(h)) for w, h in sizes]
            known = None if np.isnan(before).any() else before
            instances.append(Instance(shelf, tuple(books[:-1]), poses, books[-1], known))
        return cls(arrays["seeds"].tolist(), instances, str(arrays["generator_config"]))
