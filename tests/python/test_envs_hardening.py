"""crane3d.envs and the closed loop's noise argument under hostile use: a policy that drives
the payload to the model's domain edge, settings and actions that are not numbers or not
sensible, Gymnasium's conventions (SyncVectorEnv's info masks, spec.max_episode_steps).

References: Crane.step called directly (the domain edge), Gymnasium's SyncVectorEnv over
single environments and its TimeLimit wrapper, the documented noise draw."""

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import crane3d  # noqa: E402
from crane3d.envs import ENV_ID, CraneTransferEnv, CraneTransferVectorEnv  # noqa: E402


def _flip(k: int) -> float:
    """The reported policy: full force, its sign flipped every 35 steps (0.7 s, near the
    pendulum's period of 2 pi sqrt(l / g) = 1.42 s, so that each push adds to the swing)."""
    return 1.0 if (k // 35) % 2 == 0 else -1.0


def test_a_policy_that_swings_the_rope_horizontal_ends_its_episode():
    env = CraneTransferEnv()
    env.reset(seed=0)
    crane = env.task.crane
    for k in range(500):
        x_before = env.unwrapped._x.copy()
        a = np.array([_flip(k), _flip(k)], np.float32)
        obs, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert term and not trunc, (k, info)
    assert "domain_error" in info and not info["at_target"]
    # the model itself refuses that step: Crane.step on the same state and force
    with pytest.raises(crane3d.IntegrationDomainError) as e:
        crane.step(x_before, 30.0 * a.astype(np.float64), 0.02, method="dopri5", rtol=1e-6)
    assert info["domain_error"] == e.value.condition
    assert r == -100.0  # the documented domain_penalty
    # the last valid state, still inside the domain; the observation finite and legal
    np.testing.assert_array_equal(info["state"], x_before)
    crane.rhs(info["state"], np.zeros(2))
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[4:8], 0.0)  # the last reading held
    # and the next episode runs
    obs, _ = env.reset(seed=1)
    _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert not (term or trunc) and "domain_error" not in info
    # a custom penalty
    env = CraneTransferEnv(domain_penalty=7.5)
    env.reset(seed=0)
    for k in range(500):
        _, r, term, _, info = env.step(np.array([_flip(k), _flip(k)], np.float32))
        if term:
            break
    assert "domain_error" in info and r == -7.5


def _sync(n, **kw):
    return gym.vector.SyncVectorEnv(
        [lambda: CraneTransferEnv(**kw) for _ in range(n)],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )


def _assert_same_step(vec_out, sync_out, k):
    for name, v, s in zip(("obs", "reward", "terminated", "truncated"), vec_out, sync_out):
        np.testing.assert_array_equal(v, s, err_msg=f"{name} at step {k}")
    iv, is_ = vec_out[4], sync_out[4]
    assert sorted(iv) == sorted(is_), (k, sorted(iv), sorted(is_))
    for key in is_:
        if is_[key].dtype == object:
            assert iv[key].tolist() == is_[key].tolist(), (key, k)
        else:
            np.testing.assert_array_equal(iv[key], is_[key], err_msg=f"info[{key!r}] step {k}")
            assert iv[key].dtype == is_[key].dtype, (key, k)


def test_vector_env_ends_only_the_sub_environment_at_the_domain_edge():
    """One of three sub-environments follows the reported policy: against SyncVectorEnv of
    single environments, to the bit, info and its masks included; the failing one
    terminates and autoresets, the others carry on."""
    n = 3
    kw = dict(measurement_noise={"pos": 1e-3, "angle": 2e-3})
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    sync = _sync(n, **kw)
    ov, iv = vec.reset(seed=2)
    os_, is_ = sync.reset(seed=2)
    _assert_same_step((ov, 0, 0, 0, iv), (os_, 0, 0, 0, is_), -1)
    rng = np.random.default_rng(3)
    failed_at = None
    for k in range(400):
        a = rng.uniform(-0.2, 0.2, (n, 2)).astype(np.float32)
        a[1] = _flip(k)
        out_v, out_s = vec.step(a), sync.step(a)
        _assert_same_step(out_v, out_s, k)
        obs, r, term, trunc, info = out_v
        assert vec.observation_space.contains(obs)
        if failed_at is None and "domain_error" in info:
            failed_at = k
            assert info["_domain_error"].tolist() == [False, True, False]
            assert term.tolist() == [False, True, False] and r[1] == -100.0
        elif failed_at is not None:
            assert r[1] == 0.0 and not term[1]  # reset: the next episode's first observation
            np.testing.assert_array_equal(obs[1, 4:8], 0.0)
            break
    assert failed_at is not None
    vec.close()
    sync.close()


# the older pair form among the settings on purpose (it still works, and warns)
@pytest.mark.filterwarnings("ignore:measurement_noise as a pair:DeprecationWarning")
def test_settings_out_of_range_or_not_numbers():
    for kw, exc, msg in (
        ({"workspace": ((0, 1e300), (0, 1))}, ValueError, "workspace"),
        ({"workspace": (("0", "1"), (0, 1))}, TypeError, "workspace"),
        ({"measurement_noise": (1e300, 0.0)}, ValueError, "measurement_noise"),
        ({"measurement_noise": (0.0, 0.6)}, ValueError, "measurement_noise"),
        ({"measurement_noise": {"pos": 1e300}}, ValueError, "measurement_noise"),
        ({"measurement_noise": {"vel": 1e-3}}, ValueError, "unknown key 'vel'"),
        ({"measurement_noise": {"pos": "1e-3"}}, TypeError, "measurement_noise"),
        ({"measurement_noise": (1e-3, 1j)}, ValueError, "measurement_noise"),
        ({"rail_margin": 1e300}, ValueError, "rail_margin"),
        ({"dt": 1e-300}, ValueError, "dt"),
        ({"dt": 5.0, "time_limit": 10.0}, ValueError, "dt"),
        ({"dt": 0.02, "time_limit": 0.01}, ValueError, "time_limit"),
        ({"time_limit": 1e300}, ValueError, "time_limit"),
        ({"dt": True}, TypeError, "dt"),
        ({"dt": "0.02"}, TypeError, "dt"),
        ({"dt": 0.02 + 0j}, TypeError, "dt"),
        ({"time_limit": np.bool_(True)}, TypeError, "time_limit"),
        ({"u_max": math.inf}, ValueError, "u_max"),
        ({"effort_weight": -1.0}, ValueError, "effort_weight"),
        ({"rail_penalty": math.nan}, ValueError, "rail_penalty"),
        ({"domain_penalty": -1.0}, ValueError, "domain_penalty"),
        ({"tolerances": {"position": 0.0}}, ValueError, "position"),
        ({"tolerances": [("position", 0.1)]}, TypeError, "tolerances"),
    ):
        with pytest.raises(exc, match=msg):
            CraneTransferEnv(**kw)
        with pytest.raises(exc, match=msg):
            CraneTransferVectorEnv(num_envs=2, **kw)


def test_numpy_scalars_are_settings_like_python_numbers():
    """dt = np.float32(0.02) is the float32 nearest 0.02: the environment of that float."""
    a = CraneTransferEnv(dt=np.float32(0.02), time_limit=np.int64(2), u_max=np.float64(20))
    b = CraneTransferEnv(dt=float(np.float32(0.02)), time_limit=2.0, u_max=20.0)
    assert a.task.dt == b.task.dt and a.task.max_steps == b.task.max_steps == 100
    assert a.observation_space == b.observation_space
    CraneTransferEnv(dt=np.array(0.05), rail_penalty=np.int32(3), tolerances={"sway": 1e-3})
    oa, _ = a.reset(seed=4)
    ob, _ = b.reset(seed=4)
    for _ in range(5):
        act = np.array([0.3, -0.2], np.float32)
        np.testing.assert_array_equal(a.step(act)[0], b.step(act)[0])
    np.testing.assert_array_equal(oa, ob)


@pytest.mark.filterwarnings("ignore:measurement_noise as a pair:DeprecationWarning")
def test_noise_observations_stay_in_the_observation_space():
    """Noise the environment adds cannot leave the space: the measurement saturates at its
    bounds. With 0.5 rad of angle noise on a rope at rest a reading passes pi / 2 with
    probability P(|Z| > pi) = 0.0017: about 7 of the 2 x 2000 readings of an episode."""
    for noise in ({"angle": 0.5}, {"pos": 1.0, "angle": 0.5}, (1.0, 0.5)):
        env = CraneTransferEnv(measurement_noise=noise, time_limit=40.0)
        obs, _ = env.reset(seed=0, options={"start": (0.5, 0.4), "target": (0.1, 0.1)})
        seen = [obs]
        for _ in range(2000):
            obs, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
            seen.append(obs)
            if term or trunc:
                break
        assert trunc and not term
        seen = np.array(seen)
        assert all(env.observation_space.contains(o) for o in seen), noise
        at_bound = np.isclose(np.abs(seen[:, 2:4]), np.pi / 2, rtol=1e-6).sum()
        assert at_bound >= 1, noise  # saturated readings occurred
    # the vector environment saturates the same way
    vec = CraneTransferVectorEnv(num_envs=4, measurement_noise={"angle": 0.5})
    obs, _ = vec.reset(seed=0)
    for _ in range(100):
        obs, *_ = vec.step(np.zeros((4, 2), np.float32))
        assert vec.observation_space.contains(obs)
    # small noise is not clipped: the readings are the state's plus noise, as before
    env = CraneTransferEnv(measurement_noise={"pos": 1e-3})
    obs, info = env.reset(seed=5)
    assert 0 < np.abs(obs[:2] - info["state"][:2]).max() < 1e-2


def test_actions_that_are_not_real_numbers():
    env = CraneTransferEnv()
    env.reset(seed=0)
    vec = CraneTransferVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning: a named error instead
        for bad in (np.array([0.5 + 0.1j, 0.0]), np.array([True, False]), ["a", "b"]):
            with pytest.raises(TypeError, match="action"):
                env.step(bad)
            with pytest.raises(TypeError, match="actions"):
                vec.step(np.stack([bad, bad]))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.full((2, 2), np.inf))
    # integer actions are real numbers
    env.reset(seed=0)
    x_int = env.step(np.array([1, -1]))[4]["state"]
    env.reset(seed=0)
    np.testing.assert_array_equal(x_int, env.step(np.array([1.0, -1.0]))[4]["state"])


def test_vector_reset_seed_and_start_checks():
    vec = CraneTransferVectorEnv(num_envs=3)
    with pytest.raises(TypeError, match="seed"):
        vec.reset(seed="x")
    with pytest.raises(TypeError, match=r"seed\[1\]"):
        vec.reset(seed=[0, "a", 2])
    with pytest.raises(TypeError, match="seed"):
        vec.reset(seed=1.5)
    with pytest.raises(ValueError, match="seed"):
        vec.reset(seed=-1)
    with pytest.raises(TypeError, match="seed"):
        CraneTransferEnv().reset(seed="x")
    # a NumPy integer seeds as the same Python int
    o1, _ = vec.reset(seed=np.int64(7))
    o2, _ = vec.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    o3, _ = vec.reset(seed=[7, 8, np.int32(9)])
    np.testing.assert_array_equal(o1, o3)
    for rows in (2, 4):
        with pytest.raises(ValueError, match=rf"\(2,\) or \(3, 2\).*\({rows}, 2\)"):
            vec.reset(seed=0, options={"start": np.full((rows, 2), 0.5)})
        with pytest.raises(ValueError, match=rf"\(3, 2\).*\({rows}, 2\)"):
            vec.reset(seed=0, options={"target": np.full((rows, 2), 0.5)})
    with pytest.raises(TypeError, match="start"):
        vec.reset(seed=0, options={"start": ("a", "b")})
    # one (x, y) for all, or one per sub-environment
    starts = np.array([(0.1, 0.2), (0.5, 0.5), (0.9, 0.7)])
    _, info = vec.reset(seed=0, options={"start": starts})
    np.testing.assert_array_equal(info["state"][:, :2], starts)
    _, info = vec.reset(seed=0, options={"start": (0.3, 0.4)})
    np.testing.assert_array_equal(info["state"][:, :2], [(0.3, 0.4)] * 3)


def test_vector_info_masks_and_episode_ends_as_sync_vector_env():
    """make_vec's own vector environment against its "sync" mode (SyncVectorEnv over
    gym.make), over truncations and terminations: same arrays, same info keys and masks."""
    n = 4
    kw = dict(time_limit=0.3, rail_margin=0.02)
    vec = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(
        ENV_ID,
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP},
        **kw,
    )
    ov, iv = vec.reset(seed=1)
    os_, is_ = sync.reset(seed=1)
    _assert_same_step((ov, 0, 0, 0, iv), (os_, 0, 0, 0, is_), -1)
    assert {k for k in iv if k.startswith("_")} == {"_state", "_target", "_distance", "_at_target"}
    rng = np.random.default_rng(0)
    ends = 0
    for k in range(40):
        a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        a[0] = 1.0
        out = vec.step(a)
        _assert_same_step(out, sync.step(a), k)
        ends += int(out[2].sum() + out[3].sum())
    assert ends > n
    vec.close()
    sync.close()


def test_spec_states_the_internal_time_limit_applied_once():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 500  # 10 s of 20 ms samples
    assert env.unwrapped.spec.max_episode_steps == 500

    def wrappers(e):
        while isinstance(e, gym.Wrapper):
            yield type(e)
            e = e.env

    assert gym.wrappers.TimeLimit not in set(wrappers(env))
    short = gym.make(ENV_ID, time_limit=0.5)
    assert short.spec.max_episode_steps == 25

    def episode_length(e) -> int:
        e.reset(seed=3, options={"start": (0.5, 0.4), "target": (0.1, 0.1)})
        for k in range(1, 200):
            _, _, term, trunc, _ = e.step(np.zeros(2, np.float32))
            assert not term
            if trunc:
                return k
        return -1

    assert episode_length(short) == 25
    assert episode_length(short) == 25  # and again after a reset
    # made again from its spec, Gymnasium adds a TimeLimit at the same step: still 25
    again = gym.make(short.spec)
    assert gym.wrappers.TimeLimit in set(wrappers(again))
    assert again.spec.max_episode_steps == 25 and episode_length(again) == 25
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert vec.spec.max_episode_steps == 500


def test_closed_loop_noise_as_a_dict_as_simulate_run_log_takes_it():
    crane = crane3d.Crane()

    def zero(t, y):
        return np.zeros(2)

    def run(noise, seed=7):
        return crane3d.simulate_closed_loop(
            crane, np.zeros(8), zero, 0.01, 2.0, measurement_noise=noise, seed=seed
        )

    with pytest.deprecated_call(match="as a pair is deprecated"):
        pair = run((1e-3, 3e-3))
    np.testing.assert_array_equal(run({"pos": 1e-3, "angle": 3e-3}).y, pair.y)
    # by output name, each its own: at rest the readings are the documented draw alone
    std = {"x_M": 1e-3, "y_M": 2e-3, "beta_x": 3e-3, "beta_y": 4e-3}
    r = run(std)
    expected = np.array(list(std.values())) * np.random.default_rng(7).standard_normal((200, 4))
    np.testing.assert_allclose(r.y, expected, rtol=1e-15, atol=0)
    # a key left out is noise-free; the draws are made all the same
    r = run({"angle": 3e-3})
    np.testing.assert_array_equal(r.y[:, :2], 0.0)
    np.testing.assert_array_equal(r.y[:, 2:], pair.y[:, 2:])
    for noise, exc, msg in (
        ({"vel": 1e-3}, ValueError, "unknown key 'vel'"),
        ({"xdot_M": 1e-3}, ValueError, "xdot_M"),
        ({"pos": -1.0}, ValueError, r"measurement_noise\['pos'\]"),
        ({"angle": math.inf}, ValueError, "angle"),
        ({"pos": "1e-3"}, TypeError, "pos"),
        ({"pos": True}, TypeError, "pos"),
        (("1e-3", "0"), ValueError, "measurement_noise"),
    ):
        with pytest.raises(exc, match=msg):
            run(noise)


def test_environment_noise_as_a_dict_equals_the_pair():
    def trajectory(noise):
        env = CraneTransferEnv(measurement_noise=noise)
        obs, _ = env.reset(seed=9)
        out = [obs]
        for _ in range(20):
            out.append(env.step(np.array([0.5, -0.5], np.float32))[0])
        return np.array(out)

    with pytest.deprecated_call(match="as a pair is deprecated"):
        pair = trajectory((1e-3, 2e-3))
    np.testing.assert_array_equal(trajectory({"pos": 1e-3, "angle": 2e-3}), pair)
    by_name = {"x_M": 1e-3, "y_M": 1e-3, "beta_x": 2e-3, "beta_y": 2e-3}
    np.testing.assert_array_equal(trajectory(by_name), pair)
