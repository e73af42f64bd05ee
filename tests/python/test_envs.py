"""crane3d.envs: the Gymnasium environment crane3d/Transfer-v0 and its vector form.

References: Gymnasium's own environment checker; its SyncVectorEnv over single
environments (an independent implementation of seeding and next-step autoreset) for the
vector environment; crane3d.simulate (CVODES, another integrator) for the dynamics; eq. (4)
in closed form for the observation; the reward and the episode ends as documented."""

import math

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import crane3d  # noqa: E402
from crane3d.envs import ENV_ID, CraneTransferEnv, CraneTransferVectorEnv  # noqa: E402


def test_registered_and_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    assert ENV_ID == "crane3d/Transfer-v0" and ENV_ID in gym.registry
    for mode in (None, "rgb_array"):
        env = gym.make(ENV_ID, render_mode=mode)
        assert isinstance(env.unwrapped, CraneTransferEnv)
        check_env(env.unwrapped, skip_render_check=mode is None)
        env.close()
    check_env(
        gym.make(ENV_ID, measurement_noise={"pos": 5e-4, "angle": math.radians(0.1)}).unwrapped
    )


def test_spaces():
    env = CraneTransferEnv()
    assert env.observation_space.shape == (10,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, [-1, -1])
    np.testing.assert_array_equal(env.action_space.high, [1, 1])
    # the target entries span the workspace
    np.testing.assert_array_equal(env.observation_space.low[8:], [0, 0])
    np.testing.assert_allclose(env.observation_space.high[8:], [1, 0.8], rtol=1e-7)


def _encoder_x(x):
    return np.arcsin(np.sin(x[2]) / np.cos(x[3]))


def test_dynamics_observation_and_reward_from_independent_routes():
    """A fixed action sequence: the states equal crane3d.simulate (CVODES) with
    u = 30 N * a; the observation is (x_M, y_M, beta_x, beta_y) by eq. (4) in closed
    form, its differences over dt, the target; the reward is the documented formula."""
    env = CraneTransferEnv()
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(0)
    A = rng.uniform(-1, 1, (60, 2)).astype(np.float32)
    xs, obs_all, rewards = [info["state"]], [obs], []
    for a in A:
        obs, r, term, trunc, info = env.step(a)
        assert not (term or trunc)
        xs.append(info["state"])
        obs_all.append(obs)
        rewards.append(r)
    xs = np.array(xs)
    t = np.arange(len(A) + 1) * 0.02
    ref = crane3d.simulate(env.task.crane, xs[0], t, 30.0 * A.astype(np.float64), rtol=1e-10)
    assert np.abs(xs - ref.x).max() < 2e-5
    assert np.abs(xs[-1, :2] - xs[0, :2]).max() > 1e-2  # it moved
    target = info["target"]
    p = env.task.crane.params
    for k in range(1, len(xs)):
        x, o = xs[k], obs_all[k]
        y = np.array([x[0], x[1], _encoder_x(x), x[3]])
        y_prev = np.array([xs[k - 1][0], xs[k - 1][1], _encoder_x(xs[k - 1]), xs[k - 1][3]])
        np.testing.assert_allclose(o[:4], y, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(o[4:8], (y - y_prev) / 0.02, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(o[8:], target, rtol=1e-7)
        a = A[k - 1].astype(np.float64)
        expected = -0.02 * (
            np.linalg.norm(x[:2] - target) + p.rope_length * np.hypot(y[2], y[3]) + 0.01 * a @ a
        )
        assert rewards[k - 1] == pytest.approx(expected, rel=1e-12)


def test_terminates_at_target_still_and_off_the_rails():
    env = CraneTransferEnv()
    # at rest on the target: done at once
    env.reset(seed=0, options={"start": (0.4, 0.3), "target": (0.4, 0.3)})
    _, r, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert term and not trunc and info["at_target"]
    assert r == 0.0
    # a full push: off the rails, with the penalty
    env.reset(seed=0, options={"start": (0.95, 0.4), "target": (0.1, 0.4)})
    for _ in range(1000):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert term and not trunc and not info["at_target"]
    assert info["state"][0] > 1.2
    assert r < -10
    # nowhere near: truncated at the time limit
    env = CraneTransferEnv(time_limit=0.5)
    env.reset(seed=1)
    for k in range(25):
        _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
        assert not term and trunc == (k == 24)


def test_a_pd_controller_on_the_observation_completes_the_task():
    """The task is achievable from the observation alone, and the episode ends there."""
    env = CraneTransferEnv(time_limit=20.0)
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        for _ in range(1000):
            e = obs[:2] - obs[8:]
            a = np.clip(-40 * e - 10 * obs[4:6] + 10 * obs[2:4] + 0.5 * obs[6:8], -1, 1)
            obs, _, term, trunc, info = env.step(a.astype(np.float32))
            if term or trunc:
                break
        assert term and info["at_target"], (seed, info)


def test_seeds_and_starts():
    env = CraneTransferEnv()
    o1, _ = env.reset(seed=11)
    o2, _ = env.reset(seed=11)
    o3, _ = env.reset(seed=12)
    np.testing.assert_array_equal(o1, o2)
    assert np.abs(o1 - o3).max() > 1e-3
    starts = np.array([env.reset(seed=s)[1]["state"][:2] for s in range(200)])
    assert starts[:, 0].min() >= 0 and starts[:, 0].max() <= 1
    assert starts[:, 1].min() >= 0 and starts[:, 1].max() <= 0.8
    assert starts[:, 0].std() > 0.2  # spread over the workspace


def test_render_draws_the_crane():
    env = CraneTransferEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"start": (0.1, 0.1), "target": (0.9, 0.7)})
    f0 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3
    for _ in range(40):
        env.step(np.array([1.0, 1.0], np.float32))
    f1 = env.render()
    assert f1.shape == f0.shape
    assert np.mean(np.any(f0 != f1, axis=2)) > 1e-3  # the cart moved in the picture
    assert f0.std() > 1  # not a blank image
    env.close()


def _vector_and_sync(n, **kw):
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    sync = gym.vector.SyncVectorEnv(
        [lambda: CraneTransferEnv(**kw) for _ in range(n)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )
    return vec, sync


def test_vector_env_equals_single_envs_with_autoreset():
    """Seeds s + i, next-step autoreset, noise from each sub-environment's generator:
    the one-batch-call vector environment against Gymnasium's SyncVectorEnv of single
    environments, to the bit, over episodes that end by truncation, by leaving the
    rails and by reaching the target."""
    n = 6
    kw = dict(time_limit=0.4, rail_margin=0.02, measurement_noise={"pos": 1e-3, "angle": 2e-3})
    vec, sync = _vector_and_sync(n, **kw)
    assert isinstance(vec.unwrapped, CraneTransferVectorEnv)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert vec.observation_space.shape == (n, 10) and vec.action_space.shape == (n, 2)
    ov, iv = vec.reset(seed=5)
    os_, is_ = sync.reset(seed=5)
    np.testing.assert_array_equal(ov, os_)
    np.testing.assert_array_equal(iv["state"], is_["state"])
    rng = np.random.default_rng(1)
    ends = {"terminated": 0, "truncated": 0}
    for k in range(120):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        a[:2] = 1.0  # two of them driven off the rails
        a[2, :] = 0.0 if k % 40 < 20 else a[2, :]
        ov, rv, tv, uv, iv = vec.step(a)
        os_, rs, ts, us, is_ = sync.step(a)
        np.testing.assert_array_equal(ov, os_, err_msg=f"step {k}")
        np.testing.assert_array_equal(rv, rs, err_msg=f"step {k}")
        np.testing.assert_array_equal(tv, ts, err_msg=f"step {k}")
        np.testing.assert_array_equal(uv, us, err_msg=f"step {k}")
        np.testing.assert_array_equal(iv["state"], is_["state"], err_msg=f"step {k}")
        np.testing.assert_array_equal(iv["distance"], is_["distance"], err_msg=f"step {k}")
        ends["terminated"] += int(tv.sum())
        ends["truncated"] += int(uv.sum())
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends
    vec.close()
    sync.close()


def test_vector_env_reaching_the_target_resets_next_step():
    kw = dict(time_limit=5.0)
    vec, sync = _vector_and_sync(2, **kw)
    opts = {"start": [(0.3, 0.3), (0.5, 0.5)], "target": [(0.3, 0.3), (0.9, 0.1)]}
    ov, _ = vec.reset(seed=0, options=opts)
    assert np.allclose(ov[:, :2], [(0.3, 0.3), (0.5, 0.5)], atol=1e-6)
    _, r, term, trunc, info = vec.step(np.zeros((2, 2), np.float32))
    assert term.tolist() == [True, False] and info["at_target"].tolist() == [True, False]
    ov, r, term, trunc, info = vec.step(np.ones((2, 2), np.float32))
    # reset: the random draw of sub-environment 0, reward 0, not done
    assert r[0] == 0.0 and not term[0] and not trunc[0]
    assert not np.allclose(ov[0, :2], (0.3, 0.3))
    np.testing.assert_array_equal(ov[0, 4:8], 0.0)
    assert info["state"][0, 4:].max() == 0.0


def test_bad_input():
    env = CraneTransferEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    # outside the box: clipped to full force
    env.reset(seed=0)
    x_clip = env.step(np.array([5.0, -5.0]))[4]["state"]
    env.reset(seed=0)
    x_full = env.step(np.array([1.0, -1.0]))[4]["state"]
    np.testing.assert_array_equal(x_clip, x_full)
    with pytest.raises(ValueError, match="target"):
        env.reset(options={"target": (2.0, 0.0)})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"goal": (0.5, 0.5)})
    for kw, msg in (
        ({"dt": 0.0}, "dt"),
        ({"time_limit": -1.0}, "time_limit"),
        ({"u_max": math.nan}, "u_max"),
        ({"workspace": ((1, 0), (0, 1))}, "workspace"),
        ({"measurement_noise": (-1, 0)}, "measurement_noise"),
        ({"tolerances": {"angle": 1.0}}, "unknown tolerance"),
        ({"render_mode": "human"}, "render_mode"),
        ({"method": "euler"}, "euler"),
    ):
        with pytest.raises(ValueError, match=msg):
            CraneTransferEnv(**kw)
    with pytest.raises(TypeError, match="Crane"):
        CraneTransferEnv(crane="lab")
    with pytest.raises(ValueError, match="num_envs"):
        CraneTransferVectorEnv(num_envs=0)
    with pytest.raises(TypeError, match="unknown arguments"):
        CraneTransferVectorEnv(num_envs=2, gravity=9.81)
    vec = CraneTransferVectorEnv(num_envs=3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\)"):
        vec.step(np.zeros((2, 2)))
