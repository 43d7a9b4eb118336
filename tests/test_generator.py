import numpy as np
import pytest

from bookshelf_env import GeneratorConfig, sample_instance
from bookshelf_env.generator import GenerationError


def test_the_same_seed_gives_the_same_instance():
    a = sample_instance(np.random.default_rng(7))
    b = sample_instance(np.random.default_rng(7))
    assert a == b


def test_different_seeds_give_different_instances():
    thetas = {tuple(sample_instance(np.random.default_rng(s)).theta.round(6)) for s in range(10)}
    assert len(thetas) == 10


def test_instances_obey_the_recipe(instances):
    cfg = GeneratorConfig()
    for inst in instances:
        assert inst.n_books == 3 and inst.shelf.width == 176 and inst.shelf.height == 110
        assert np.all(np.diff(inst.stored_poses[:, 0]) >= 0), "stored books are indexed left to right"
        assert np.all(np.abs(inst.stored_poses[:, 2]) <= np.pi / 2)
        assert abs(inst.before_placement[-1, 2]) <= cfg.max_removed_tilt
        for book in (*inst.stored, inst.in_hand):
            assert 10 <= book.width <= 40 and 50 <= book.height <= 90
            assert float(book.width).is_integer() and float(book.height).is_integer()


def test_the_removed_book_was_the_most_upright(instances):
    for inst in instances[:50]:
        tilts = np.abs(inst.before_placement[:, 2])
        assert tilts[-1] == tilts.min()


def test_modes_vary_across_instances(instances):
    theta = np.concatenate([inst.stored_poses[:, 2] for inst in instances])
    lying = np.abs(np.abs(theta) - np.pi / 2) < 0.05
    upright = np.abs(theta) < 0.05
    leaning = ~lying & ~upright
    assert lying.mean() > 0.1 and upright.mean() > 0.1 and leaning.mean() > 0.05


@pytest.mark.parametrize("n_books", [2, 4, 5, 6])
def test_other_shelf_sizes_work(n_books):
    cfg = GeneratorConfig(n_books=n_books)
    inst = sample_instance(np.random.default_rng(0), cfg)
    assert inst.n_books == n_books
    assert inst.theta.shape == (5 * n_books + 2,)
    assert inst.shelf.width == 44 * (n_books + 1)


def test_bad_configs_are_refused_with_the_field_named():
    with pytest.raises(ValueError, match="n_books"):
        GeneratorConfig(n_books=0)
    with pytest.raises(ValueError, match="straight_accept_probability"):
        GeneratorConfig(straight_accept_probability=1.5)
    from bookshelf_env import Shelf

    with pytest.raises(ValueError, match="cannot hold"):
        GeneratorConfig(shelf=Shelf(100.0, 110.0))


def test_an_impossible_budget_raises_generation_error():
    cfg = GeneratorConfig(max_removed_tilt=1e-12, max_attempts=3)
    with pytest.raises(GenerationError):
        sample_instance(np.random.default_rng(0), cfg)


def test_sample_instance_wants_a_generator():
    with pytest.raises(TypeError, match="default_rng"):
        sample_instance(0)
