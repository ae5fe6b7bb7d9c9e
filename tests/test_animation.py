"""Animation (analysis.animation, `ballplate animate`): geometry signs, a few frames to GIF and MP4."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from ballplate_cli.analysis import animation as AN
from ballplate_cli.cli import app
from ballplate_cli.loop.scenario import make_scenario
from ballplate_cli.loop.simulation import simulate
from ballplate_cli.model.plant import linear_matrices


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    simulate(make_scenario(kind="feedforward", period=6.0, duration=3.0)).save(d / "trajectory.npz")
    return d


def test_tilt_signs_follow_the_linear_model(run_dir):
    """beta > 0 accelerates the ball towards +x (A[1, 2] > 0), so it must lower the +x edge;
    gamma > 0 accelerates it towards -y (A[5, 6] < 0), so it must raise the +y edge."""
    A, _ = linear_matrices()
    anim = AN.PlateAnimator(AN.load_run(run_dir), dpi=20)
    h = anim.h_plate
    for beta, gamma in [(0.1, 0.0), (0.0, 0.1)]:
        _, R = anim.rotation(beta, gamma)
        px, mx = R @ [0.2, 0, h], R @ [-0.2, 0, h]
        py, my = R @ [0, 0.2, h], R @ [0, -0.2, h]
        if beta:
            assert np.sign(mx[2] - px[2]) == np.sign(A[1, 2]) == 1
            assert py[2] == pytest.approx(my[2])
        else:
            assert np.sign(py[2] - my[2]) == -np.sign(A[5, 6]) == 1
        assert np.allclose(R @ R.T, np.eye(3))


def test_frame_times():
    traj = type("T", (), {"t": np.array([0.0, 2.05])})()
    np.testing.assert_allclose(AN.frame_times(traj, fps=2, speed=1.0), [0, 0.5, 1, 1.5, 2, 2.05])
    np.testing.assert_allclose(AN.frame_times(traj, fps=1, speed=2.0), [0, 2, 2.05])
    with pytest.raises(ValueError, match="--fps"):
        AN.frame_times(traj, fps=0)


def test_frames_move_with_time(run_dir):
    anim = AN.PlateAnimator(AN.load_run(run_dir), dpi=50)
    a, b = anim.draw(0.0), anim.draw(2.5)
    assert a.shape == (320, 640, 3) and a.dtype == np.uint8
    assert np.mean(np.any(a != b, axis=2)) > 0.002  # ball, trace, plate, bars and clock moved
    again = anim.draw(0.0)
    np.testing.assert_array_equal(a, again)  # the cached background leaves nothing behind


def test_gif_and_mp4(run_dir, tmp_path):
    from PIL import Image

    gif = AN.render_animation(run_dir, tmp_path / "run.gif", fps=10, max_frames=3, progress=False)
    with Image.open(gif) as im:
        assert im.size == (640, 320) and im.n_frames == 3
    import imageio_ffmpeg

    mp4 = AN.render_animation(run_dir, tmp_path / "run.mp4", fps=10, max_frames=3, progress=False)
    frames = imageio_ffmpeg.read_frames(str(mp4))
    meta = next(frames)
    assert meta["size"] == (1280, 640) and meta["fps"] == 10.0
    assert len(list(frames)) == 3


def test_cli_animate(run_dir, tmp_path):
    runner = CliRunner()
    out = tmp_path / "a.gif"
    res = runner.invoke(app, ["animate", str(run_dir), "--out", str(out), "--fps", "2",
                              "--speed", "1"])
    assert res.exit_code == 0, res.output
    assert out.is_file() and "wrote" in res.output
    res = runner.invoke(app, ["animate", str(tmp_path / "nothing"), "--out", str(out)])
    assert res.exit_code == 2 and "no trajectory.npz" in res.output
    res = runner.invoke(app, ["animate", str(run_dir), "--out", str(tmp_path / "a.avi")])
    assert res.exit_code == 2 and "allowed: .mp4, .gif" in res.output
