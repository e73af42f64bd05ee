"""Bounded, derandomized fuzzing of the user-facing surfaces: identification logs
(``RunLog``, ``load_run_log``, ``identify``), the Gymnasium environments and
the MPC, fed what a careless user or a corrupt file gives them. Every outcome must be a
correct result or one of the documented, named errors: never a crash, a hang, a bare
NumPy/SciPy traceback, a non-finite number reported as a result, or a silently altered
value. ``derandomize=True`` makes every run (and CI) draw the same examples."""

import csv
import io
import math
import os
import re
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import crane3d
from crane3d import (
    IdentificationError,
    RunLog,
    RunLogError,
    identify,
    load_run_log,
)
from crane3d.envs import CraneTransferEnv, CraneTransferVectorEnv
from crane3d.identify import OUTPUTS as OUTPUT_NAMES


def bounded(n: int):
    """n examples, the same ones every run; no deadline (2 shared cores), no database."""
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=True,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
    )


OUTPUTS = OUTPUT_NAMES
HALF_PI = math.pi / 2
# The documented limits a log must respect (identification.md).
LIMITS = {"x_M": 1e4, "y_M": 1e4, "xdot_M": 1e3, "ydot_M": 1e3, "beta_x": HALF_PI}
LIMITS["beta_y"] = HALF_PI
EXTREMES = [
    0.0,
    -0.0,
    5e-324,
    1e-300,
    0.5,
    -1.0,
    np.nextafter(HALF_PI, 0),
    HALF_PI,
    1e3,
    1e4,
    1e6,
    1e15,
    1e308,
    -1e308,
    math.inf,
    -math.inf,
    math.nan,
]


def cell_value():
    return st.one_of(st.floats(-2.0, 2.0), st.sampled_from(EXTREMES), st.floats())


# ----------------------------------------------------------------------------------------
# identification logs: RunLog from arrays


@st.composite
def times(draw, K):
    kind = draw(st.sampled_from(["regular", "random", "sorted", "duplicates", "extreme"]))
    if kind == "regular":
        dt = draw(st.sampled_from([1e-9, 1e-3, 0.01, 0.5, 1.0, 10.0, 1e6]))
        return np.arange(K) * dt + draw(st.sampled_from([0.0, -5.0, 1.7e9]))
    if kind == "extreme":
        return np.array(draw(st.lists(cell_value(), min_size=K, max_size=K)))
    t = np.array(draw(st.lists(st.floats(-10.0, 10.0), min_size=K, max_size=K)))
    if kind == "sorted":
        t = np.sort(t)
    elif kind == "duplicates" and K > 1:
        t = np.sort(t)
        t[K // 2] = t[K // 2 - 1]
    return t


def as_dtype(draw, a: np.ndarray):
    """a presented as a user might: another dtype, a list, a string array."""
    kind = draw(st.sampled_from(["f8", "f8", "f4", "i8", "bool", "list", "complex", "str"]))
    if kind == "list":
        return a.tolist()
    if kind == "str":
        return a.astype(str)
    with np.errstate(all="ignore"):
        if kind == "i8":
            return np.nan_to_num(a, posinf=0, neginf=0).clip(-1e18, 1e18).astype(np.int64)
        return a.astype({"f8": np.float64, "f4": np.float32, "bool": bool}.get(kind, complex))


@given(data=st.data())
@bounded(150)
def test_measurements_from_generated_arrays(data):
    K = data.draw(st.integers(0, 12))
    outputs = data.draw(
        st.one_of(
            st.lists(st.sampled_from(OUTPUTS + ("z_M", "x_m", "")), max_size=4),
            st.sampled_from(OUTPUTS),
        )
    )
    m_out = 1 if isinstance(outputs, str) else len(outputs)
    t = data.draw(times(K))
    u = np.array(data.draw(st.lists(cell_value(), min_size=2 * K, max_size=2 * K))).reshape(K, 2)
    y_shape = data.draw(st.sampled_from([(K, m_out), (K, m_out + 1), (K,), (m_out, K)]))
    y = np.array(
        data.draw(st.lists(cell_value(), min_size=math.prod(y_shape), max_size=math.prod(y_shape)))
    ).reshape(y_shape)
    given = [as_dtype(data.draw, a) if data.draw(st.booleans()) else a for a in (t, u, y)]
    try:
        m = RunLog(*given, outputs)
    except (RunLogError, TypeError):
        return
    # accepted: the float64 values given, unchanged, and a log the fit can use
    expected = [np.asarray(a, dtype=np.float64) for a in given]
    assert np.array_equal(m.t, expected[0])
    assert np.array_equal(m.u, expected[1])
    assert np.array_equal(m.y.ravel(), expected[2].ravel())
    assert m.t.ndim == 1 and len(m) >= 2
    assert m.u.shape == (len(m), 2) and m.y.shape == (len(m), len(m.outputs))
    assert np.all(np.isfinite(m.t)) and np.all(np.diff(m.t) > 0)
    assert np.all(np.isfinite(m.u)) and np.all(np.abs(m.u) < 1e6)
    for j, n in enumerate(m.outputs):
        assert n in OUTPUTS
        assert np.all(np.abs(m.y[:, j]) < LIMITS[n])
    subset = data.draw(st.lists(st.sampled_from(OUTPUTS), max_size=3))
    try:
        part = m.select(subset)
    except RunLogError:
        assert not subset or len(set(subset)) < len(subset)
    except KeyError as e:
        assert any(n not in m.outputs for n in subset), e
    else:
        assert part.outputs == tuple(subset)
        assert np.array_equal(part.y, m.y[:, [m.outputs.index(n) for n in subset]])


def test_masked_entries_are_not_data():
    # np.asarray drops a masked array's mask: the hidden values were fitted as samples
    t = np.arange(4) * 0.1
    y = np.ma.masked_array([[0.0], [0.1], [99.0], [0.3]], mask=[[0], [0], [1], [0]])
    with pytest.raises(RunLogError, match="masked") as e:
        RunLog(t, np.zeros((4, 2)), y, "x_M")
    assert e.value.row == 2
    unmasked = RunLog(np.ma.masked_array(t), np.zeros((4, 2)), y.data, "x_M")
    assert np.array_equal(unmasked.t, t)


# ----------------------------------------------------------------------------------------
# identification logs: CSV and NPZ files

_DECIMAL = re.compile(
    r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*|\s*[+-]?(nan|inf|infinity)\s*", re.IGNORECASE
)
GARBAGE = ["", " ", "nan", "-inf", "1e999", "1e-400", "0x10", "1_0", "\u0661", "\uff11"]
GARBAGE += ["abc", " 1 ", "+1", "1,5", "1;2", "--1", "1e", ".", "\u00a01"]
ENCODINGS = ["utf-8", "utf-8-sig", "utf-16", "ascii", "latin-1", "cp1252"]


def cell_text(draw, value: float) -> str:
    fmt = draw(st.sampled_from(["repr", "g", "e", "f", "garbage"]))
    if fmt == "garbage":
        return draw(st.sampled_from(GARBAGE))
    if fmt == "repr":
        return repr(float(value))
    return format(value, {"g": ".6g", "e": ".17e", "f": ".3f"}[fmt])


@st.composite
def csv_table(draw):
    """(header, rows of cell strings): random column sets, order and cells."""
    extra = ["time", "T", "", "x_M ", "note", "U_X"]
    must = [c for c in ("t", "u_x", "u_y") if draw(st.integers(0, 9)) > 0]
    cols = must + draw(st.lists(st.sampled_from(OUTPUTS + tuple(extra)), max_size=4))
    cols = draw(st.permutations(cols))
    K = draw(st.integers(0, 8))
    monotone = draw(st.booleans())
    rows = []
    for k in range(K):
        row = []
        for c in cols:
            if c == "t" and monotone:
                v = 0.02 * k
            else:
                v = draw(st.one_of(st.floats(-1.0, 1.0), st.sampled_from(EXTREMES)))
            row.append(cell_text(draw, v))
        rows.append(row)
    return list(cols), rows


def write_csv(draw, header, rows) -> bytes:
    out = io.StringIO()
    terminator = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    w = csv.writer(out, lineterminator=terminator)
    if draw(st.booleans()):
        out.write("# a comment line" + terminator)
    if draw(st.booleans()):
        w.writerow(["# " + header[0], *header[1:]] if header else ["#"])
    else:
        w.writerow(header)
    w.writerows(rows)
    text = out.getvalue()
    enc = draw(st.sampled_from(ENCODINGS + ["utf-16-le", "utf-32"]))
    try:
        raw = text.encode(enc)
    except UnicodeEncodeError:
        raw = text.encode("utf-8")
    return raw + draw(st.sampled_from([b"", b"\x1a", b"\xff", b"\x00"]))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def loaded_or_named_error(path):
    """load_run_log' outcome: a RunLog, or None after a RunLogError that
    names the file."""
    try:
        return load_run_log(path)
    except RunLogError as e:
        assert str(path) in str(e)
        return None


@given(table=csv_table(), data=st.data())
@bounded(200)
def test_load_measurements_on_generated_csv(scratch, table, data):
    header, rows = table
    path = scratch / "log.csv"
    path.write_bytes(write_csv(data.draw, header, rows))
    m = loaded_or_named_error(path)
    if m is None:
        return
    # accepted: exactly the numbers the cells spell in decimal notation, in file order
    names = [h.strip() for h in header]
    kept = [r for r in rows if any(c.strip() for c in r)]
    for n, col in [("t", m.t), ("u_x", m.u[:, 0]), ("u_y", m.u[:, 1])] + [
        (n, m.output(n)) for n in m.outputs
    ]:
        cells = [r[names.index(n)] for r in kept]
        assert all(_DECIMAL.fullmatch(c) for c in cells), cells
        assert np.array_equal(col, [float(c) for c in cells])


@st.composite
def valid_log(draw):
    K = draw(st.integers(2, 12))
    outputs = draw(st.lists(st.sampled_from(OUTPUTS), min_size=1, max_size=6, unique=True))
    dt = draw(st.sampled_from([1e-3, 0.01, 0.02, 1 / 3]))
    t = np.arange(K) * dt + draw(st.sampled_from([0.0, 1.7e9, -3.0]))
    u = np.array(draw(st.lists(st.floats(-100, 100), min_size=2 * K, max_size=2 * K)))
    y = np.array(
        draw(st.lists(st.floats(-1.5, 1.5), min_size=K * len(outputs), max_size=K * len(outputs)))
    )
    return RunLog(t, u.reshape(K, 2), y.reshape(K, len(outputs)), tuple(outputs))


@given(m=valid_log(), data=st.data())
@bounded(100)
def test_valid_logs_round_trip_through_every_accepted_encoding(scratch, m, data):
    """Acceptance, not only refusal: a valid log written in any accepted encoding, line
    ending, header style and number format reads back exactly."""
    header = ["t", "u_x", "u_y", *m.outputs]
    table = np.column_stack([m.t, m.u, m.y])
    rows = [[repr(float(v)) for v in row] for row in table]
    if data.draw(st.booleans()):
        order = data.draw(st.permutations(range(len(header))))
        header = [header[i] for i in order]
        rows = [[r[i] for i in order] for r in rows]
    out = io.StringIO()
    end = data.draw(st.sampled_from(["\n", "\r\n", "\r"]))
    comment = data.draw(st.booleans())
    csv.writer(out, lineterminator=end).writerows(
        [["# " + header[0], *header[1:]] if comment else header, *rows]
    )
    enc = data.draw(st.sampled_from(ENCODINGS))
    path = scratch / "valid.csv"
    path.write_bytes(out.getvalue().encode(enc))
    back = load_run_log(path)
    assert set(back.outputs) == set(m.outputs)
    assert np.array_equal(back.t, m.t) and np.array_equal(back.u, m.u)
    for n in m.outputs:
        assert np.array_equal(back.output(n), m.output(n))
    # and through .npz
    back = load_run_log(m.to_npz(scratch / "valid.npz"))
    assert np.array_equal(back.t, m.t) and np.array_equal(
        back.y, m.y[:, [m.outputs.index(n) for n in back.outputs]]
    )


@given(m=valid_log(), bad=st.sampled_from(GARBAGE), data=st.data())
@bounded(80)
def test_one_corrupt_cell_is_refused_unless_it_spells_a_number(scratch, m, bad, data):
    header = ["t", "u_x", "u_y", *m.outputs]
    rows = [[repr(float(v)) for v in row] for row in np.column_stack([m.t, m.u, m.y])]
    k = data.draw(st.integers(0, len(rows) - 1))
    j = data.draw(st.integers(1, len(header) - 1))  # t stays increasing
    rows[k][j] = bad
    out = io.StringIO()
    csv.writer(out).writerows([header, *rows])
    path = scratch / "corrupt.csv"
    path.write_text(out.getvalue(), encoding="utf-8")
    m2 = loaded_or_named_error(path)
    if not _DECIMAL.fullmatch(bad) or not math.isfinite(float(bad)):
        assert m2 is None, f"{bad!r} was read as a number"
    elif m2 is not None:  # a decimal, possibly out of the column's range
        got = m2.u[k, j - 1] if j < 3 else m2.output(header[j])[k]
        assert got == float(bad)


@given(
    raw=st.one_of(
        st.binary(max_size=300),
        st.tuples(
            st.sampled_from(
                [b"PK\x03\x04", b"\x93NUMPY", b"\xff\xfe", b"\xfe\xff", b"\xef\xbb\xbf", b"#"]
            ),
            st.binary(max_size=200),
        ).map(b"".join),
        st.tuples(st.just(b"t,u_x,u_y,x_M\n"), st.binary(max_size=200)).map(b"".join),
    ),
    suffix=st.sampled_from([".csv", ".npz", ".txt", ".NPZ", ""]),
)
@bounded(200)
def test_load_measurements_on_random_bytes(scratch, raw, suffix):
    path = scratch / f"bytes{suffix}"
    path.write_bytes(raw)
    m = loaded_or_named_error(path)
    assert m is None or (len(m) >= 2 and np.all(np.isfinite(m.y)))


@st.composite
def npz_bytes(draw):
    """(archive bytes, the arrays written, whether the bytes were then damaged)."""
    names = draw(st.lists(st.sampled_from(("t", "u_x", "u_y") + OUTPUTS + ("other",)), unique=True))
    K = draw(st.integers(0, 6))
    arrays = {}
    for n in names:
        kind = draw(st.sampled_from(["f8", "f8", "f8", "f2", "i4", "u8", "c16", "U", "2d", "0d"]))
        shape = {"2d": (2, K), "0d": ()}.get(kind, (K + draw(st.sampled_from([0, 0, 0, 1])),))
        size = math.prod(shape)
        if n == "t" and kind == "f8" and draw(st.booleans()):
            v = np.arange(size) * 0.01
        else:
            v = np.array(draw(st.lists(cell_value(), min_size=size, max_size=size)))
        with np.errstate(all="ignore"):
            dtype = {"f2": np.float16, "i4": np.int32, "u8": np.uint64, "c16": complex}
            if kind == "U":
                v = v.astype(str)
            elif kind in dtype:
                v = np.nan_to_num(v).clip(0, 100).astype(dtype[kind])
        arrays[n] = v.reshape(shape)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    raw = buf.getvalue()
    damage = draw(st.sampled_from(["none", "none", "truncate", "flip"]))
    if damage == "truncate":
        raw = raw[: draw(st.integers(0, len(raw) - 1))]
    elif damage == "flip":
        i = draw(st.integers(0, len(raw) - 1))
        raw = raw[:i] + bytes([raw[i] ^ draw(st.integers(1, 255))]) + raw[i + 1 :]
    return raw, arrays, damage != "none"


@given(archive=npz_bytes())
@bounded(200)
def test_load_measurements_on_generated_npz(scratch, archive):
    raw, arrays, damaged = archive
    path = scratch / "log.npz"
    path.write_bytes(raw)
    m = loaded_or_named_error(path)
    if m is None or damaged:
        return
    assert np.array_equal(m.t, np.asarray(arrays["t"], dtype=np.float64).ravel())
    assert np.array_equal(m.u[:, 0], np.asarray(arrays["u_x"], dtype=np.float64).ravel())
    for n in m.outputs:
        assert np.array_equal(m.output(n), np.asarray(arrays[n], dtype=np.float64).ravel())


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
@pytest.mark.parametrize("name", ["pipe.csv", "pipe.npz"])
def test_a_pipe_is_refused_not_read(scratch, name):
    # reading a FIFO with no writer blocked forever
    path = scratch / name
    os.mkfifo(path)
    try:
        with pytest.raises(RunLogError, match="not a regular file"):
            load_run_log(path)
    finally:
        path.unlink()


def test_a_damaged_npz_header_declaring_terabytes_is_a_measurement_error(scratch):
    # a 200-byte member whose header claims 1e11 float64s: np.load's MemoryError is the
    # file's damage, not the machine's limit
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': (100000000000,), }"
    member = b"\x93NUMPY\x01\x00" + len(header + "\n").to_bytes(2, "little")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("t.npy", member + header.encode() + b"\n")
    path = scratch / "huge.npz"
    path.write_bytes(buf.getvalue())
    with pytest.raises(RunLogError, match="damaged"):
        load_run_log(path)


@given(
    T=st.sampled_from([0.5, 2.0, 10.0, 1e3, 1e7, math.inf, -1.0, "10", "x", None]),
    dt=st.sampled_from([1e-3, 0.01, 0.05, 0.25, 1e-9, 0.0, math.nan, "a"]),
    u_max=st.sampled_from([15.0, (10.0, 20.0), 1e-300, 1e308, 0.0, -1.0, [1, 2, 3], "a"]),
    band=st.sampled_from([(0.1, 2.0), (1e-300, 2.0), (0.1, 1e9), (2.0, 0.1), ("a", 1), 1]),
    kind=st.sampled_from(["multisine", "prbs", "chirp", None]),
    seed=st.sampled_from([0, 7, -1, "a", None]),
)
@bounded(150)
def test_excitation_is_bounded_finite_or_a_named_error(T, dt, u_max, band, kind, seed):
    try:
        t, u = crane3d.excitation(T=T, dt=dt, u_max=u_max, kind=kind, band=band, seed=seed)
    except (TypeError, ValueError):
        return
    um = np.broadcast_to(np.asarray(u_max, dtype=float), (2,))
    assert t.shape == (u.shape[0],) and u.shape[1] == 2 and t.size >= 3
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= um * (1 + 1e-12))
    assert np.all(np.diff(t) > 0) and t[-1] <= float(T) * (1 + 1e-9)


def test_excitation_extremes():
    # u_max near the float range: u_max * s overflowed before the division by max |s|
    _, u = crane3d.excitation(T=2.0, dt=0.01, u_max=1e308)
    assert np.all(np.isfinite(u)) and np.abs(u).max() == 1e308
    # sizes no run has are refused before allocating (T = 1e7 s asked for 24 GB)
    with pytest.raises(ValueError, match="samples"):
        crane3d.excitation(T=1e7, dt=0.01)
    with pytest.raises(ValueError, match="harmonics"):
        crane3d.excitation(T=1e3, dt=1e-3, band=(1e-3, 499.0))
    for name, bad in [
        ("dt", dict(dt="a")),
        ("u_max", dict(u_max="a")),
        ("band", dict(band=("a", 1))),
        ("seed", dict(kind="prbs", seed=-1)),
    ]:
        with pytest.raises(ValueError, match=name):
            crane3d.excitation(**bad)


# ----------------------------------------------------------------------------------------
# identify on tiny generated logs

FIT_BOUNDS = {"m_load": (0.0, math.inf), "c_x": (0.0, math.inf), "fc_x": (0.0, math.inf)}
FIT_BOUNDS["rope_length"] = (0.0, math.inf)


@st.composite
def tiny_log(draw):
    """A short log, mostly one the model explains (simulated, a little noise), sometimes
    coarse, unexcited, rescaled or driven far beyond any crane. Chosen by a seeded
    generator: hypothesis' derandomized choices cluster on a few branches, this keeps the
    stated proportions."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    crane = crane3d.Crane()
    K = int(rng.choice([30, 40, 25, 12, 6], p=[0.3, 0.3, 0.2, 0.1, 0.1]))
    dt = float(rng.choice([0.02, 0.05, 0.1, 2.0, 1e3], p=[0.3, 0.3, 0.24, 0.08, 0.08]))
    t = np.arange(K) * dt
    outputs = tuple(rng.choice(OUTPUTS, size=int(rng.integers(1, 4)), replace=False).tolist())
    shape = rng.choice(["step", "random", "zero", "extreme"], p=[0.4, 0.4, 0.1, 0.1])
    u = np.zeros((K, 2))
    if shape == "step":
        u[: K // 2, int(rng.integers(2))] = rng.choice([5.0, 10.0, 30.0])
    elif shape in ("random", "extreme"):
        u = rng.uniform(-1, 1, (K, 2)) * (30.0 if shape == "random" else 9e5)
    y = np.zeros((K, len(outputs)))
    if dt <= 0.1 and shape != "extreme":
        y = crane3d.simulate_run_log(crane, t, u, outputs=outputs).y
    y = y + rng.normal(0.0, rng.choice([0.0, 1e-4, 1e-3]), y.shape)
    if rng.random() < 0.15:
        y = y * rng.choice([-1.0, 3.0, 1e-6])  # the wrong sign, scale or units
    beta = [n.startswith("beta") for n in outputs]
    y[:, beta] = np.clip(y[:, beta], -1.5, 1.5)
    return RunLog(t, u, y, outputs)


@given(log=tiny_log(), data=st.data())
@bounded(60)
def test_identify_on_tiny_logs(log, data):
    name = data.draw(st.sampled_from(sorted(FIT_BOUNDS)))
    # valid options mostly, so that fits run; one or more bad ones a third of the time
    options = {
        "bounds": (
            [None, None, {name: (1e-3, 1e3)}],
            [{name: (math.nan, 1.0)}, {name: (2.0, 1.0)}, {"m_cart": (1.0, 2.0)}]
            + [{name: (1e-3, 1e308)}, {name: ("a", 1.0)}],
        ),
        "noise": (
            [None, None, {"pos": 1e-3, "angle": 1e-3, "vel": 1e-2}],
            [{"pos": 0.0}, {"pos": math.nan}, {"pos": 1e-30}, {"x_M": "1e-3"}],
        ),
        "fit_x0": ([None, False, [0], True], [[0.5], [True], 3, ["a"], [9]]),
        "x0": ([None, None, np.zeros(8)], [[0.0] * 7, "abcdefgh", [0, 0, 2, 0, 0, 0, 0, 0]]),
        "progress": ([None, lambda stats: None], [5]),
        "rtol": ([1e-8, 1e-6], ["1e-8", 0.0]),
        "method": (["dop853", "dopri5"], ["euler", None]),
    }
    bad = data.draw(st.integers(0, 2)) == 0
    kwargs = {"fit": name, "max_iterations": data.draw(st.integers(1, 8))}
    for key, (good, wrong) in options.items():
        pool = good + wrong if bad and data.draw(st.booleans()) else good
        kwargs[key] = data.draw(st.sampled_from(pool))
    bounds = kwargs["bounds"]
    if data.draw(st.integers(0, 4)) == 0:
        kwargs.update(fit=(), bounds=None, fit_x0=data.draw(st.sampled_from([True, [0], [0, 2]])))
    try:
        r = identify(crane3d.Crane(), log, **kwargs)
    except (RunLogError, IdentificationError, ValueError, TypeError) as e:
        event(type(e).__name__ + " " + str(getattr(e, "reason", str(e)[:40])))
        return
    event(f"result, success={r.success}")
    assert math.isfinite(r.cost)
    assert r.y_fit.shape == log.y.shape
    if r.success:
        if kwargs["fit"]:
            lo, hi = (bounds or {}).get(name, FIT_BOUNDS[name])
            est = r.estimates[name]
            assert math.isfinite(est) and lo <= est <= hi
            assert math.isfinite(r.std_errors[name])
        assert np.all(np.isfinite(r.y_fit)) and np.all(np.isfinite(r.x0))
        assert not r.problems


def test_identify_refuses_a_log_sampled_in_milliseconds():
    # 12 samples "10 s" apart: the bound on the integration work grew with the span in
    # seconds and the fit ran for hours; now it is refused before any integration
    t = np.arange(12) * 10.0
    u = np.tile([5.0, 0.0], (12, 1))
    y = np.linspace(0.0, 0.1, 12).reshape(-1, 1) + 1e-3 * np.sin(np.arange(12)).reshape(-1, 1)
    with pytest.raises(RunLogError, match="milliseconds") as e:
        identify(crane3d.Crane(), RunLog(t, u, y, "x_M"), fit="m_load")
    assert e.value.column == "t" and e.value.row == 1
    # an interval that overflows to inf: a named error too, not an OverflowError
    t = np.arange(12) * 0.1
    t[0], t[-1] = -1e308, 1e308
    with pytest.raises(RunLogError, match="sample interval"):
        identify(crane3d.Crane(), RunLog(t, u, y, "x_M"), fit="m_load")
    # 1e6 s apart: this one ran for minutes before
    with pytest.raises(RunLogError, match="sample interval"):
        identify(crane3d.Crane(), RunLog(np.arange(12) * 1e6, u, y, "x_M"), fit="m_load")


def test_identify_fits_the_initial_state_alone():
    # fit=() with fit_x0: the core returned all 16 parameter columns for the empty list,
    # the rank check divided by their zero norms and NumPy's SVD failed
    crane = crane3d.Crane()
    t, u = crane3d.excitation(T=1.0, dt=0.02)
    x0 = [0.1, 0.2, 0.05, 0, 0, 0, 0, 0]
    log = crane3d.simulate_run_log(
        crane, t, u, x0=x0, outputs=("x_M", "y_M", "beta_x", "beta_y"), noise={"pos": 1e-3}
    )
    r = identify(crane, log, fit=(), fit_x0=[0, 1, 2], noise={"pos": 1e-3, "angle": 1e-3})
    assert r.estimates == {} and set(r.x0_std_errors) == {"x0[0]", "x0[1]", "x0[2]"}
    for i in range(3):
        assert abs(r.x0[i] - x0[i]) < 5 * r.x0_std_errors[f"x0[{i}]"] + 1e-6
    assert np.array_equal(r.x0[3:], np.zeros(5))


@pytest.mark.parametrize("offset", [2.0**31, 2.0**40])
def test_identify_does_not_depend_on_where_the_clock_starts(offset):
    # the model is time-invariant; at t[0] = 2^40 s (1e12) the start was integrated at
    # absolute times whose floats are 1e-4 s apart and failed as "too stiff". Samples
    # 2^-6 s apart shift exactly, so both logs hold the same intervals.
    crane = crane3d.Crane()
    t, u = crane3d.excitation(T=2.0, dt=2.0**-6)
    log = crane3d.simulate_run_log(
        crane.with_params(m_load=1.3),
        t,
        u,
        outputs=("x_M", "beta_x"),
        noise={"pos": 1e-3, "angle": 1e-3},
        seed=1,
    )
    shifted = RunLog(log.t + offset, log.u, log.y, log.outputs)
    assert np.array_equal(np.diff(shifted.t), np.diff(log.t))
    a = identify(crane, log, fit="m_load")
    b = identify(crane, shifted, fit="m_load")
    assert a.success and b.success
    assert abs(a.estimates["m_load"] - b.estimates["m_load"]) < 0.01 * a.std_errors["m_load"]


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(fit_x0=[0.5]), ValueError, "fit_x0"),
        (dict(fit_x0=3), ValueError, "fit_x0"),
        (dict(x0="abcdefgh"), ValueError, "x0"),
        (dict(progress=5), TypeError, "progress"),
        (dict(method=None), TypeError, "method"),
        (dict(rtol="x"), TypeError, "rtol"),
        (dict(bounds={"m_load": (0.5, 1e308)}), ValueError, "math.inf"),
        (dict(bounds={"m_load": ("a", 2.0)}), ValueError, "m_load"),
        (dict(noise={"pos": 10**400}), ValueError, "pos"),
    ],
)
def test_identify_options_are_named_errors(kwargs, error, match):
    crane = crane3d.Crane()
    t, u = crane3d.excitation(T=1.0, dt=0.02)
    log = crane3d.simulate_run_log(crane, t, u, outputs=("x_M",), noise={"pos": 1e-3})
    with pytest.raises(error, match=match):
        identify(crane, log, **dict(dict(fit="m_load", max_iterations=2), **kwargs))


# ----------------------------------------------------------------------------------------
# the Gymnasium environment

NAMED = (TypeError, ValueError)


def setting(good, bad):
    return good, bad


@st.composite
def env_settings(draw):
    kw = {}
    options = {
        "dt": setting([0.02, 0.05, 1e-3, 1.0], [0.0, -1.0, 2.0, math.nan, "0.02", True, 1j]),
        "time_limit": setting([0.1, 1.0, 10.0], [0.0, math.inf, 1e30, None]),
        "u_max": setting([None, 30.0, 1.0, 500.0, 1e6], [0.0, -5.0, math.inf]),
        "workspace": setting(
            [((0.0, 1.0), (0.0, 0.8)), ((-1e3, 1e3), (-1e3, 1e3)), ((0.0, 1e-9), (0.0, 1e-9))],
            [((1.0, 0.0), (0.0, 1.0)), ((0, 1),), ((0.0, 1e4), (0.0, 1.0)), "abc", None],
        ),
        "measurement_noise": setting(
            [None, (0.01, 0.01), {"pos": 1.0, "angle": 0.5}, {"beta_x": 0.1}, [0.0, 0.0]],
            [(0.1,), {"vel": 0.1}, {"pos": -1.0}, (2.0, 0.0), {"pos": math.nan}, "x", 0.1],
        ),
        "effort_weight": setting([0.0, 0.01, 1e9], [-1.0, 1e308, math.inf]),
        "rail_margin": setting([0.0, 0.2, 1e3], [-0.1, 1e4]),
        "rail_penalty": setting([0.0, 10.0, 1e9], [1e300, -1.0]),
        "domain_penalty": setting([0.0, 100.0, 1e9], [1e308, math.nan]),
        "tolerances": setting(
            [None, {"position": 1.0, "sway": 1.0, "speed": 1.0, "rope_rate": 1.0}],
            [{"position": 0.0}, {"angle": 0.1}, [1.0]],
        ),
        "method": setting(["dopri5", "dop853"], ["euler", 3]),
        "atol": setting([1e-8, 1e-12], [0.0, 1e-300, "1e-8"]),
        "rtol": setting([1e-6, 1e-3], [math.nan, -1.0]),
        "crane": setting(
            [
                crane3d.Crane().with_params(m_load=100.0, rope_length=0.05),
                crane3d.Crane().with_params(actuator=True),
                crane3d.Crane().with_params(rope_length=5.0, m_load=0.01),
            ],
            ["crane", crane3d.Params()],
        ),
    }
    # a seeded generator keeps the proportions (derandomized draws cluster): each setting
    # off its default one time in five, a bad value a third of those times
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    for name, (good, bad) in options.items():
        if rng.random() < 0.2:
            pool = bad if rng.random() < 1 / 3 else good
            kw[name] = pool[int(rng.integers(len(pool)))]
    return kw


@st.composite
def policy(draw, n_steps, shape=(2,)):
    kind = draw(st.sampled_from(["random", "bang", "corners", "beyond", "zero"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    size = (n_steps, *shape)
    if kind == "random":
        return rng.uniform(-1, 1, size)
    if kind == "bang":
        period = draw(st.integers(1, 20))
        sign = np.where((np.arange(n_steps) // period) % 2 == 0, 1.0, -1.0)
        return sign.reshape(-1, *[1] * len(shape)) * np.ones(size)
    if kind == "corners":
        return rng.choice([-1.0, 1.0], size)
    if kind == "beyond":
        return rng.choice([-1e6, -1.5, 1.0, 7.0, 1e30], size)  # clipped into the box
    return np.zeros(size)


def check_step(env, obs, reward, terminated, truncated, info):
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs), obs
    assert np.all(np.isfinite(reward))
    assert np.all(np.isfinite(info["state"]))


# the settings draw the older pair form of measurement_noise too (it still works, and warns)
@pytest.mark.filterwarnings("ignore:measurement_noise as a pair:DeprecationWarning")
@given(kw=env_settings(), data=st.data())
@bounded(150)
def test_environment_with_random_settings_and_policies(kw, data):
    try:
        env = CraneTransferEnv(**kw)
    except NAMED as e:
        event(f"refused: {str(e).split()[0]}")
        return
    event("runs")
    n = 40
    actions = data.draw(policy(n))
    obs, info = env.reset(seed=data.draw(st.integers(0, 100)))
    assert env.observation_space.contains(obs)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a.astype(np.float32))
        check_step(env, obs, reward, terminated, truncated, info)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        if terminated or truncated:
            obs, info = env.reset()
            assert env.observation_space.contains(obs)


@pytest.mark.filterwarnings("ignore:measurement_noise as a pair:DeprecationWarning")
@given(
    kw=env_settings(),
    seed=st.integers(0, 1000),
    num_envs=st.integers(1, 3),
    data=st.data(),
)
@bounded(25)
def test_vector_env_agrees_with_sync_vector_env(kw, seed, num_envs, data):
    try:
        CraneTransferEnv(**kw)
    except NAMED:
        with pytest.raises(NAMED):
            CraneTransferVectorEnv(num_envs, **kw)
        return
    # episodes end within the 30 steps, so that autoresets are compared too
    kw = dict(kw, time_limit=max(min(kw.get("time_limit", 10.0), 0.3), kw.get("dt", 0.02)))
    vec = CraneTransferVectorEnv(num_envs, **kw)
    ref = gym.vector.SyncVectorEnv([lambda: CraneTransferEnv(**kw) for _ in range(num_envs)])
    actions = data.draw(policy(30, (num_envs, 2)))
    o1, _ = vec.reset(seed=seed)
    o2, _ = ref.reset(seed=seed)
    assert np.array_equal(o1, o2)
    for a in actions:
        a = a.astype(np.float32)
        o1, r1, te1, tr1, i1 = vec.step(a)
        o2, r2, te2, tr2, i2 = ref.step(a)
        check_step(vec, o1, r1, te1, tr1, i1)
        assert np.array_equal(o1, o2)
        assert np.array_equal(r1, r2)
        assert np.array_equal(te1, te2) and np.array_equal(tr1, tr2)
        assert np.array_equal(i1["state"], i2["state"])


# A state a heavy load on a short rope reaches under bang-bang forces, from which DOP853's
# step size collapses within a 1 s sample (found by the fuzzing above).
_STIFF_STATE = [0.0, 0.0, -0.12902990571598205, -0.06441626405863898, -3.3811306241647494]
_STIFF_STATE += [-0.9471657721780397, -0.6793779224096398, -2.3646808005789155]


def test_a_step_the_integrator_cannot_finish_ends_the_episode():
    kw = dict(
        crane=crane3d.Crane().with_params(m_load=100.0, rope_length=0.05),
        dt=1.0,
        time_limit=100.0,
        u_max=300.0,
        method="dop853",
        workspace=((-1e3, 1e3), (-1e3, 1e3)),
    )
    env = CraneTransferEnv(**kw)
    env.reset(seed=0)
    with pytest.raises(crane3d.SolverError):  # what the plant itself does there
        env.task.step(np.array(_STIFF_STATE), np.array([-300.0, -300.0]))
    env._x = np.array(_STIFF_STATE)
    obs, reward, terminated, truncated, info = env.step([-1.0, -1.0])
    assert terminated and not truncated and reward == -100.0
    assert info["domain_error"] == "ERK_STEP_TOO_SMALL"
    assert np.array_equal(info["state"], _STIFF_STATE) and env.observation_space.contains(obs)
    vec = CraneTransferVectorEnv(2, **kw)
    vec.reset(seed=0)
    vec._x[1] = _STIFF_STATE
    # row 0 at rest with no force stays put; row 1 fails alone
    obs, reward, terminated, truncated, info = vec.step(np.array([[0, 0], [-1, -1]], np.float32))
    assert terminated.tolist() == [False, True] and reward[1] == -100.0
    assert info["domain_error"][1] == "ERK_STEP_TOO_SMALL" and info["_domain_error"].tolist() == [
        False,
        True,
    ]


def test_masked_actions_are_refused():
    # np.asarray dropped the mask: the hidden value was applied as the force
    masked = np.ma.masked_array([1.0, -1.0], mask=[1, 0])
    env = CraneTransferEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="masked"):
        env.step(masked)
    vec = CraneTransferVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="masked"):
        vec.step(np.ma.masked_array(np.ones((2, 2)), mask=[[0, 0], [0, 1]]))
    env.step(np.ma.masked_array([1.0, -1.0]))  # nothing masked: an ordinary action


def test_weights_that_would_overflow_the_reward_are_refused():
    with pytest.raises(ValueError, match="effort_weight"):
        CraneTransferEnv(effort_weight=1e308)
    for name in ("rail_penalty", "domain_penalty"):
        with pytest.raises(ValueError, match=name):
            CraneTransferEnv(**{name: 1e300})


def test_tolerances_that_defeat_every_step_are_refused_at_construction():
    # atol = 1e-300 passes the stepper's checks, but its error test then drives the step
    # size to 0 at t = 0: every env.step raised SolverError
    with pytest.raises(ValueError, match="atol"):
        CraneTransferEnv(atol=1e-300)
    with pytest.raises(ValueError, match="atol"):
        CraneTransferVectorEnv(2, atol=1e-300)
    with pytest.raises(TypeError, match="rtol"):
        CraneTransferEnv(rtol="1e-6")
    with pytest.raises(TypeError, match="method"):
        CraneTransferEnv(method=3)


# ----------------------------------------------------------------------------------------
# the MPC

MPC_ERRORS = (crane3d.ControllerSettingError, crane3d.InvalidMeasurementError, crane3d.DomainError)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(dt="0.05"), "dt"),
        (dict(dt=None), "dt"),
        (dict(dt=1j), "dt"),
        (dict(dt=True), "dt"),
        (dict(u_max="a"), "u_max"),
        (dict(u_max=1j), "u_max"),
        (dict(u_min=["a", "b"]), "u_min"),
        (dict(target="ab"), "target"),
        (dict(target=[[0.0, 0.0], [0.0]]), "target"),
        (dict(q="x"), "q"),
        (dict(r=[1j, 1.0]), "r"),
        (dict(q_terminal="x"), "q_terminal"),
        (dict(max_rope_angle_deg="10"), "max_rope_angle_deg"),
        (dict(tolerance=None), "tolerance"),
        (dict(method=None), "method"),
        (dict(method=5), "method"),
        (dict(rtol="1e-6"), "rtol"),
        (dict(process_std=[None] * 8), "process_std"),
    ],
)
def test_mpc_settings_that_are_not_numbers_are_named(kwargs, name):
    # refused in Python, before the core: float("a") or pybind11's overload list named
    # neither the argument nor what it must be
    with pytest.raises(TypeError, match=name):
        crane3d.MPC(crane3d.Crane(), **dict(dict(dt=0.05, horizon=3), **kwargs))


NEW_CORE = hasattr(crane3d._core.Mpc, "calls")


@st.composite
def mpc_settings(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    def pick(good, bad, p_bad=0.1):
        pool = bad if rng.random() < p_bad else good
        return pool[int(rng.integers(len(pool)))]

    kw = dict(
        dt=pick([0.02, 0.05, 0.1, 0.5], [0.0, -0.05, math.nan, math.inf, 1e300]),
        horizon=int(pick([1, 2, 4, 8], [0, -1])),
        target=pick(
            [(0.0, 0.0), (0.5, 0.2), (-2.0, 1.5), [0.3, 0.1, 0.05, 0, 0, 0, 0, 0]],
            [(math.nan, 0.0), (1e7, 0.0), [0, 0, 2.0, 0, 0, 0, 0, 0], (1.0, 2.0, 3.0)],
        ),
        u_max=pick([None, 30.0, (10.0, 20.0), 1e-3, 1e6], [0.0, -1.0, math.nan]),
        q=pick([None, 1.0, [0, 1, 0, 1, 0, 1, 0, 1], 1e12], [-1.0, math.nan]),
        r=pick([None, 1e-3, 1.0, 1e6], [0.0, -1.0]),
        max_iterations=int(pick([1, 2, 3], [0])),
        max_rollouts=int(pick([1, 2, 3], [0])),
        method=pick(["dop853", "dopri5"], ["euler"]),
        history_capacity=int(pick([0, 1, 5], [-1])),
    )
    if rng.random() < 0.3:
        hi = np.broadcast_to(30.0 if kw["u_max"] is None else kw["u_max"], (2,))
        kw["u_min"] = pick([-np.asarray(hi) / 2, np.zeros(2), np.asarray(hi)], [np.asarray(hi) + 1])
    return kw


def measurement(rng):
    kind = rng.choice(["good", "good", "good", "far", "angle", "nan", "inf", "shape"])
    y = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-0.2, 0.2, 2)])
    if kind == "far":
        y[int(rng.integers(2))] = rng.choice([1e7, -1e300])
    elif kind == "angle":
        y[2 + int(rng.integers(2))] = rng.choice([HALF_PI, 2.0, -3.0])
    elif kind in ("nan", "inf"):
        y[int(rng.integers(4))] = math.nan if kind == "nan" else -math.inf
    elif kind == "shape":
        return y[:3]
    return y


def reference(rng):
    M = int(rng.integers(0, 4))
    x = np.zeros((M, 8))
    x[:, :2] = rng.uniform(-1, 1, (M, 2))
    u = rng.choice([None, "match", "wrong"])
    kind = rng.choice(["good", "good", "nan", "huge", "angle", "ragged"])
    if M and kind == "nan":
        x[int(rng.integers(M)), int(rng.integers(8))] = math.nan
    elif M and kind == "huge":
        x[0, 0] = 1e300
    elif M and kind == "angle":
        x[-1, 2] = 2.0
    elif kind == "ragged":
        return [[0.0] * 8, [0.0] * 7], None
    u_ref = None if u is None else np.zeros((M if u == "match" else M + 1, 2))
    return x, u_ref


def assert_control(mpc, u):
    assert u.shape == (2,) and np.all(np.isfinite(u))
    assert np.all(mpc.u_min <= u) and np.all(u <= mpc.u_max)


@pytest.mark.skipif(not NEW_CORE, reason="needs the core with Mpc.calls")
@given(kw=mpc_settings(), seed=st.integers(0, 2**32 - 1))
@bounded(15)  # each example builds controllers and solves: ~1 s under load
def test_mpc_with_random_settings_measurements_and_references(kw, seed):
    try:
        mpc = crane3d.MPC(crane3d.Crane(), **kw)
    except (*MPC_ERRORS, TypeError, ValueError):  # e.g. the core's unknown method name
        return
    rng = np.random.default_rng(seed)
    t = 0.0
    for _ in range(6):
        if rng.random() < 0.25:
            x_ref, u_ref = reference(rng)
            try:
                mpc.set_reference(x_ref, u_ref)
            except (*MPC_ERRORS, TypeError, ValueError):
                pass
        y = measurement(rng)
        try:
            u = mpc(t, y)
        except (*MPC_ERRORS, ValueError):
            # refused: the controller keeps working on the next good measurement
            u = mpc(t, np.zeros(4))
        assert_control(mpc, u)
        t += mpc.dt
    assert len(mpc.stats.t) == min(mpc._core.calls, kw["history_capacity"])
