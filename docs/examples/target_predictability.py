"""How well the scene parameters a policy observes determine a test scene's target drape.

Fits a polynomial ridge regression from the 500 training scenes' parameters to their target
drapes (256 particles × xyz) and scores its prediction on the 100 test scenes with the env's own
drape score, exp(-D / drape_scale), D the mean particle distance. Two feature sets: what
the variation env observes by default (sphere centre x, y and radius) and that plus
``observe_material=True``'s ten values (mass, stiffness and damping scales, frictions, pin
height). Ridge strength per row is picked by 5-fold cross-validation on the training scenes
only. A smooth map of the parameters is not a bound on what a policy can do (it also sees the
cloth), but a large gap between the two rows says the target depends on what it does not see.

    python docs/examples/target_predictability.py
"""
import warnings

import gymnasium as gym
import numpy as np

import cloth_env  # noqa: F401
from _ridge import fit, poly  # docs/examples/_ridge.py

FAST = {"substep_bound": "spectral", "substep_safety": 0.9, "dtype": "float32"}
ALPHAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)


def split(split_name, kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("ClothDrag-v1", variations=split_name, **kw).unwrapped
    return env.variations, env.cfg.drape_scale


def features(v, material):
    cols = [v.sphere_center[:, :2], v.sphere_radius[:, None]]
    if material:
        cols.append(v.material(np.arange(len(v))))
    return np.hstack(cols)


def mean_distance(pred, target):
    return np.linalg.norm(pred.reshape(target.shape) - target, axis=-1).mean(axis=-1)


def cv_alpha(a, y, target, folds=5):
    fold = np.arange(len(a)) % folds
    errs = [np.mean([mean_distance(a[fold == f] @ fit(a[fold != f], y[fold != f], al), target[fold == f]).mean()
                     for f in range(folds)]) for al in ALPHAS]
    return ALPHAS[int(np.argmin(errs))]


print("| physics | observed parameters | degree | features | ridge α (CV) | test D mean / median (mm) | test drape score, mean |")
print("|---|---|---|---|---|---|---|")
for name, kw in (("defaults", {}), ("fast setting", FAST)):
    tr, scale = split("train", kw)
    te, _ = split("test", kw)
    y = tr.target.reshape(len(tr), -1)
    d0 = mean_distance(np.broadcast_to(tr.target.mean(axis=0), te.target.shape), te.target)
    print(f"| {name} | none (the mean training target) | 0 | 1 | — | {1e3 * d0.mean():.1f} / {1e3 * np.median(d0):.1f} "
          f"| {np.exp(-d0 / scale).mean():.3f} |")
    for material, degrees in ((False, (1, 2, 3)), (True, (1, 2))):
        xt, xe = features(tr, material), features(te, material)
        mu, sd = xt.mean(axis=0), xt.std(axis=0) + 1e-12
        for deg in degrees:
            at, ae = poly((xt - mu) / sd, deg), poly((xe - mu) / sd, deg)
            alpha = cv_alpha(at, y, tr.target)
            d = mean_distance(ae @ fit(at, y, alpha), te.target)
            label = "sphere + material" if material else "sphere (x, y, radius)"
            print(f"| {name} | {label} | {deg} | {at.shape[1]} | {alpha:g} | {1e3 * d.mean():.1f} / "
                  f"{1e3 * np.median(d):.1f} | {np.exp(-d / scale).mean():.3f} |")
print()
print("Fitted on the 500 training scenes' target drapes, scored on the 100 test scenes. D: mean particle "
      "distance between the predicted and the scene's target drape.")
