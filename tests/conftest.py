"""Shared fixtures: a few seeded instances and hand-made scenes with known answers."""

import numpy as np
import pytest

from bookshelf_env import Book, Instance, Shelf, sample_instance


@pytest.fixture(scope="session")
def instances() -> list[Instance]:
    """200 seeded N = 3 instances (seeds 0..199)."""
    return [sample_instance(np.random.default_rng(seed)) for seed in range(200)]


@pytest.fixture
def upright_scene() -> tuple[Instance, np.ndarray]:
    """Three upright books with room for a fourth; the placement adds it upright in the gap."""
    stored = (Book(20, 60), Book(30, 80), Book(25, 70))
    poses = np.array([[-70.0, 30.0, 0.0], [-30.0, 40.0, 0.0], [10.0, 35.0, 0.0]])
    instance = Instance(Shelf(), stored, poses, Book(30, 70))
    placement = np.vstack([poses, [60.0, 35.0, 0.0]])
    return instance, placement
