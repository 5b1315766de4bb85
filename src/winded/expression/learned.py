"""The learned engine, as in the paper (3.3.2): one RBF-kernel SVR per component on
(mechanical work, mechanical power, NHR, EPOC), targets normalized by each participant's
expressiveness, C and gamma picked by grid search with cross-validation grouped by
participant.  The shipped default engine is the rules engine; this one is for studios that
record their own capture sessions (docs/capture_sessions.md).

Training uses scikit-learn (`SVR`, `GridSearchCV`, `GroupKFold`).  The trained model is saved
as JSON -- support vectors, dual coefficients, intercepts, gammas, the feature scaling, the
versions that wrote it and the training report -- never a pickle, and is evaluated here with
winded's own vectorized numpy code (`rbf_decision`), so using a model needs neither
scikit-learn nor a matching version of it.  tests/test_face_model.py checks the evaluation
against scikit-learn's `predict` to 1e-9.

Feature scaling: features are standardized (mean 0, SD 1) before the SVR, so the useful
gammas are near 1/n_features, not the paper's 1e-5..1e-2 (their features were in raw units);
the default grid therefore spans both (C 1e-1..1e5, gamma 1e-5..1e1).  libsvm needs many
iterations at large C (measured: 25 s for one fit at C = 1e4 on 1,200 rows, 0.8 s at C = 100),
so each fit is capped at `max_iter` iterations; capped fits are counted in the report.
"""
from __future__ import annotations

import json
import math
import warnings
import platform
from dataclasses import dataclass, field

import numpy as np

from winded.errors import InputError, ParameterError
from winded.textfile import json_numbers

FEATURES = ("work_j", "power_w", "nhr", "epoc_ml_kg")
COMPONENTS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")
COMPONENT_SCALE = (1.0, 1.0, 1.0, 2.0)  # full scale of each normalized target (brows is -1..1)
FORMAT = "winded-face-model"
FORMAT_VERSION = 1
# largest magnitude a face model's numbers may have: features are standardized (|x| of a few
# units) and dual coefficients are bounded by C, whose grid stops at 1e6 (the paper's) or 1e5
# (fit_face's); 1e9 leaves room and keeps the kernel sums far from overflow
MAX_ABS = 1e9

DEFAULT_C_GRID = tuple(10.0 ** k for k in range(-1, 6))       # 1e-1 .. 1e5 (paper: 1e3 .. 1e6)
DEFAULT_GAMMA_GRID = tuple(10.0 ** k for k in range(-5, 2))   # 1e-5 .. 1e1 (paper: 1e-5 .. 1e-2)


def rbf_decision(X, support_vectors, dual_coef, intercept: float, gamma: float, *, chunk_bytes: int = 16 << 20):
    """SVR decision function  f(x) = sum_i a_i exp(-gamma |x - s_i|^2) + b.

    X : (N, D) scaled features; support_vectors : (S, D); dual_coef : (S,).  Returns (N,).
    Vectorized over blocks of frames; squared distances from differences (not the
    |x|^2 + |s|^2 - 2 x.s expansion) to avoid cancellation.
    """
    X = np.asarray(X, dtype=float)
    sv = np.asarray(support_vectors, dtype=float)
    a = np.asarray(dual_coef, dtype=float)
    N, D = X.shape
    out = np.empty(N)
    if sv.shape[0] == 0:
        out[:] = intercept
        return out
    step = max(1, int(chunk_bytes // (8 * sv.shape[0] * max(D, 1))))
    for i in range(0, N, step):  # blocks of thousands of frames
        diff = X[i:i + step, None, :] - sv[None, :, :]
        d2 = np.einsum("nsd,nsd->ns", diff, diff)
        out[i:i + step] = np.exp(-gamma * d2) @ a + intercept
    return out


@dataclass(frozen=True)
class ComponentSVR:
    """One component's trained SVR (in the scaled feature space)."""

    support_vectors: np.ndarray   # (S, 4)
    dual_coef: np.ndarray         # (S,)
    intercept: float
    gamma: float
    C: float
    epsilon: float

    def decision(self, Xs):
        return rbf_decision(Xs, self.support_vectors, self.dual_coef, self.intercept, self.gamma)


@dataclass(frozen=True)
class FaceModel:
    """Four SVRs and the feature scaling.  `predict(features (F, 4)) -> (F, 4)` normalized
    components (multiply by the character's expressiveness to get weights)."""

    feature_mean: np.ndarray
    feature_scale: np.ndarray
    components: dict
    report: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    source: str = "<memory>"

    def scale(self, X):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != len(FEATURES):
            raise ParameterError(f"face-model features must have shape (F, {len(FEATURES)}) ({', '.join(FEATURES)}), got {X.shape}")
        return (X - self.feature_mean) / self.feature_scale

    def predict(self, X) -> np.ndarray:
        Xs = self.scale(X)
        return np.stack([self.components[c].decision(Xs) for c in COMPONENTS], axis=1)

    # -- JSON
    def to_dict(self) -> dict:
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "features": list(FEATURES), "components": list(COMPONENTS),
            "feature_scaling": {"mean": self.feature_mean.tolist(), "scale": self.feature_scale.tolist()},
            "models": {c: {"kernel": "rbf", "gamma": m.gamma, "C": m.C, "epsilon": m.epsilon,
                           "intercept": m.intercept, "support_vectors": m.support_vectors.tolist(),
                           "dual_coef": m.dual_coef.tolist()} for c, m in self.components.items()},
            "versions": self.versions, "report": self.report,
        }

    def save(self, path) -> None:
        from winded.export.atomic import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def from_dict(cls, d, *, source: str = "face model") -> "FaceModel":
        def bad(msg):
            return InputError(f"{source}: {msg}")

        if not isinstance(d, dict):
            raise bad("expected a JSON object (a winded face model)")
        if d.get("format") != FORMAT:
            raise bad(f"not a winded face model (format {d.get('format')!r}, expected {FORMAT!r})")
        if d.get("format_version") != FORMAT_VERSION:
            raise bad(f"face-model format version {d.get('format_version')!r} is not supported; expected {FORMAT_VERSION}")
        if d.get("features") != list(FEATURES):
            raise bad(f"features {d.get('features')!r} do not match this winded; expected {list(FEATURES)}")
        if d.get("components") != list(COMPONENTS):
            raise bad(f"components {d.get('components')!r} do not match; expected {list(COMPONENTS)}")
        fs = d.get("feature_scaling")
        if not (isinstance(fs, dict) and "mean" in fs and "scale" in fs):
            raise bad("feature_scaling must hold 'mean' and 'scale' lists of numbers")
        mean = json_numbers(fs["mean"], f"{source}: feature_scaling.mean", max_abs=MAX_ABS)
        scale = json_numbers(fs["scale"], f"{source}: feature_scaling.scale", max_abs=MAX_ABS)
        if mean.shape != (4,) or scale.shape != (4,) or not np.all(scale > 0):
            raise bad("feature_scaling.mean and .scale must be 4 finite numbers each, scale > 0")
        models = d.get("models")
        if not isinstance(models, dict) or sorted(models) != sorted(COMPONENTS):
            raise bad(f"models must have one entry per component ({', '.join(COMPONENTS)})")
        comps = {}
        for c in COMPONENTS:
            m = models[c]
            where = f"models.{c}"
            if not isinstance(m, dict) or m.get("kernel") != "rbf":
                raise bad(f"{where}: expected an object with kernel 'rbf'")
            missing = [k for k in ("support_vectors", "dual_coef", "gamma", "C", "epsilon", "intercept") if k not in m]
            if missing:
                raise bad(f"{where}: missing field(s) {', '.join(missing)}")
            sv = json_numbers(m["support_vectors"], f"{source}: {where}.support_vectors", max_abs=MAX_ABS)
            a = json_numbers(m["dual_coef"], f"{source}: {where}.dual_coef", max_abs=MAX_ABS)
            scalars = []
            for k in ("gamma", "C", "epsilon", "intercept"):
                if isinstance(m[k], list):
                    raise bad(f"{where}.{k} must be a number, got a list")
                scalars.append(float(json_numbers(m[k], f"{source}: {where}.{k}", max_abs=MAX_ABS)))
            gamma, C, eps, b = scalars
            # no support vectors ([]) is a constant model: a target flat within epsilon (a short
            # clip that never opens the mouth) is fitted that way, and saved as []
            if sv.size and (sv.ndim != 2 or sv.shape[1] != 4):
                raise bad(f"{where}.support_vectors must be a list of 4-number rows, got shape {sv.shape}")
            sv = sv.reshape(-1, 4)
            if a.shape != (sv.shape[0],):
                raise bad(f"{where}: {a.size} dual coefficients for {sv.shape[0]} support vectors; expected one each")
            if not (gamma > 0 and math.isfinite(gamma)) or not all(math.isfinite(v) for v in (C, eps, b)):
                raise bad(f"{where}: gamma must be > 0 and C, epsilon, intercept finite")
            if not (np.all(np.isfinite(sv)) and np.all(np.isfinite(a))):
                raise bad(f"{where}: support vectors and coefficients must be finite")
            comps[c] = ComponentSVR(sv, a, b, gamma, C, eps)
        return cls(mean, scale, comps, report=d.get("report", {}), versions=d.get("versions", {}), source=source)


def load_face_model(path) -> FaceModel:
    """Read a face-model JSON file; malformed or mismatched files raise InputError naming it."""
    from winded.textfile import read_json_file

    d = read_json_file(path, what="face model (a winded face-model JSON file)")
    return FaceModel.from_dict(d, source=str(path))


@dataclass(frozen=True)
class FaceDataset:
    """Training rows: X (N, 4) features in FEATURES order, Y (N, 4) normalized components,
    groups (N,) participant ids (for grouped cross-validation), sessions (N,) session names."""

    X: np.ndarray
    Y: np.ndarray
    groups: np.ndarray
    sessions: np.ndarray
    info: dict = field(default_factory=dict)


def _versions() -> dict:
    import sklearn

    try:
        from importlib.metadata import version

        winded_v = version("winded")
    except Exception:  # not installed as a distribution
        winded_v = "unknown"
    return {"winded": winded_v, "scikit_learn": sklearn.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def fit_face(data, *, C_grid=DEFAULT_C_GRID, gamma_grid=DEFAULT_GAMMA_GRID, epsilon: float = 0.02,
             n_splits: int = 5, max_samples: int | None = 3000, max_iter: int = 200_000, seed: int = 0,
             progress=None) -> FaceModel:
    """Train the four SVRs.

    data : FaceDataset (from capture-session folders: `winded.capture.build_dataset`, which sits
           above the pipeline and so outside the expression stage)
    C_grid, gamma_grid : values searched (GridSearchCV, scoring RMSE)
    epsilon : SVR epsilon-tube half width, in normalized weight (0.02 = 2 % of full scale)
    n_splits : GroupKFold folds (at most the number of participants; >= 2 participants needed)
    max_samples : rows kept for training (random, seeded); SVR training grows ~N^2
    max_iter : libsvm iteration cap per fit (-1 = none)
    progress : callable(stage: str, fraction: float) or None
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.model_selection import GridSearchCV, GroupKFold, cross_val_predict
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVR

    if not isinstance(data, FaceDataset):
        raise ParameterError(f"fit_face takes a FaceDataset, got {type(data).__name__}; "
                             "build one from capture-session folders with winded.capture.build_dataset")
    C_grid = [float(c) for c in C_grid]
    gamma_grid = [float(g) for g in gamma_grid]
    if not C_grid or not gamma_grid or min(C_grid) <= 0 or min(gamma_grid) <= 0:
        raise ParameterError("C and gamma grids must be non-empty lists of positive numbers")
    if not 0 <= epsilon < 1:
        raise ParameterError(f"epsilon must be in [0, 1), got {epsilon!r}")
    X, Y, groups = np.asarray(data.X, float), np.asarray(data.Y, float), np.asarray(data.groups)
    if X.ndim != 2 or X.shape[1] != 4 or Y.shape != (X.shape[0], 4) or groups.shape != (X.shape[0],):
        raise ParameterError(f"dataset shapes must be X (N, 4), Y (N, 4), groups (N,); got {X.shape}, {Y.shape}, {groups.shape}")
    ok = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(Y), axis=1)
    X, Y, groups = X[ok], Y[ok], groups[ok]
    n_groups = len(np.unique(groups))
    if n_groups < 2:
        raise ParameterError(f"training needs at least 2 participants for held-out evaluation, got {n_groups}")
    if max_samples is not None and len(X) > max_samples:
        keep = np.sort(np.random.default_rng(seed).choice(len(X), size=int(max_samples), replace=False))
        X, Y, groups = X[keep], Y[keep], groups[keep]
    cv = GroupKFold(n_splits=min(int(n_splits), n_groups))
    report = {"n_samples": int(len(X)), "n_participants": int(n_groups),
              "participants": sorted(str(g) for g in np.unique(groups)), "cv_folds": cv.n_splits,
              "grid": {"C": C_grid, "gamma": gamma_grid}, "epsilon": epsilon, "components": {}}
    comps = {}
    scaler = StandardScaler().fit(X)
    capped = []
    for k, name in enumerate(COMPONENTS):
        if progress:
            progress(f"fitting {name}", k / len(COMPONENTS))
        pipe = Pipeline([("scale", StandardScaler()), ("svr", SVR(kernel="rbf", epsilon=epsilon, max_iter=max_iter))])
        search = GridSearchCV(pipe, {"svr__C": C_grid, "svr__gamma": gamma_grid}, cv=cv,
                              scoring="neg_root_mean_squared_error", n_jobs=1, refit=True)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            search.fit(X, Y[:, k], groups=groups)
        best = search.best_estimator_
        # held-out predictions: each participant predicted by a model trained without them
        held = cross_val_predict(Pipeline([("scale", StandardScaler()),
                                           ("svr", SVR(kernel="rbf", epsilon=epsilon, max_iter=max_iter, **{
                                               "C": search.best_params_["svr__C"],
                                               "gamma": search.best_params_["svr__gamma"]}))]),
                                 X, Y[:, k], groups=groups, cv=cv)
        capped.append(sum(issubclass(w.category, ConvergenceWarning) for w in caught))
        err = held - Y[:, k]
        rmse = float(np.sqrt(np.mean(err ** 2)))
        sd_t, sd_p = float(np.std(Y[:, k])), float(np.std(held))
        r = float(np.corrcoef(held, Y[:, k])[0, 1]) if sd_t > 0 and sd_p > 0 else 0.0
        svr = best.named_steps["svr"]
        comps[name] = ComponentSVR(np.asarray(svr.support_vectors_, float).copy(),
                                   np.asarray(svr.dual_coef_, float).ravel().copy(),
                                   float(np.ravel(svr.intercept_)[0]), float(search.best_params_["svr__gamma"]),
                                   float(search.best_params_["svr__C"]), float(epsilon))
        report["components"][name] = {
            "C": comps[name].C, "gamma": comps[name].gamma, "n_support": int(len(comps[name].dual_coef)),
            "heldout_rmse_pct": 100.0 * rmse / COMPONENT_SCALE[k], "heldout_r": r,
            "cv_rmse_pct": -100.0 * float(search.best_score_) / COMPONENT_SCALE[k],
            "fits_capped_at_max_iter": capped[-1],
        }
    if progress:
        progress("fitting", 1.0)
    report["sessions"] = sorted({str(s) for s in np.asarray(data.sessions)})
    report.update({k: v for k, v in data.info.items() if k not in report})
    return FaceModel(np.asarray(scaler.mean_, float), np.asarray(scaler.scale_, float), comps,
                     report=report, versions=_versions())
