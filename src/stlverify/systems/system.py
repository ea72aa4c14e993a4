"""A continuous stochastic system ``x⁺ = f(x, u) + w`` from a JSON system file, validated.

The file (docs/continuous.md, "The system file") has the fields

- ``states``: the names of the state variables, the signals a formula reads;
- ``domain``: a box ``[[lo, hi], …]``, one pair per state, ``lo < hi``;
- ``dynamics``: one of
  ``{"A": …, "B": …, "c": …}`` (affine, ``f(x, u) = A x + B u + c``; ``c`` optional),
  ``{"f": "module:function", "lipschitz": L}`` (``‖f(x, u) − f(y, u)‖_∞ ≤ L ‖x − y‖_∞``) or
  ``{"f": "module:function", "bounds": "module:function"}`` (an interval extension:
  ``bounds(lo, hi, u)`` returns a box containing ``f(x, u)`` for every x in ``[lo, hi]``);
- ``inputs``: a finite, non-empty list of input vectors (a number is a 1-vector);
- ``noise``: Gaussian with mean 0, independent per axis ``{"std": […]}`` or a full covariance
  ``{"cov": […]}`` (symmetric, positive definite).

``f`` is vectorised: ``f(x, u)`` takes ``x`` of shape ``(N, n)`` and one input ``u`` of shape
``(m,)`` and returns ``(N, n)``; ``bounds(lo, hi, u)`` takes two ``(N, n)`` arrays and returns
two. A ``module`` is looked up first as ``module.py`` beside the system file, then on
``sys.path``.

Examples
--------
>>> system = system_from_dict({
...     "states": ["x"], "domain": [[0, 10]],
...     "dynamics": {"A": [[0.9]], "B": [[1.0]], "c": [0.5]},
...     "inputs": [[0], [1]], "noise": {"std": [0.2]}})
>>> system.n_states, system.n_inputs, system.kind
(1, 2, 'affine')
>>> lo, hi = system.image(np.array([[2.0]]), np.array([[3.0]]), 1)
>>> bool(lo[0, 0] <= 0.9 * 2 + 1.5 <= 0.9 * 3 + 1.5 <= hi[0, 0])
True
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stlverify.errors import ModelError
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text

__all__ = ["System", "load_system", "system_from_dict", "DYNAMICS_KINDS", "ROUNDING_UNIT"]

#: The three forms of ``dynamics``.
DYNAMICS_KINDS = ("affine", "lipschitz", "interval")

#: ``2**-52``: twice the unit roundoff of float64, the unit of the error bounds below.
ROUNDING_UNIT = 2.0**-52

#: Relative slack put around a user function's values (its own rounding is its author's).
_USER_SLACK = 1e-12


def _down(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, -np.inf)


def _up(x: np.ndarray) -> np.ndarray:
    return np.nextafter(x, np.inf)


def _matrix(value: object, what: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: expected a matrix of numbers, got {value!r:.80}") from None
    if array.ndim != 2 or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        wanted = " x ".join("?" if s is None else str(s) for s in shape)
        raise ModelError(f"{what}: expected a {wanted} matrix, got shape {array.shape}")
    _finite(array, what)
    return array


def _vector(value: object, what: str, length: int | None) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{what}: expected a list of numbers, got {value!r:.80}") from None
    if array.ndim != 1 or (length is not None and len(array) != length):
        raise ModelError(
            f"{what}: expected a list of {length if length is not None else 'some'} numbers, "
            f"got shape {array.shape}"
        )
    _finite(array, what)
    return array


def _finite(array: np.ndarray, what: str) -> None:
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        index = tuple(int(i) for i in bad[0])
        raise ModelError(f"{what}{list(index)}: expected a finite number, got {array[index]}")


def _is_object(value: object) -> bool:
    return isinstance(value, Mapping)


def _resolve(reference: object, what: str, folder: Path | None) -> Callable:
    """``"module:function"`` -> the function (``module.py`` beside the file first)."""
    if not isinstance(reference, str) or reference.count(":") != 1:
        raise ModelError(f"{what}: expected 'module:function', got {reference!r:.80}")
    module_name, name = reference.split(":")
    if not module_name or not name or not name.isidentifier():
        raise ModelError(f"{what}: expected 'module:function', got {reference!r:.80}")
    module = None
    try:
        if folder is not None and all(p.isidentifier() for p in module_name.split(".")):
            candidate = folder.joinpath(*module_name.split(".")).with_suffix(".py")
            if candidate.is_file():
                spec = importlib.util.spec_from_file_location(
                    f"stlverify_user_{module_name.replace('.', '_')}", candidate)
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
        if module is None:
            module = importlib.import_module(module_name)
    except Exception as failure:  # the user's module may raise anything while importing
        raise ModelError(
            f"{what}: cannot import module {module_name!r}: {type(failure).__name__}: {failure}"
        ) from None
    function = getattr(module, name, None)
    if not callable(function):
        raise ModelError(f"{what}: module {module_name!r} has no function {name!r}")
    return function


@dataclass(frozen=True, eq=False)
class System:
    """A discrete-time stochastic system ``x⁺ = f(x, u) + w`` on a box domain.

    Build one with :func:`load_system` or :func:`system_from_dict`.

    Attributes
    ----------
    states : tuple of str
        The state variables' names, n of them.
    domain : ndarray of float64, shape ``(n, 2)``
    inputs : ndarray of float64, shape ``(U, m)``
    kind : str
        One of :data:`DYNAMICS_KINDS`.
    A, B, c : ndarray or None
        The affine dynamics' matrices (``(n, n)``, ``(n, m)``, ``(n,)``).
    f, bounds : callable or None
        The user's functions for the other two kinds.
    lipschitz : float or None
    noise_std : ndarray of float64, shape ``(n,)``
        Per-axis standard deviation of the independent part of the noise: the noise itself
        when it is diagonal; with a full covariance Σ, ``sqrt(d)`` with ``d I ⪯ Σ``.
    noise_cov : ndarray of float64, shape ``(n, n)``
        The covariance (diagonal when the file gave ``std``).
    residual_std : ndarray of float64, shape ``(n,)``
        Per-axis standard deviation of the correlated rest ``Σ − d I`` (zeros when diagonal).
    """

    states: tuple[str, ...]
    domain: np.ndarray
    inputs: np.ndarray
    kind: str
    noise_std: np.ndarray
    noise_cov: np.ndarray
    residual_std: np.ndarray
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    c: np.ndarray | None = None
    f: Callable | None = None
    bounds: Callable | None = None
    lipschitz: float | None = None
    source: str = field(default="<dict>")

    @property
    def n_states(self) -> int:
        """n, the state dimension."""
        return len(self.states)

    @property
    def n_inputs(self) -> int:
        """U, the number of inputs."""
        return len(self.inputs)

    @property
    def diagonal_noise(self) -> bool:
        """Whether the noise is independent per axis."""
        return not self.residual_std.any()

    # -- the mean ----------------------------------------------------------------------------

    def _call(self, function: Callable, what: str, *arguments: np.ndarray) -> Any:
        try:
            with np.errstate(all="ignore"):
                return function(*arguments)
        except Exception as failure:  # a user function may raise anything
            raise ModelError(
                f"{self.source}: dynamics {what} raised {type(failure).__name__}: {failure}"
            ) from None

    def _check_output(self, value: object, what: str, rows: int) -> np.ndarray:
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelError(f"{self.source}: dynamics {what} returned {type(value).__name__}, "
                             f"expected an array of shape ({rows}, {self.n_states})") from None
        if array.shape != (rows, self.n_states):
            raise ModelError(f"{self.source}: dynamics {what} returned shape {array.shape}, "
                             f"expected ({rows}, {self.n_states})")
        if not np.isfinite(array).all():
            raise ModelError(f"{self.source}: dynamics {what} returned a non-finite value")
        return array

    def mean(self, x: np.ndarray, u: int) -> np.ndarray:
        """``f(x, inputs[u])`` for states x of shape ``(N, n)``; returns ``(N, n)``."""
        x = np.asarray(x, dtype=np.float64)
        if self.kind == "affine":
            return x @ self.A.T + self.B @ self.inputs[u] + self.c
        value = self._call(self.f, "f", x, self.inputs[u].copy())
        return self._check_output(value, "f", len(x))

    def image(self, lo: np.ndarray, hi: np.ndarray, u: int) -> tuple[np.ndarray, np.ndarray]:
        """A box containing ``f(x, inputs[u])`` for every x in each box ``[lo, hi]``.

        Parameters
        ----------
        lo, hi : ndarray of float64, shape ``(N, n)``
        u : int
            The input's index.

        Returns
        -------
        lo, hi : ndarray of float64, shape ``(N, n)``
            Rounded outward: for the affine kind an exact enclosure in real arithmetic plus a
            bound on its floating-point error; for the other kinds the user's claim widened
            by a relative ``1e-12``.
        """
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        if self.kind == "affine":
            A, n = self.A, self.n_states
            # min / max of a_ij x_j over [lo_j, hi_j] per term, then summed
            products_lo = A[None, :, :] * lo[:, None, :]
            products_hi = A[None, :, :] * hi[:, None, :]
            low = np.minimum(products_lo, products_hi).sum(axis=2)
            high = np.maximum(products_lo, products_hi).sum(axis=2)
            offset = self.B @ self.inputs[u] + self.c
            scale = (np.maximum(np.abs(products_lo), np.abs(products_hi)).sum(axis=2)
                     + np.abs(self.B) @ np.abs(self.inputs[u]) + np.abs(self.c))
            # products, an (n + m + 1)-term sum: at most (n + m + 3) u · Σ|terms| (γ bound)
            error = (n + self.inputs.shape[1] + 4) * ROUNDING_UNIT * scale + 1e-300
            return _down(low + offset - error), _up(high + offset + error)
        if self.kind == "lipschitz":
            centre = (lo + hi) / 2.0
            radius = _up(np.max(hi - lo, axis=1, keepdims=True) / 2.0)
            value = self.mean(centre, u)
            spread = _up(self.lipschitz * radius + _USER_SLACK * (np.abs(value) + 1.0))
            return _down(value - spread), _up(value + spread)
        result = self._call(self.bounds, "bounds", lo.copy(), hi.copy(), self.inputs[u].copy())
        if not isinstance(result, tuple | list) or len(result) != 2:
            raise ModelError(f"{self.source}: dynamics bounds returned {type(result).__name__}, "
                             "expected a pair (lo, hi)")
        low = self._check_output(result[0], "bounds (lo)", len(lo))
        high = self._check_output(result[1], "bounds (hi)", len(lo))
        if (low > high).any():
            raise ModelError(f"{self.source}: dynamics bounds returned lo > hi")
        slack = _USER_SLACK * (np.abs(low) + np.abs(high) + 1.0)
        return _down(low - slack), _up(high + slack)

    # -- the true system ---------------------------------------------------------------------

    def step(self, x: np.ndarray, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One step of the true system from states x ``(N, n)`` under input indices u ``(N,)``."""
        x = np.asarray(x, dtype=np.float64)
        following = np.empty_like(x)
        for index in np.unique(u):  # a loop over inputs
            rows = np.flatnonzero(u == index)
            following[rows] = self.mean(x[rows], int(index))
        noise = rng.standard_normal(x.shape)
        return following + noise @ np.linalg.cholesky(self.noise_cov).T


def _check_names(states: object, what: str) -> tuple[str, ...]:
    if not isinstance(states, list) or not states:
        raise ModelError(f"{what}: expected a non-empty list of names, got {states!r:.80}")
    for i, name in enumerate(states):
        if not isinstance(name, str) or not name.isidentifier():
            raise ModelError(f"{what}[{i}]: expected a variable name, got {name!r:.80}")
    if len(set(states)) != len(states):
        raise ModelError(f"{what}: expected distinct names, got {states!r:.80}")
    return tuple(states)


def _noise(noise: object, n: int, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not _is_object(noise) or len(noise) != 1 or not ({"std"} | {"cov"}) & set(noise):
        raise ModelError(f"{where}noise: expected {{\"std\": [...]}} or {{\"cov\": [[...]]}}, "
                         f"got {noise!r:.80}")
    if "std" in noise:
        std = _vector(noise["std"], f"{where}noise.std", n)
        if (std <= 0).any():
            raise ModelError(f"{where}noise.std: expected positive numbers, got {std.tolist()}")
        return std, np.diag(std**2), np.zeros(n)
    cov = _matrix(noise["cov"], f"{where}noise.cov", (n, n))
    if not np.array_equal(cov, cov.T):
        raise ModelError(f"{where}noise.cov: expected a symmetric matrix")
    try:
        np.linalg.cholesky(cov)
        smallest = float(np.linalg.eigvalsh(cov)[0])
    except np.linalg.LinAlgError:
        smallest = -1.0
    if not smallest > 0:
        raise ModelError(f"{where}noise.cov: expected a positive definite matrix, got one with "
                         f"smallest eigenvalue {smallest:.3g}")
    # the independent part d I with d below λ_min (0.1 % margin for the eigen-solver's error)
    d = 0.999 * smallest
    try:
        np.linalg.cholesky(cov - d * np.eye(n))
    except np.linalg.LinAlgError:  # pragma: no cover - a wildly conditioned matrix
        raise ModelError(f"{where}noise.cov: too ill-conditioned to split") from None
    residual = np.maximum(np.diag(cov) - d, 0.0)
    residual_std = _up(np.sqrt(residual) * (1 + 1e-12))
    if np.count_nonzero(cov - np.diag(np.diag(cov))) == 0:
        return np.sqrt(np.diag(cov)), cov, np.zeros(n)
    return np.full(n, math.sqrt(d) * (1 - 1e-12)), cov, residual_std


def system_from_dict(data: object, *, source: str = "<dict>",
                     folder: str | os.PathLike[str] | None = None) -> System:
    """A :class:`System` from the decoded JSON of a system file.

    Parameters
    ----------
    data : dict
    source : str
        What to call it in messages (the file name).
    folder : path, optional
        Where ``module.py`` files of ``dynamics`` are looked up first.

    Raises
    ------
    ModelError
        Naming the first bad field: a missing or unknown key, a NaN or infinite number, a
        domain of zero width, a covariance that is not positive definite, a function that
        cannot be imported or that fails on the domain's centre.
    """
    where = f"{source}: "
    if not _is_object(data):
        raise ModelError(f"{where}expected a JSON object, got {type(data).__name__}")
    required = ("states", "domain", "dynamics", "inputs", "noise")
    for key in required:
        if key not in data:
            raise ModelError(f"{where}missing field {key!r}")
    unknown = sorted(set(data) - set(required) - {"name", "description"})
    if unknown:
        raise ModelError(f"{where}unknown field {unknown[0]!r} (expected {', '.join(required)})")
    states = _check_names(data["states"], f"{where}states")
    n = len(states)
    domain = _matrix(data["domain"], f"{where}domain", (n, 2))
    for i, (lo, hi) in enumerate(domain):
        if not lo < hi:
            raise ModelError(f"{where}domain[{i}]: expected lo < hi, got [{lo}, {hi}] "
                             "(a domain of zero width)")
    raw_inputs = data["inputs"]
    if not isinstance(raw_inputs, list) or not raw_inputs:
        raise ModelError(f"{where}inputs: expected a non-empty list of input vectors")
    rows = [[u] if isinstance(u, int | float) and not isinstance(u, bool) else u
            for u in raw_inputs]
    inputs = _matrix(rows, f"{where}inputs", (len(rows), None))
    if inputs.shape[1] == 0:
        raise ModelError(f"{where}inputs: expected input vectors of length at least 1")
    m = inputs.shape[1]
    std, cov, residual = _noise(data["noise"], n, where)
    dynamics = data["dynamics"]
    if not _is_object(dynamics):
        raise ModelError(f"{where}dynamics: expected an object, got {dynamics!r:.80}")
    base = dict(states=states, domain=domain, inputs=inputs, noise_std=std, noise_cov=cov,
                residual_std=residual, source=source)
    location = None if folder is None else Path(folder)
    keys = set(dynamics)
    if "A" in keys:
        extra = sorted(keys - {"A", "B", "c"})
        if extra or "B" not in keys:
            raise ModelError(f"{where}dynamics: affine dynamics take A, B and c, got keys "
                             f"{sorted(keys)}")
        A = _matrix(dynamics["A"], f"{where}dynamics.A", (n, n))
        B = _matrix(dynamics["B"], f"{where}dynamics.B", (n, m))
        c = (_vector(dynamics["c"], f"{where}dynamics.c", n) if "c" in dynamics
             else np.zeros(n))
        return System(kind="affine", A=A, B=B, c=c, **base)
    if keys == {"f", "lipschitz"}:
        L = dynamics["lipschitz"]
        if isinstance(L, bool) or not isinstance(L, int | float) or not math.isfinite(L) \
                or L < 0:
            raise ModelError(f"{where}dynamics.lipschitz: expected a finite number >= 0, "
                             f"got {L!r:.80}")
        f = _resolve(dynamics["f"], f"{where}dynamics.f", location)
        system = System(kind="lipschitz", f=f, lipschitz=float(L), **base)
    elif keys == {"f", "bounds"}:
        f = _resolve(dynamics["f"], f"{where}dynamics.f", location)
        bounds = _resolve(dynamics["bounds"], f"{where}dynamics.bounds", location)
        system = System(kind="interval", f=f, bounds=bounds, **base)
    else:
        raise ModelError(f"{where}dynamics: expected keys A, B, c (affine), f and lipschitz, or "
                         f"f and bounds; got {sorted(keys)}")
    # try the functions once on the domain, so that a broken one fails here, in one line
    centre = domain.mean(axis=1)[None, :]
    system.mean(centre, 0)
    system.image(domain[:, 0][None, :], domain[:, 1][None, :], 0)
    return system


def load_system(path: str | os.PathLike[str], *,
                max_input_size: int = DEFAULT_MAX_INPUT_SIZE) -> System:
    """Read and validate a system file (see the module docstring).

    Raises
    ------
    ModelError
        For a file that cannot be read, is not JSON, or is not a valid system.
    """
    text = read_text(path, what="system file", error=ModelError, max_input_size=max_input_size)
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as failure:
        raise ModelError(f"{os.fspath(path)}: not JSON: {failure.msg} at line {failure.lineno} "
                         f"column {failure.colno}") from None
    except ValueError as failure:
        raise ModelError(f"{os.fspath(path)}: {failure}") from None
    except RecursionError:
        raise ModelError(f"{os.fspath(path)}: nested too deeply") from None
    return system_from_dict(data, source=os.fspath(path), folder=Path(path).resolve().parent)


def _reject_constant(name: str) -> None:
    raise ValueError(f"expected finite numbers, got {name}")

