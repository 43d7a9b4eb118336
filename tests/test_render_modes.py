"""render_mode="human" (the human extra, pygame) on a headless machine, and RecordVideo's frames."""

import gymnasium as gym
import numpy as np
import pytest

import bookshelf_env  # noqa: F401  (registers BookPlace-v0)


def test_human_mode_shows_every_reset_and_step_in_a_headless_window(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("BookPlace-v0", render_mode="human")
    assert "human" in env.metadata["render_modes"]
    env.reset(seed=0)
    window = env.unwrapped._window
    assert window.is_open  # reset drew the first frame
    import pygame

    frame = pygame.surfarray.array3d(pygame.display.get_surface())
    assert frame.shape[2] == 3 and frame.any()
    _, reward, *_ = env.step(np.zeros(12, dtype=np.float32))
    assert reward == -2.0 and env.render() is None  # human mode draws, it returns nothing
    env.close()
    assert not window.is_open


def test_human_mode_without_pygame_names_the_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pygame", None)
    env = gym.make("BookPlace-v0", render_mode="human")
    with pytest.raises(ImportError, match=r"bookplace\[human\]"):
        env.reset(seed=0)


def test_an_unknown_render_mode_is_refused():
    with pytest.raises(ValueError, match="'rgb_array' or 'human'"):
        bookshelf_env.BookPlaceEnv(render_mode="ansi")


def test_record_video_writes_an_episode(tmp_path):
    pytest.importorskip("moviepy")
    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(
        gym.make("BookPlace-v0", render_mode="rgb_array"), str(folder), episode_trigger=lambda i: True
    )
    for seed in (0, 1):  # one-step episodes: a video each
        env.reset(seed=seed)
        env.step(np.zeros(12, dtype=np.float32))
    env.close()
    videos = sorted(folder.iterdir())
    assert [p.suffix for p in videos] == [".mp4", ".mp4"] and all(p.stat().st_size > 0 for p in videos)
