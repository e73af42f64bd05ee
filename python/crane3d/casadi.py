"""CasADi functions backed by the compiled crane3d core (optional extra: ``casadi``).

    >>> import casadi as ca
    >>> import crane3d, crane3d.casadi
    >>> F = crane3d.casadi.rhs_function(crane3d.Crane())       # F(x, u) -> x'
    >>> Phi = crane3d.casadi.step_function(crane3d.Crane(), 0.1, n=50)

Both are ``casadi.Function`` objects that CasADi's integrators, ``nlpsol`` (IPOPT) and
``Opti`` use like any other. Their derivatives are the core's:

- the Jacobian is analytic: ``Crane.linearize`` for F, the forward sensitivities of the
  explicit Runge-Kutta step (``Crane.step(..., sensitivities=True)``) for Phi, exact for
  the computed x+;
- forward and reverse directional derivatives are products with that Jacobian, built as
  CasADi expressions, so they are differentiable in turn;
- second derivatives (what IPOPT's exact Hessian and CasADi's integrators with forward
  sensitivities ask for: the derivatives of the Jacobian): for F, ``Crane.hessian``
  (forward-mode AD through the analytic Jacobian, exact; central differences of it at
  rest, where F is not twice differentiable in every direction); for Phi, central
  differences of the step's sensitivities (relative error ~1e-7). They never replace the
  first derivatives, and ``second_order=False`` makes asking for them an error instead.

With ``n > 1`` a function takes n columns at once, x (8, n) and u (2, n), and evaluates all
of them in one C++ call (on several threads for large n): in multiple shooting, pass the
N interval states together instead of calling a one-column function N times. Its
Jacobian is block diagonal and declared sparse.

Errors (a state outside the model's domain, a NaN, a failed step): with on_error="raise"
(the default) CasADi's own exception (RuntimeError) carrying crane3d's message; inside an
expression graph or a solver, CasADi also prints the failing call's inputs and, in IPOPT,
a warning per rejected trial point. on_error="fail" reports a failed evaluation without a
message and prints nothing: IPOPT takes it as a rejected trial point and backs off, a
direct call raises CasADi's "Evaluation failed". Wrong input shapes are rejected by
CasADi when the function is called.
"""

from __future__ import annotations

import numbers
import sys

import casadi as ca
import numpy as np

from ._core import Crane

__all__ = ["rhs_function", "step_function"]

NX, NU = 8, 2
# Central-difference step of the second derivatives, relative to max(1, |z|): about the
# cube root of the machine epsilon, which balances truncation and rounding.
_H = 6e-6


# Every function made here. CasADi keeps only a weak link to a Python callback: a function
# used in an expression and then dropped, as in Function("f", [x, u], [rhs_function(c)(x,
# u)]), would otherwise be collected and its calls fail ("Callback object has been
# deleted"). The price: they live as long as the process (build them once, reuse them).
_alive: list = []


def _blockdiag(n: int, rows: int, cols: int) -> ca.Sparsity:
    return ca.kron(ca.DM.eye(n), ca.DM.ones(rows, cols)).sparsity()


class _Model:
    """What a function evaluates: values and Jacobians of n columns, through the core."""

    def __init__(
        self, crane: Crane, n: int, value, jac, on_error: str = "raise", jac_derivative=None
    ):
        self.crane, self.n, self.on_error = crane, n, on_error
        self._value, self._jac = value, jac
        self._jac_derivative = jac_derivative

    def value(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self._value(X, U)

    def jac(self, X: np.ndarray, U: np.ndarray):
        return self._jac(X, U)  # (n, 8, 8), (n, 8, 2)

    def jac_derivative(self, X: np.ndarray, U: np.ndarray):
        """d(dF/dx) and d(dF/du) by (x_k, u_k), per column k: (n, 8, 8, 10), (n, 8, 2, 10).
        The model's own second derivatives if it has them, else central differences of
        the analytic Jacobian, all 20 shifted points in one call."""
        if self._jac_derivative is not None:
            return self._jac_derivative(X, U)
        n = X.shape[0]
        Z = np.concatenate([X, U], axis=1)  # (n, 10)
        h = _H * np.maximum(1.0, np.abs(Z))  # (n, 10)
        shifts = np.zeros((2, NX + NU, n, NX + NU))
        for j in range(NX + NU):
            shifts[0, j, :, j] = h[:, j]
            shifts[1, j, :, j] = -h[:, j]
        Zs = (Z[None, None] + shifts).reshape(-1, NX + NU)
        A, B = self._jac(Zs[:, :NX], Zs[:, NX:])
        A = A.reshape(2, NX + NU, n, NX, NX)
        B = B.reshape(2, NX + NU, n, NX, NU)
        scale = 1.0 / (2.0 * h.T)[:, :, None, None]  # (10, n, 1, 1)
        dA = ((A[0] - A[1]) * scale).transpose(1, 2, 3, 0)
        dB = ((B[0] - B[1]) * scale).transpose(1, 2, 3, 0)
        return dA, dB


def _columns(buf, n: int, width: int) -> np.ndarray:
    # A CasADi (width, n) dense buffer is column-major: the rows of an (n, width) array.
    return np.frombuffer(buf, dtype=np.float64).reshape(n, width)


def _writable(buf):
    """The output buffer, or None where CasADi does not want that output (a NULL pointer
    in its C interface: nothing may be written there)."""
    if buf is None:
        return None
    a = np.frombuffer(buf, dtype=np.float64)
    return a if a.size else None


def _raise_quietly(err: BaseException):
    """Raise err out of a callback. CasADi turns it into its own RuntimeError carrying the
    message, but first hands it to sys.excepthook, which prints a traceback: the one-shot
    hook installed here swallows that one report (and only it) and restores the previous
    hook, so the error reaches the caller as an exception, without a traceback on stderr."""
    previous = sys.excepthook

    def once(kind, value, tb):
        sys.excepthook = previous
        if value is not err:
            previous(kind, value, tb)

    sys.excepthook = once
    raise err


class _Base(ca.Callback):
    """Common plumbing: two inputs x (8, n), u (2, n), the buffers interface, and the
    references that keep derived functions alive (CasADi holds them weakly)."""

    def __init__(self, model: _Model):
        ca.Callback.__init__(self)
        self.model = model
        self.n = model.n
        self._keep = []

    def get_n_in(self):
        return 2

    def get_name_in(self, i):
        return ("x", "u")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(NX if i == 0 else NU, self.n)

    def has_eval_buffer(self):
        return True

    def _inputs(self, arg):
        return _columns(arg[0], self.n, NX), _columns(arg[1], self.n, NU)


class _Value(_Base):
    """x, u -> f (8, n): F(x, u) or the step x+."""

    def __init__(self, name: str, model: _Model, second_order: bool, opts: dict):
        super().__init__(model)
        self._second_order = second_order
        self.construct(name, opts)

    def get_n_out(self):
        return 1

    def get_name_out(self, i):
        return "f"

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(NX, self.n)

    def eval_buffer(self, arg, res):
        try:
            return self._eval(arg, res)
        except Exception as e:  # noqa: BLE001 - every error goes back through CasADi
            if self.model.on_error == "fail":
                return 1  # a failed evaluation, without a message
            _raise_quietly(e)

    def _eval(self, arg, res):
        out = _writable(res[0])
        if out is not None:
            X, U = self._inputs(arg)
            out[:] = self.model.value(X, U).ravel()
        return 0

    # Without these, CasADi takes the Jacobian as dense and colours it with 10 n seeds.
    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return _blockdiag(self.n, NX, NX if iind == 0 else NU)

    # The Jacobian callback, created once and shared by every derivative.
    def _lin(self) -> _Jacobian:
        if not hasattr(self, "_lin_cb"):
            self._lin_cb = _Jacobian(self.name() + "_lin", self.model, self._second_order, {})
        return self._lin_cb

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        # the callback itself, with CasADi's signature (x, u, nominal f) -> (df/dx, df/du):
        # outputs nobody uses reach it as NULL and are skipped
        fn = _Jacobian(name, self.model, self._second_order, opts, (inames, onames))
        self._keep.append(fn)
        return fn

    def has_forward(self, nfwd):
        return True

    def get_forward(self, nfwd, name, inames, onames, opts):
        n = self.n
        x = ca.MX.sym("x", NX, n)
        u = ca.MX.sym("u", NU, n)
        f = ca.MX.sym("f", ca.Sparsity(NX, n))
        dx = ca.MX.sym("fwd_x", NX, n * nfwd)
        du = ca.MX.sym("fwd_u", NU, n * nfwd)
        Jx, Ju = self._lin()(x, u)
        cols = []
        for d in range(nfwd):
            sx = ca.vec(dx[:, d * n : (d + 1) * n])
            su = ca.vec(du[:, d * n : (d + 1) * n])
            cols.append(ca.reshape(ca.mtimes(Jx, sx) + ca.mtimes(Ju, su), NX, n))
        fn = ca.Function(name, [x, u, f, dx, du], [ca.horzcat(*cols)], inames, onames, opts)
        self._keep.append(fn)
        return fn

    def has_reverse(self, nadj):
        return True

    def get_reverse(self, nadj, name, inames, onames, opts):
        n = self.n
        x = ca.MX.sym("x", NX, n)
        u = ca.MX.sym("u", NU, n)
        f = ca.MX.sym("f", ca.Sparsity(NX, n))
        lam = ca.MX.sym("adj_f", NX, n * nadj)
        Jx, Ju = self._lin()(x, u)
        ax, au = [], []
        for d in range(nadj):
            s = ca.vec(lam[:, d * n : (d + 1) * n])
            ax.append(ca.reshape(ca.mtimes(Jx.T, s), NX, n))
            au.append(ca.reshape(ca.mtimes(Ju.T, s), NU, n))
        fn = ca.Function(
            name, [x, u, f, lam], [ca.horzcat(*ax), ca.horzcat(*au)], inames, onames, opts
        )
        self._keep.append(fn)
        return fn


class _Jacobian(_Base):
    """x, u -> (df/dx, df/du): block-diagonal (8n, 8n) and (8n, 2n), analytic. As the
    Jacobian function CasADi asks for (names given), it takes the nominal output f as a
    third, empty input."""

    def __init__(self, name: str, model: _Model, second_order: bool, opts: dict, names=None):
        super().__init__(model)
        self._second_order = second_order
        self._names = names
        self.construct(name, opts)

    def get_n_in(self):
        return 3 if self._names else 2

    def get_name_in(self, i):
        return self._names[0][i] if self._names else ("x", "u")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity(NX, self.n) if i == 2 else super().get_sparsity_in(i)

    def get_n_out(self):
        return 2

    def get_name_out(self, i):
        return self._names[1][i] if self._names else ("jac_x", "jac_u")[i]

    def get_sparsity_out(self, i):
        return _blockdiag(self.n, NX, NX if i == 0 else NU)

    def eval_buffer(self, arg, res):
        try:
            return self._eval(arg, res)
        except Exception as e:  # noqa: BLE001
            if self.model.on_error == "fail":
                return 1  # a failed evaluation, without a message
            _raise_quietly(e)

    def _eval(self, arg, res):
        ox, ou = _writable(res[0]), _writable(res[1])
        if ox is None and ou is None:
            return 0
        X, U = self._inputs(arg)
        A, B = self.model.jac(X, U)
        # nonzeros of a block-diagonal CCS matrix: block by block, column by column
        if ox is not None:
            ox[:] = A.transpose(0, 2, 1).ravel()
        if ou is not None:
            ou[:] = B.transpose(0, 2, 1).ravel()
        return 0

    # rows: the nonzeros of the output, block by block; each block depends on its column
    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        rows = NX * (NX if oind == 0 else NU)
        if iind == 2:  # the empty nominal output
            return ca.Sparsity(rows * self.n, 0)
        return _blockdiag(self.n, rows, NX if iind == 0 else NU)

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        if not self._second_order:
            raise RuntimeError(
                f"{self.name()}: second derivatives are off (second_order=False); use "
                "IPOPT's hessian_approximation='limited-memory', or build the function "
                "with second_order=True"
            )
        n = self.n
        x = ca.MX.sym("x", NX, n)
        u = ca.MX.sym("u", NU, n)
        ins = [x, u]
        if self._names:
            ins.append(ca.MX.sym("f", ca.Sparsity(NX, n)))
        jx = ca.MX.sym("jx", ca.Sparsity(*self.sparsity_out(0).size()))
        ju = ca.MX.sym("ju", ca.Sparsity(*self.sparsity_out(1).size()))
        if not hasattr(self, "_hess_cb"):
            self._hess_cb = _SecondDerivative(self.name() + "_d2", self.model, {})
        d_xx, d_xu, d_ux, d_uu = self._hess_cb(x, u)
        outs = [d_xx, d_xu, d_ux, d_uu]
        if self._names:  # and the (empty) derivatives by the nominal output
            zero = [ca.MX(ca.Sparsity(o.size1(), NX * n)) for o in (d_xx, d_ux)]
            outs = [d_xx, d_xu, zero[0], d_ux, d_uu, zero[1]]
        fn = ca.Function(name, [*ins, jx, ju], outs, inames, onames, opts)
        self._keep.append(fn)
        return fn


class _SecondDerivative(_Base):
    """x, u -> the Jacobians of vec(df/dx) and vec(df/du) by x and u (central differences
    of the analytic Jacobian), rows indexed by the entries of the (sparse) Jacobians."""

    def __init__(self, name: str, model: _Model, opts: dict):
        super().__init__(model)
        n = self.n
        self._sp = []
        self._perm = []
        for cols_out in (NX, NU):
            nrow_vec = (NX * n) * (cols_out * n)  # numel of the Jacobian output
            k, c, r = np.meshgrid(np.arange(n), np.arange(cols_out), np.arange(NX), indexing="ij")
            # the output entry (row 8k + r, column cols_out k + c), column-major index
            out_idx = (NX * k + r) + (cols_out * k + c) * (NX * n)
            for width in (NX, NU):
                j = np.arange(width)
                rows = np.repeat(out_idx.ravel(), width)
                cols = (np.repeat(k.ravel(), width) * width) + np.tile(j, out_idx.size)
                sp, mapping = ca.Sparsity.triplet(
                    nrow_vec, width * n, rows.tolist(), cols.tolist(), True
                )
                self._sp.append(sp)
                self._perm.append(np.asarray(mapping, dtype=np.int64))
        self.construct(name, opts)

    def get_n_out(self):
        return 4

    def get_name_out(self, i):
        return ("jac_x_x", "jac_x_u", "jac_u_x", "jac_u_u")[i]

    def get_sparsity_out(self, i):
        return self._sp[i]

    def eval_buffer(self, arg, res):
        try:
            return self._eval(arg, res)
        except Exception as e:  # noqa: BLE001
            if self.model.on_error == "fail":
                return 1  # a failed evaluation, without a message
            _raise_quietly(e)

    def _eval(self, arg, res):
        outs = [_writable(r) for r in res]
        if all(o is None for o in outs):
            return 0
        X, U = self._inputs(arg)
        dA, dB = self.model.jac_derivative(X, U)  # (n, 8, 8, 10), (n, 8, 2, 10)
        # triplets were listed in the order (k, c, r, j): entries of (n, c, r, j) arrays
        blocks = (
            dA[..., :NX].transpose(0, 2, 1, 3),
            dA[..., NX:].transpose(0, 2, 1, 3),
            dB[..., :NX].transpose(0, 2, 1, 3),
            dB[..., NX:].transpose(0, 2, 1, 3),
        )
        for o, vals, perm in zip(outs, blocks, self._perm):
            if o is not None:
                o[perm] = vals.ravel()
        return 0


def _check(crane, n, on_error) -> int:
    if not isinstance(crane, Crane):
        raise TypeError(f"crane must be a crane3d.Crane, got {type(crane).__name__}")
    if on_error not in ("raise", "fail"):
        raise ValueError(f"on_error must be 'raise' or 'fail', got {on_error!r}")
    if not isinstance(n, numbers.Integral) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    return int(n)


def rhs_function(
    crane: Crane,
    n: int = 1,
    *,
    name: str = "crane_rhs",
    second_order: bool = True,
    on_error: str = "raise",
) -> ca.Function:
    """F(x, u) -> x' as a casadi.Function, x (8, n), u (2, n), backed by Crane.rhs.

    Jacobian: Crane.linearize (analytic); forward and reverse derivatives: products with
    it; second derivatives: Crane.hessian (second_order=False: an error).
    With n > 1, the n columns are evaluated in one call. on_error: see the module doc."""
    n = _check(crane, n, on_error)

    def value(X, U):
        return crane.rhs(X, U)

    def jac(X, U):
        return crane.linearize(X, U)

    def jac_derivative(X, U):
        H = crane.hessian(X, U)  # (n, 8, 10, 10)
        return H[:, :, :NX, :], H[:, :, NX:, :]

    model = _Model(crane, n, value, jac, on_error, jac_derivative)
    fn = _Value(name, model, second_order, {})
    _alive.append(fn)
    return fn


def step_function(
    crane: Crane,
    dt: float,
    n: int = 1,
    *,
    method: str = "dop853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    name: str = "crane_step",
    second_order: bool = True,
    on_error: str = "raise",
) -> ca.Function:
    """The discrete step x+ = Phi(x, u, dt) (u held over dt) as a casadi.Function, x (8, n),
    u (2, n), backed by Crane.step, for multiple shooting.

    Jacobian: the step's forward sensitivities (dx+/dx, dx+/du, exact for the computed x+);
    second derivatives: central differences of them. method: 'dop853' or 'dopri5' (the
    sensitivities need an explicit Runge-Kutta method). With n > 1 the n intervals are
    stepped in one call (one C++ batch, on several threads for large n). on_error: see
    the module doc."""
    n = _check(crane, n, on_error)
    if not isinstance(dt, numbers.Real) or isinstance(dt, bool) or not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
    if method not in ("dop853", "dopri5"):
        raise ValueError(
            f"method must be 'dop853' or 'dopri5' (the step's sensitivities need an explicit "
            f"Runge-Kutta method), got {method!r}"
        )
    kw = {"method": method, "rtol": rtol, "atol": atol, "max_steps": max_steps}
    crane.step(np.zeros(NX), np.zeros(NU), float(dt), **kw)  # validates the options now
    dt = float(dt)

    def value(X, U):
        return crane.step(X, U, dt, **kw)

    def jac(X, U):
        _, A, B = crane.step(X, U, dt, sensitivities=True, **kw)
        return A, B

    fn = _Value(name, _Model(crane, n, value, jac, on_error), second_order, {})
    _alive.append(fn)
    return fn
