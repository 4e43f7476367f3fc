"""The optimal height without a search: a predictor trained on a design map.

A design map (``+experiment=design_map``) decides the height at thousands of points over
(A, mu, g). ``HeightPredictor.fit`` turns its table into a small model of the optimal height
h_opt(A, mu, g) for that plant; ``predict`` evaluates it vectorised; ``save`` / ``load`` keep
it in a small versioned ``.npz`` file that records the plant's parameters, the domain, the
code that made the map and the model's error on held-out points labelled by dense scans.

Four kinds of model (chosen by measurement, ``reports/benchmark.md``, section "predictor"):

- ``pchip``: a monotone cubic (PCHIP, Fritsch and Carlson) of log h_opt along each axis of
  (log A, mu, g) in turn, through the map's nodes: smooth where the map is, and no overshoot
  where the optimum jumps between branches (between two nodes it stays between their
  values); the shipped kind;
- ``interpolation``: linear in (log A, mu, g) of log h_opt between the map's nodes;
- ``linear_law``: the paper's linear law h_opt = a(mu, g) A + b(mu, g), fitted at each (mu, g)
  node of the map and interpolated between nodes;
- ``network``: a small neural network (3 -> 24 -> 24 -> 1, tanh), the paper's suggestion,
  trained by L-BFGS in numpy/scipy from a fixed seed.

The predictor never extrapolates: outside its domain, for a plant whose dynamics differ from
its own (beam, grain or contact parameters), or away from the resonance it was trained at, it
raises ``ValueError`` naming the parameter. ``max_height`` is not part of the dynamics: a
prediction above a plant's ``max_height`` is refused by ``predict_for``, which says so.
"""

from __future__ import annotations

import bisect
import functools
import hashlib
import io
import itertools
import json
import math
import numbers
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.ndimage import map_coordinates
from scipy.optimize import minimize

from atpid.files import write_atomically
from atpid.model.plant import Plant

FORMAT = 1  # the file's version; a file of another version is refused
# KINDS, the models a predictor can be: the names of their fitters (``_FITTERS``, below)
GRID_KINDS = ("pchip", "interpolation")  # the map's nodes and their labels, as they are
AXES = ("amplitude", "grain_mass", "gravity")
# the plant's fields that its dynamics depend on beside the operating point's mu and g
DYNAMICS = tuple(f.name for f in fields(Plant) if f.name not in ("grain_mass", "gravity", "max_height"))
SHIPPED = Path(__file__).with_name("predictors") / "paper.npz"
RESONANCE_TOLERANCE = 1e-6  # relative: the maps are made at the closed-damper resonance


def _finite_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


# each kind's arrays: name -> shape, a letter standing for a length the file sets (n: amplitudes,
# m: grain masses, k: gravities, h: hidden units); the axes must rise and have two nodes or more
_GRID = {"log_amplitude": "n", "grain_mass": "m", "gravity": "k", "log_height": "nmk"}
SHAPES = {
    "pchip": _GRID,
    "interpolation": _GRID,
    "linear_law": {"grain_mass": "m", "gravity": "k", "slope": "mk", "offset": "mk"},
    "network": {
        "w1": (3, "h"),
        "b1": "h",
        "w2": "hh",
        "b2": "h",
        "w3": ("h", 1),
        "b3": (1,),
        "x_mean": (3,),
        "x_std": (3,),
        "y": (2,),
    },
}
GRID_AXES = ("log_amplitude", "grain_mass", "gravity")


def _check_params(kind: str, params: dict[str, np.ndarray]) -> None:
    """``ValueError`` naming the array when a kind's arrays are missing, of the wrong shape or
    type, not finite, or (a grid's axes) not rising."""
    lengths: dict[str, int] = {}
    for key, shape in SHAPES[kind].items():
        if key not in params:
            raise ValueError(f"no array {key!r}, which a {kind} predictor needs")
        value = params[key]
        if value.dtype.kind != "f":
            raise ValueError(f"array {key!r} holds {value.dtype}, not floats")
        if value.ndim != len(shape):
            raise ValueError(f"array {key!r} has {value.ndim} dimensions, a {kind} predictor's has {len(shape)}")
        for size, want in zip(value.shape, shape, strict=True):
            want = lengths.setdefault(want, size) if isinstance(want, str) else want
            if size != want:
                raise ValueError(f"array {key!r} has shape {value.shape}, which does not fit the others")
        if not np.isfinite(value).all():
            raise ValueError(f"array {key!r} holds values that are not finite")
        if key in GRID_AXES and (len(value) < 2 or not (np.diff(value) > 0).all()):
            raise ValueError(f"array {key!r}: a grid axis needs two or more rising nodes")
    if kind == "network" and not (params["x_std"] > 0).all():
        raise ValueError("array 'x_std' must be > 0")


def _real_array(key: str, value: object) -> np.ndarray:
    """``value`` as an array of real numbers; strings, complex numbers and booleans are refused."""
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{key}={value!r}: must be a real number or an array of them (m, -, m/s^2)")
    return array.astype(float)


@dataclass
class HeldOut:
    """Points left out of the fit and labelled by dense scans (``dense_label``), with the
    predictor's height and its robust response there: the predictor's own error record."""

    frame: pd.DataFrame  # amplitude, grain_mass, gravity, h_dense, x_dense, h_pca, h_predicted, x_predicted

    @property
    def height_error_pct(self) -> np.ndarray:
        f = self.frame
        return 100 * np.abs(f.h_predicted - f.h_dense).to_numpy() / f.h_dense.to_numpy()

    @property
    def response_ratio(self) -> np.ndarray:
        return (self.frame.x_predicted / self.frame.x_dense).to_numpy()

    def figures(self) -> dict[str, float]:
        """The record as numbers: points, median, 95th percentile and largest height error (%),
        and the share of points whose response is within 3 % of the dense scan's best."""
        err, ratio = self.height_error_pct, self.response_ratio
        return {
            "points": int(len(err)),
            "median_error_pct": float(np.median(err)),
            "p95_error_pct": float(np.percentile(err, 95)),
            "max_error_pct": float(err.max()),
            "within_3pct_response": float(np.mean(ratio <= 1.03)),
        }

    def summary(self) -> str:
        """The record in a few lines."""
        f = self.figures()
        return (
            f"held-out record: {f['points']} points labelled by dense scans\n"
            f"  height error: median {f['median_error_pct']:.2f} %, 95th percentile {f['p95_error_pct']:.2f} %, "
            f"largest {f['max_error_pct']:.2f} %\n"
            f"  response within 3 % of the best at {100 * f['within_3pct_response']:.0f} % of the points"
        )

    def __repr__(self) -> str:
        f = self.figures()
        return f"HeldOut({f['points']} points, median height error {f['median_error_pct']:.2f} %)"


@dataclass
class HeightPredictor:
    """h_opt(A, mu, g) for one plant, fitted on a design map (``fit``) or read from its file
    (``load``).

    Parameters
    ----------
    kind : str
        One of ``KINDS``.
    params : dict of ndarray
        The model's arrays.
    plant : dict
        The plant's dynamics parameters (``DYNAMICS``) the map was made for.
    domain : dict
        (low, high) of amplitude (m), grain_mass and gravity (m/s^2).
    source : str
        The source hash of the code that made the map.
    max_height : float
        The map's ceiling travel (m).
    heldout : HeldOut, optional
        The held-out record, if evaluated.
    name : str
        How messages name it.
    """

    kind: str
    params: dict[str, np.ndarray] = field(repr=False)
    plant: dict[str, float]
    domain: dict[str, tuple[float, float]]
    source: str = ""
    max_height: float = math.inf
    heldout: HeldOut | None = field(default=None, repr=False)
    name: str = "a fitted predictor"

    def __repr__(self) -> str:
        (a0, a1), (m0, m1), (g0, g1) = (self.domain[k] for k in AXES)
        return f"HeightPredictor({self.kind}, {self.name}: A {a0:g}-{a1:g} m, mu {m0:g}-{m1:g}, g {g0:g}-{g1:g} m/s^2)"

    def summary(self) -> str:
        """What the predictor is for and how good it is, in a few lines."""
        (a0, a1), (m0, m1), (g0, g1) = (self.domain[k] for k in AXES)
        lines = [
            f"height predictor ({self.kind}), {self.name}",
            f"  domain: A {a0:g} to {a1:g} m, mu {m0:g} to {m1:g}, g {g0:g} to {g1:g} m/s^2, at the resonance",
            f"  plant: k_s {self.plant['stiffness']:g} N/m, c_s {self.plant['damping']:g} N s/m, "
            f"m_s {self.plant['beam_mass']:g} kg, r {self.plant['grain_radius']:g} m",
            f"  map's code: {self.source[:16] or 'unknown'}",
        ]
        lines += (
            ["  " + line for line in self.heldout.summary().splitlines()] if self.heldout else ["  no held-out record"]
        )
        return "\n".join(lines)

    # --- fitting ---------------------------------------------------------------------------
    @classmethod
    def fit(cls, table: pd.DataFrame, plant: Plant, *, kind: str = "pchip", source: str = "") -> HeightPredictor:
        """Fit on a design map's table (one ``ok`` row per (amplitude, grain_mass, gravity)
        with its ``h_opt``), for ``plant`` (its mu and g are the table's)."""
        if kind not in KINDS:
            raise ValueError(f"kind={kind!r}: must be one of {', '.join(KINDS)}")
        missing = [c for c in (*AXES, "h_opt", "status") if c not in table]
        if missing:
            raise ValueError(
                f"table: no column {missing[0]!r} (a design map's table has amplitude, grain_mass, "
                "gravity, h_opt and status)"
            )
        rows = table[(table.status == "ok") & np.isfinite(table.h_opt)]
        if (rows.h_opt <= 0).any():
            bad = rows[rows.h_opt <= 0].iloc[0]
            raise ValueError(
                f"table: h_opt={float(bad.h_opt)!r} at amplitude={float(bad.amplitude)!r}, "
                f"grain_mass={float(bad.grain_mass)!r}: a container height must be > 0 m"
            )
        if len(rows) < 8:
            raise ValueError(f"table: {len(rows)} ok rows, too few to fit a predictor (at least 8)")
        grid = _grid(rows)
        fitted = _FITTERS[kind]
        domain = {k: (float(rows[k].min()), float(rows[k].max())) for k in AXES}
        return cls(
            kind,
            fitted(grid, rows),
            {k: getattr(plant, k) for k in DYNAMICS},
            domain,
            source,
            float(plant.max_height),
        )

    # --- use -------------------------------------------------------------------------------
    def predict(self, amplitude, grain_mass, gravity) -> np.ndarray | float:
        """The predicted optimal height (m), vectorised over broadcastable arrays (a float for
        three scalars); a value outside the domain raises ``ValueError`` naming the parameter
        and the domain."""
        point = (amplitude, grain_mass, gravity)
        if all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in point):  # no array overhead
            for key, v in zip(AXES, point, strict=True):
                self._require_inside(key, v)
            return self._evaluate_one(math.log(amplitude), float(grain_mass), float(gravity))
        a, m, g = np.broadcast_arrays(*(_real_array(k, v) for k, v in zip(AXES, point, strict=True)))
        for key, v in zip(AXES, (a, m, g), strict=True):
            lo, hi = self._bounds(key)
            bad = ~((v >= lo) & (v <= hi))  # NaN is outside too
            if bad.any():
                self._require_inside(key, float(v[bad].flat[0]))
        out = self._evaluate(np.log(a.ravel()), m.ravel(), g.ravel())
        return out.reshape(a.shape)

    def _bounds(self, key: str) -> tuple[float, float]:
        lo, hi = self.domain[key]
        slack = 1e-9 * max(abs(lo), abs(hi), 1.0)  # the map's own values, through a round trip
        return lo - slack, hi + slack

    def _require_inside(self, key: str, value: float, name: str | None = None) -> None:
        lo, hi = self._bounds(key)
        if not lo <= value <= hi:  # NaN is outside too
            low, high = self.domain[key]
            raise ValueError(
                f"{name or key}={float(value)!r}: outside the predictor's domain [{low:g}, {high:g}] ({self.name}); "
                "it does not extrapolate: map the wider domain and train on it"
            )

    def check(self, plant: Plant, amplitude: float, *, key: str = "amplitude", frequency: float | None = None) -> None:
        """``ValueError`` naming the parameter when the predictor does not know this plant,
        this excitation amplitude or this frequency."""
        for name in DYNAMICS:
            mine, theirs = self.plant[name], getattr(plant, name)
            if not math.isclose(mine, theirs, rel_tol=1e-9, abs_tol=0.0):
                raise ValueError(
                    f"plant.{name}={theirs!r}: the predictor ({self.name}) was trained for {name}={mine!r}; "
                    "a plant whose dynamics differ needs its own map and predictor (python -m "
                    "pipelines.studies.train_predictor data/sweeps/<map>)"
                )
        if frequency is not None and not math.isclose(frequency, plant.resonance_hz, rel_tol=RESONANCE_TOLERANCE):
            raise ValueError(
                f"frequency={frequency!r}: the predictor was trained at the closed-damper resonance "
                f"({plant.resonance_hz:.4f} Hz)"
            )
        if not isinstance(amplitude, numbers.Real) or isinstance(amplitude, bool):
            raise ValueError(f"{key}={amplitude!r}: must be a number (m)")
        self._require_inside("amplitude", amplitude, key)
        self._require_inside("grain_mass", plant.grain_mass)
        self._require_inside("gravity", plant.gravity)

    def predict_for(
        self, plant: Plant, amplitude: float, *, key: str = "amplitude", frequency: float | None = None
    ) -> float:
        """The predicted optimal height (m) for ``plant`` at ``amplitude``, checked (``check``);
        a prediction above ``plant.max_height`` raises ``ValueError`` saying so."""
        self.check(plant, amplitude, key=key, frequency=frequency)
        h = float(self.predict(amplitude, plant.grain_mass, plant.gravity))
        if h > plant.max_height:
            raise ValueError(
                f"plant.max_height={plant.max_height!r}: the predicted optimal height {h:.4g} m at {key}="
                f"{amplitude!r} lies above it; raise plant.max_height to at least that"
            )
        return max(h, plant.closed_height)

    def alternatives(
        self, plant: Plant, amplitude: float, spread: float, *, prediction: float | None = None
    ) -> list[float]:
        """Where the predictor is unsure, the heights a search should judge beside its
        prediction (m, ascending): the labels of the map's nodes around (amplitude, the plant's
        mu and g), each carried to ``amplitude`` along h ~ A and brought within [2r,
        max_height], that differ from the prediction and from each other by more than the
        fraction ``spread``. ``prediction``: the height the search starts from (default this
        predictor's, within the same bounds).

        Below A = 0.03 m the optimum jumps between branches from one map node to the next, and
        an interpolation between them lies on neither. Only the grid kinds (``pchip``,
        ``interpolation``) keep their nodes' labels: the others have none to offer (an empty
        list)."""
        if self.kind not in GRID_KINDS:
            return []
        p = self.params
        log_a = math.log(amplitude)
        cells = [
            _cell(nodes, v)
            for nodes, v in zip(
                (p["log_amplitude"], p["grain_mass"], p["gravity"]),
                (log_a, plant.grain_mass, plant.gravity),
                strict=True,
            )
        ]

        def bounded(h: float) -> float:
            return min(max(h, plant.closed_height), plant.max_height)

        if prediction is None:
            prediction = bounded(float(self.predict(amplitude, plant.grain_mass, plant.gravity)))
        carried = sorted(
            math.exp(p["log_height"][i, j, k] + log_a - p["log_amplitude"][i])
            for i in cells[0]
            for j in cells[1]
            for k in cells[2]
        )
        out: list[float] = []
        for h in map(bounded, carried):
            if abs(h / prediction - 1) > spread and (not out or h > out[-1] * (1 + spread)):
                out.append(h)
        return out

    def _evaluate(self, log_a: np.ndarray, mu: np.ndarray, g: np.ndarray) -> np.ndarray:
        p = self.params
        if self.kind in GRID_KINDS:
            nodes = (p["log_amplitude"], p["grain_mass"], p["gravity"])
            along = _pchip if self.kind == "pchip" else _multilinear
            return np.exp(along(p["log_height"], nodes, (log_a, mu, g)))
        if self.kind == "linear_law":
            nodes, at = (p["grain_mass"], p["gravity"]), (mu, g)
            return _multilinear(p["slope"], nodes, at) * np.exp(log_a) + _multilinear(p["offset"], nodes, at)
        return np.exp(_network(p, np.column_stack([log_a, mu, g])))

    def _evaluate_one(self, log_a: float, mu: float, g: float) -> float:
        """``_evaluate`` at one point, in plain Python where numpy's per-call overhead would
        dominate (the same interpolation; ``predict`` of arrays agrees to rounding). ``pchip``
        reads the same 4 x 4 x 4 nodes around the point."""
        p = self._lists
        if self.kind == "pchip":
            nodes = (p["log_amplitude"], p["grain_mass"], p["gravity"])
            return math.exp(_pchip_one(p["log_height"], nodes, (log_a, mu, g)))
        if self.kind == "interpolation":
            nodes = (p["log_amplitude"], p["grain_mass"], p["gravity"])
            return math.exp(_multilinear_one(p["log_height"], nodes, (log_a, mu, g)))
        if self.kind == "linear_law":
            nodes, at = (p["grain_mass"], p["gravity"]), (mu, g)
            return _multilinear_one(p["slope"], nodes, at) * math.exp(log_a) + _multilinear_one(p["offset"], nodes, at)
        return float(self._evaluate(np.array([log_a]), np.array([mu]), np.array([g]))[0])

    @functools.cached_property
    def _lists(self) -> dict[str, list]:
        """The parameters as (nested) Python lists, for ``_evaluate_one``."""
        return {k: np.asarray(v).tolist() for k, v in self.params.items()}

    # --- the file ----------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the predictor to ``path`` (``.npz``): its arrays and a JSON record."""
        path = Path(path)
        meta = {
            "format": FORMAT,
            "kind": self.kind,
            "plant": self.plant,
            "domain": self.domain,
            "source": self.source,
            "max_height": self.max_height,
            "heldout": None if self.heldout is None else self.heldout.figures(),
        }
        arrays = {f"param_{k}": np.asarray(v) for k, v in self.params.items()}
        if self.heldout is not None:
            arrays.update({f"heldout_{c}": self.heldout.frame[c].to_numpy(float) for c in self.heldout.frame})
        if path.exists() and not path.is_file():
            raise ValueError(f"path={str(path)!r}: exists and is not a regular file")
        buffer = io.BytesIO()
        np.savez_compressed(buffer, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
        write_atomically(path, buffer.getvalue())  # a full disk leaves the old file whole
        return path

    @classmethod
    def load(cls, path: str | Path) -> HeightPredictor:
        """Read a predictor that ``save`` wrote, checked whole: its version, kind, domain,
        plant record and every array's shape, and finite values. Anything else raises one
        ``ValueError`` naming the file and what is wrong, so that a loaded predictor can
        always predict."""
        path = Path(path)
        where = f"predictor file {str(path)!r}"
        try:
            with np.load(path, allow_pickle=False) as data:
                if not hasattr(data, "files"):
                    raise ValueError("a single array, not a predictor's .npz")
                meta = json.loads(str(data["meta"]))
                arrays = {k: data[k] for k in data.files if k != "meta"}
        except FileNotFoundError:
            raise ValueError(f"{where}: no such file") from None
        except IsADirectoryError:
            raise ValueError(f"{where}: a folder, not a file") from None
        except Exception as exc:  # noqa: BLE001 (zip, npy and JSON each have their own errors)
            raise ValueError(f"{where}: not a predictor atpid wrote ({type(exc).__name__}: {exc})") from None
        try:
            return cls._from_file(meta, arrays, path.name)
        except (ValueError, TypeError, KeyError) as exc:
            raise ValueError(f"{where}: {exc}") from None

    @classmethod
    def _from_file(cls, meta: object, arrays: dict[str, np.ndarray], name: str) -> HeightPredictor:
        if not isinstance(meta, dict):
            raise ValueError(f"its record is a {type(meta).__name__}, not a mapping")
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, this code reads {FORMAT}")
        missing = [k for k in ("kind", "plant", "domain", "source", "max_height") if k not in meta]
        if missing:
            raise ValueError(f"its record has no {missing[0]!r}")
        kind = meta["kind"]
        if kind not in KINDS:
            raise ValueError(f"kind={kind!r}: must be one of {', '.join(KINDS)}")
        plant = meta["plant"]
        if not isinstance(plant, dict) or any(not _finite_number(plant.get(k)) for k in DYNAMICS):
            bad = next(k for k in DYNAMICS if not isinstance(plant, dict) or not _finite_number(plant.get(k)))
            raise ValueError(f"plant record: {bad} missing or not a finite number")
        domain = meta["domain"]
        if not isinstance(domain, dict):
            raise ValueError("domain: not a mapping of amplitude, grain_mass and gravity")
        for axis in AXES:
            span = domain.get(axis)
            if not (
                isinstance(span, list) and len(span) == 2 and all(map(_finite_number, span)) and span[0] <= span[1]
            ):
                raise ValueError(f"domain.{axis}={span!r}: must be [low, high], finite, low <= high")
        if not (_finite_number(meta["max_height"]) or meta["max_height"] == math.inf):
            raise ValueError(f"max_height={meta['max_height']!r}: must be a number (m)")
        params = {k[len("param_") :]: v for k, v in arrays.items() if k.startswith("param_")}
        _check_params(kind, params)
        held = {k[len("heldout_") :]: v for k, v in arrays.items() if k.startswith("heldout_")}
        return cls(
            kind,
            params,
            {k: float(plant[k]) for k in DYNAMICS},
            {k: (float(domain[k][0]), float(domain[k][1])) for k in AXES},
            str(meta["source"]),
            float(meta["max_height"]),
            HeldOut(pd.DataFrame(held)) if held else None,
            name=name,
        )

    @property
    def recorded(self) -> dict | None:
        """The held-out summary as the file records it."""
        return None if self.heldout is None else self.heldout.figures()


@functools.cache
def shipped_predictor() -> HeightPredictor:
    """The predictor for the paper's plant that ships with atpid (``atpid/learned/predictors/paper.npz``)."""
    predictor = HeightPredictor.load(SHIPPED)
    predictor.name = "the shipped predictor for the paper's plant"
    return predictor


def shipped_digest() -> str:
    """The shipped predictor file's SHA-256 (16 hex digits): a learned start's decisions depend
    on it as on the code (a sweep keys such points on it)."""
    return file_digest(SHIPPED)


def file_digest(path: str | Path) -> str:
    """A predictor file's SHA-256 (16 hex digits), read once per file version."""
    path = Path(path)
    stat = path.stat()
    return _digest(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=64)
def _digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def load_predictor(path: str | Path | None) -> HeightPredictor:
    """The predictor a decision starts from: the file at ``path`` (``pca.predictor``), loaded
    once per file version, or the shipped one where ``path`` is None: the one place the
    default is resolved."""
    if path is None:
        return shipped_predictor()
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"pca.predictor={str(path)!r}: no such file (python -m pipelines.studies.train_predictor makes one)"
        )
    stat = path.stat()
    return _loaded(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=16)
def _loaded(path: str, mtime_ns: int, size: int) -> HeightPredictor:
    predictor = HeightPredictor.load(path)
    predictor.name = f"the predictor in {path}"
    return predictor


def predict_optimal_height(plant: Plant, amplitude: float) -> float:
    """The optimal ceiling height (m) for ``plant`` at base amplitude ``amplitude`` (m), excited
    at its closed-damper resonance, from the shipped predictor: no simulation.

    Raises ``ValueError`` naming the parameter outside the predictor's domain (A 0.0025-0.9 m,
    mu 0.05-0.45, g 0-9.81 m/s^2), for a plant whose dynamics differ from the paper's, or when
    the prediction lies above ``plant.max_height``.

    Parameters
    ----------
    plant : Plant
        The paper's plant (any mu and g within the domain).
    amplitude : float
        Base excitation amplitude A (m).
    """
    if not isinstance(plant, Plant):
        raise TypeError(f"plant={plant!r}: must be an atpid.Plant")
    return shipped_predictor().predict_for(plant, amplitude)


# --- the map as a grid ------------------------------------------------------------------------
@dataclass
class _Grid:
    log_amplitude: np.ndarray
    grain_mass: np.ndarray
    gravity: np.ndarray
    log_height: np.ndarray  # (amplitudes, masses, gravities), gaps filled along the amplitude


def _grid(rows: pd.DataFrame) -> _Grid:
    """The map's rows on its regular (A, mu, g) grid; a failed point's value is filled from
    its neighbours along log A (linearly), so that the interpolation sees a full grid."""
    axes = [np.unique(rows[k].to_numpy(float)) for k in AXES]
    if min(len(a) for a in axes) < 2:
        raise ValueError("table: a design map needs at least two values of each of amplitude, grain_mass, gravity")
    values = np.full(tuple(len(a) for a in axes), np.nan)
    index = [np.searchsorted(a, rows[k].to_numpy(float)) for a, k in zip(axes, AXES, strict=True)]
    values[tuple(index)] = np.log(rows.h_opt.to_numpy(float))
    log_a = np.log(axes[0])
    for j in range(values.shape[1]):
        for k in range(values.shape[2]):
            column = values[:, j, k]
            ok = ~np.isnan(column)
            if not ok.any():
                raise ValueError(f"table: no ok point at grain_mass={axes[1][j]:g}, gravity={axes[2][k]:g}")
            values[~ok, j, k] = np.interp(log_a[~ok], log_a[ok], column[ok])
    return _Grid(log_a, axes[1], axes[2], values)


def _fit_grid(grid: _Grid, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    return {
        "log_amplitude": grid.log_amplitude,
        "grain_mass": grid.grain_mass,
        "gravity": grid.gravity,
        "log_height": grid.log_height,
    }


def _lower(axis, value: float) -> int:
    """The index of the lower node of the grid cell that holds ``value`` on a sorted axis of at
    least two nodes (the first or last cell beyond the axis' ends)."""
    return min(max(bisect.bisect_right(axis, value) - 1, 0), len(axis) - 2)


def _cell(nodes: np.ndarray, value: float) -> tuple[int, ...]:
    """The indices of the nodes that bound ``value`` on one axis (one node on an axis of one)."""
    if len(nodes) == 1:
        return (0,)
    i = _lower(nodes, value)
    return (i, i + 1)


def _multilinear_one(values: list, nodes: tuple[list, ...], at: tuple[float, ...]) -> float:
    """``_multilinear`` at one point, on nested lists: the weighted corners of its grid cell."""
    cell, weights = [], []
    for x, axis in zip(at, nodes, strict=True):
        i = _lower(axis, x)
        cell.append(i)
        weights.append(min(max((x - axis[i]) / (axis[i + 1] - axis[i]), 0.0), 1.0))
    total = 0.0
    for corner in itertools.product((0, 1), repeat=len(cell)):
        w, v = 1.0, values
        for i, c, t in zip(cell, corner, weights, strict=True):
            w *= t if c else 1.0 - t
            v = v[i + c]
        total += w * v
    return total


def _multilinear(values: np.ndarray, nodes: tuple[np.ndarray, ...], at: tuple[np.ndarray, ...]) -> np.ndarray:
    """Linear interpolation on a rectilinear grid: each coordinate becomes a fractional index
    along its axis (``np.interp``), then scipy's ``map_coordinates`` (order 1) interpolates.
    Continuous everywhere, never beyond its neighbours' values (no overshoot where the map's
    optimum jumps); ten times faster per call than ``RegularGridInterpolator``."""
    index = [np.interp(x, axis, np.arange(len(axis))) for x, axis in zip(at, nodes, strict=True)]
    return map_coordinates(values, index, order=1, mode="nearest")


def _pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """PCHIP's derivatives at the nodes ``x`` (points, nodes) of ``y`` (points, ..., nodes):
    at an inner node the weighted harmonic mean of the two chords' slopes, zero where they
    differ in sign or one is flat; at an end the three-point formula, limited to keep the
    chord's sign and three times its slope (Fritsch and Carlson; scipy's PchipInterpolator's
    convention). Two nodes: the chord's slope at both."""
    lead = (slice(None),) + (None,) * (y.ndim - 2)
    h = np.diff(x, axis=-1)[lead]
    m = np.diff(y, axis=-1) / h
    if x.shape[-1] == 2:
        return np.concatenate([m, m], axis=-1)
    d = np.empty_like(y)
    h0, h1, m0, m1 = h[..., :-1], h[..., 1:], m[..., :-1], m[..., 1:]
    w1, w2 = 2 * h1 + h0, h1 + 2 * h0
    same = np.sign(m0) * np.sign(m1) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        d[..., 1:-1] = np.where(same, (w1 + w2) / np.where(same, w1 / m0 + w2 / m1, 1.0), 0.0)
    for end, (ha, hb, ma, mb) in (
        (0, (h[..., 0], h[..., 1], m[..., 0], m[..., 1])),
        (-1, (h[..., -1], h[..., -2], m[..., -1], m[..., -2])),
    ):
        e = ((2 * ha + hb) * ma - ha * mb) / (ha + hb)
        e = np.where(np.sign(e) != np.sign(ma), 0.0, e)
        d[..., end] = np.where((np.sign(ma) != np.sign(mb)) & (np.abs(e) > 3 * np.abs(ma)), 3 * ma, e)
    return d


def _pchip(values: np.ndarray, nodes: tuple[np.ndarray, ...], at: tuple[np.ndarray, ...]) -> np.ndarray:
    """PCHIP on a 3-D rectilinear grid: a monotone cubic along the last axis, then along each
    axis before it (scipy's RegularGridInterpolator(method="pchip"), to rounding). A cubic on
    a cell needs the derivatives at its two nodes, which need one node more on each side: each
    point reads the 4 nodes per axis around its cell (``_pchip_slopes`` on those is exact
    there), so that a call costs the same on any size of map. Beyond the grid, the end node's
    value (no extrapolation)."""
    windows, cells = [], []
    for axis, x in zip(nodes, at, strict=True):
        n = len(axis)
        cell = np.clip(np.searchsorted(axis, x, side="right") - 1, 0, n - 2)
        start = np.clip(cell - 1, 0, max(n - 4, 0))
        windows.append(start[:, None] + np.arange(min(n, 4)))
        cells.append(cell - start)
    a, m, g = windows
    stencil = values[a[:, :, None, None], m[:, None, :, None], g[:, None, None, :]]  # (points, <=4, <=4, <=4)
    for axis, x, window, c in reversed(list(zip(nodes, at, windows, cells, strict=True))):  # the last axis first
        xw = axis[window]
        d = _pchip_slopes(xw, stencil)
        lead = (slice(None),) + (None,) * (stencil.ndim - 2)
        row = np.arange(len(c))
        x0, x1 = xw[row, c], xw[row, c + 1]
        s = (np.clip(x, axis[0], axis[-1]) - x0) / (x1 - x0)
        index = c.reshape(-1, *(1,) * (stencil.ndim - 1))

        def node(array, k, index=index):
            return np.take_along_axis(array, index + k, axis=-1)[..., 0]

        stencil = _hermite(node(stencil, 0), node(d, 0), node(stencil, 1), node(d, 1), (x1 - x0)[lead], s[lead])
    return stencil


def _pchip_one(values: list, nodes: tuple[list, ...], at: tuple[float, ...]) -> float:
    """``_pchip`` at one point, on nested lists: the same stencil and order, in plain Python."""
    spans = []
    for axis, x in zip(nodes, at, strict=True):
        cell = _lower(axis, x)
        start = min(max(cell - 1, 0), max(len(axis) - 4, 0))
        spans.append((start, axis[start : start + 4], cell - start, min(max(x, axis[0]), axis[-1])))
    (a0, xa, ca, a), (m0, xm, cm, m), (g0, xg, cg, g) = spans
    plane = [
        [_pchip_cell(xg, values[i][j][g0 : g0 + len(xg)], cg, g) for j in range(m0, m0 + len(xm))]
        for i in range(a0, a0 + len(xa))
    ]
    return _pchip_cell(xa, [_pchip_cell(xm, row, cm, m) for row in plane], ca, a)


def _pchip_cell(x: list, y: list, c: int, at: float) -> float:
    """The monotone cubic through the window (x, y) of 2 to 4 nodes, at ``at`` in its cell c."""
    h = x[c + 1] - x[c]
    return _hermite(y[c], _pchip_node(x, y, c), y[c + 1], _pchip_node(x, y, c + 1), h, (at - x[c]) / h)


def _pchip_node(x: list, y: list, k: int) -> float:
    """``_pchip_slopes`` at node k of the window (x, y) alone."""
    n = len(x)
    if n == 2:
        return (y[1] - y[0]) / (x[1] - x[0])
    if 0 < k < n - 1:
        h0, h1 = x[k] - x[k - 1], x[k + 1] - x[k]
        m0, m1 = (y[k] - y[k - 1]) / h0, (y[k + 1] - y[k]) / h1
        if _sign(m0) * _sign(m1) <= 0:
            return 0.0
        w1, w2 = 2 * h1 + h0, h1 + 2 * h0
        return (w1 + w2) / (w1 / m0 + w2 / m1)
    j = 1 if k == 0 else -1  # toward the inside
    ha, hb = abs(x[k + j] - x[k]), abs(x[k + 2 * j] - x[k + j])
    ma, mb = (y[k + j] - y[k]) / (x[k + j] - x[k]), (y[k + 2 * j] - y[k + j]) / (x[k + 2 * j] - x[k + j])
    e = ((2 * ha + hb) * ma - ha * mb) / (ha + hb)
    if _sign(e) != _sign(ma):
        return 0.0
    if _sign(ma) != _sign(mb) and abs(e) > 3 * abs(ma):
        return 3 * ma
    return e


def _sign(v: float) -> int:
    return (v > 0) - (v < 0)


def _hermite(y0, d0, y1, d1, hs, s):
    """The cubic Hermite interpolant of values y and slopes d at fraction s of a cell of width hs."""
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * hs * d0 + (3 * s2 - 2 * s3) * y1 + (s3 - s2) * hs * d1


def _fit_linear_law(grid: _Grid, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """h = a A + b at each (mu, g) node, by least squares in relative terms."""
    amplitude = np.exp(grid.log_amplitude)
    heights = np.exp(grid.log_height)
    shape = heights.shape[1:]
    slope, offset = np.empty(shape), np.empty(shape)
    for j in range(shape[0]):
        for k in range(shape[1]):
            h = heights[:, j, k]
            design = np.column_stack([amplitude / h, 1 / h])  # (a A + b) / h = 1
            (slope[j, k], offset[j, k]), *_ = np.linalg.lstsq(design, np.ones_like(h), rcond=None)
    return {"grain_mass": grid.grain_mass, "gravity": grid.gravity, "slope": slope, "offset": offset}


HIDDEN = 24  # units of each of the network's two hidden layers
SEED = 20261216


def _fit_network(grid: _Grid, rows: pd.DataFrame) -> dict[str, np.ndarray]:
    """A 3 -> 24 -> 24 -> 1 tanh network on the standardised (log A, mu, g) -> log h of every
    ok row, mean squared error, L-BFGS from a fixed seed (deterministic)."""
    x = np.column_stack([np.log(rows.amplitude.to_numpy(float)), rows.grain_mass, rows.gravity]).astype(float)
    y = np.log(rows.h_opt.to_numpy(float))
    x_mean, x_std = x.mean(axis=0), x.std(axis=0)
    y_mean, y_std = y.mean(), y.std()
    xs, ys = (x - x_mean) / x_std, (y - y_mean) / y_std
    shapes = [(3, HIDDEN), (HIDDEN,), (HIDDEN, HIDDEN), (HIDDEN,), (HIDDEN, 1), (1,)]
    rng = np.random.default_rng(SEED)
    theta0 = np.concatenate(
        [rng.normal(0, 1 / math.sqrt(s[0]), s).ravel() if len(s) == 2 else np.zeros(s) for s in shapes]
    )

    def unpack(theta):
        out, i = [], 0
        for s in shapes:
            n = int(np.prod(s))
            out.append(theta[i : i + n].reshape(s))
            i += n
        return out

    def loss(theta):
        w1, b1, w2, b2, w3, b3 = unpack(theta)
        a1 = np.tanh(xs @ w1 + b1)
        a2 = np.tanh(a1 @ w2 + b2)
        r = (a2 @ w3 + b3)[:, 0] - ys
        n = len(ys)
        g_out = (2 / n) * r[:, None]
        g_w3, g_b3 = a2.T @ g_out, g_out.sum(axis=0)
        g_a2 = g_out @ w3.T * (1 - a2**2)
        g_w2, g_b2 = a1.T @ g_a2, g_a2.sum(axis=0)
        g_a1 = g_a2 @ w2.T * (1 - a1**2)
        g_w1, g_b1 = xs.T @ g_a1, g_a1.sum(axis=0)
        grad = np.concatenate([g.ravel() for g in (g_w1, g_b1, g_w2, g_b2, g_w3, g_b3)])
        return float(np.mean(r**2)), grad

    theta = minimize(loss, theta0, jac=True, method="L-BFGS-B", options={"maxiter": 4000, "gtol": 1e-10}).x
    w1, b1, w2, b2, w3, b3 = unpack(theta)
    return dict(w1=w1, b1=b1, w2=w2, b2=b2, w3=w3, b3=b3, x_mean=x_mean, x_std=x_std, y=np.array([y_mean, y_std]))


# each kind's fitter, and so the kinds: both grid kinds keep the map's nodes and their labels
_FITTERS = {"pchip": _fit_grid, "interpolation": _fit_grid, "linear_law": _fit_linear_law, "network": _fit_network}
KINDS = tuple(_FITTERS)


def _network(p: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    xs = (x - p["x_mean"]) / p["x_std"]
    a = np.tanh(np.tanh(xs @ p["w1"] + p["b1"]) @ p["w2"] + p["b2"])
    return (a @ p["w3"] + p["b3"])[:, 0] * p["y"][1] + p["y"][0]
