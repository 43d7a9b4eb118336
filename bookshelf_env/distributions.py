"""Named test distributions: the paper's instance generator and shifts of it that a robot meets.

Every figure trained on the paper's generator and tested on it says nothing about a shelf that is
not the one trained on (the paper's open problem). Each preset here is a :class:`GeneratorConfig`
with a name and a version; instances are drawn from the same test seeds as the paper's
(``TEST_SEED_OFFSET + seed + i``), so every shifted set is reproducible and a record names the
preset and version it was drawn from. A preset's parameters never change under its version: a
changed preset is a new version.

=========  =======  ==============================================================================
name       version  what differs from the paper's generator (N stored books)
=========  =======  ==============================================================================
paper      1        nothing: widths 10–40 px, heights 50–90 px, shelf (40 + 4)(N + 1) x 110 px
wide       1        widths 30–50 px; the shelf derived from them as the paper's is, (50 + 4)(N + 1)
                    x 110 px (216 px wide at N = 3): wider books on a wider shelf
tall       1        heights 80–100 px in the paper's 110 px tall shelf (10 px of headroom, not 20)
narrow     1        the paper's books on a shelf (40 + 1)(N + 1) px wide (164 px at N = 3, not 176):
                    less free width
tilted     1        starting tilts up to 1.5 rad (paper 1.2) and no all-straight scene kept (the
                    paper keeps 10 %): more leaning and lying books
=========  =======  ==============================================================================

A shelf is not part of Θ: a learner that reads Θ alone does not see a wider or narrower shelf, the
solvers do (their models are built per shelf).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bookshelf_env.generator import GeneratorConfig
from bookshelf_env.geometry import Shelf


@dataclass(frozen=True)
class TestDistribution:
    """A named, versioned instance distribution: the generator's settings as a function of N."""

    __test__ = False  # not a pytest test class, whatever its name says

    name: str
    version: int
    description: str
    settings: Callable[[int], dict[str, Any]]  # N -> GeneratorConfig keyword arguments

    @property
    def id(self) -> str:
        """``name@vVERSION``, the label records and run identities carry ("wide@v1")."""
        return f"{self.name}@v{self.version}"

    def config(self, n_books: int) -> GeneratorConfig:
        """The generator of this distribution at ``n_books`` stored books.

        Raises:
            ValueError: the distribution cannot be drawn at this N (its books cannot fit its shelf),
                naming the distribution and what the generator refused.
        """
        try:
            return GeneratorConfig(n_books=n_books, **self.settings(n_books))
        except ValueError as e:
            raise ValueError(f"test distribution {self.id} cannot be drawn at N = {n_books}: {e}") from None


def _paper_shelf_height() -> float:
    return GeneratorConfig().resolved_shelf.height


DISTRIBUTIONS: dict[str, TestDistribution] = {
    d.name: d
    for d in (
        TestDistribution("paper", 1, "the paper's generator", lambda n: {}),
        TestDistribution(
            "wide",
            1,
            "books 30-50 px wide on the shelf derived from them, (50 + 4)(N + 1) px",
            lambda n: {"width_range": (30, 50)},
        ),
        TestDistribution(
            "tall",
            1,
            "books 80-100 px tall in the paper's 110 px shelf",
            lambda n: {
                "height_range": (80, 100),
                "shelf": Shelf(float((40 + 4) * (n + 1)), _paper_shelf_height()),
            },
        ),
        TestDistribution(
            "narrow",
            1,
            "the paper's books on a shelf (40 + 1)(N + 1) px wide",
            lambda n: {"shelf": Shelf(float((40 + 1) * (n + 1)), _paper_shelf_height())},
        ),
        TestDistribution(
            "tilted",
            1,
            "starting tilts up to 1.5 rad, no all-straight scene kept",
            lambda n: {"max_tilt": 1.5, "straight_accept_probability": 0.0},
        ),
    )
}


def test_distribution(name: str) -> TestDistribution:
    """The preset called ``name``.

    Raises:
        ValueError: no preset has that name (the message lists those that do).
    """
    try:
        return DISTRIBUTIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown test distribution {name!r}; the presets are {sorted(DISTRIBUTIONS)} "
            "(bookshelf_env.distributions)"
        ) from None


test_distribution.__test__ = False  # type: ignore[attr-defined]
