"""Can the end offset of ``end_offset_oracle.py`` be predicted from what a policy observes?

Plays every scene 27 times from the same seeded start with ``residual_after_plan=True`` and a
constant action (3 × 3 × 3 grid of offsets from the plan's last waypoint, ±d per axis), on the
500 training scenes and the 100 test scenes, with the same seeds as ``agents.evaluate``
(episode i: variation i, seed 1000 + i). Then, per offset, a ridge regression from the scene
parameters the variation env can observe (sphere centre x, y, radius and the ten material values,
standardised, polynomial degree 1 or 2) predicts the drape score (a torn episode counts 0); the
predicted offset of a scene is the one with the highest predicted score, and the plan's own
(offset 0) unless that beats it by ``--margin``. Ridge strength by 5-fold cross-validation on
the training scenes only. Reported: the score actually reached at the predicted offset,
cross-validated on the training scenes, and on the test scenes at the training setting and at
the defaults (the fit always on the training scenes at the training setting). A fixed offset
per scene read off a regression is not a PPO policy; it says whether the gain the oracle found
is in reach of a map of the observed scene.

    python docs/examples/end_offset_learnable.py --offset 0.015 0.03 --save runs/end_offset_grid.npz
    python docs/examples/end_offset_learnable.py --load runs/end_offset_grid.npz
"""
import argparse
import itertools
import warnings

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

import cloth_env  # noqa: F401
from _ridge import fit, poly  # docs/examples/_ridge.py

FAST = dict(substep_bound="spectral", substep_safety=0.9, dtype="float32")
BASE = dict(obs_frame="sphere", action_base="scripted", residual_after_plan=True)
SCALE = 0.05  # residual_scale (m)
ALPHAS = (1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
SETS = {"train": ("train", FAST), "test": ("test", FAST), "test, defaults": ("test", {})}


def grid(d):
    return np.array(list(itertools.product((-d, 0.0, d), repeat=3)))


def play(split, kw, offsets):
    """Final drape score and torn flag, (scenes, offsets) each."""
    n = len(offsets)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make_vec("ClothDrag-v1", n, vectorization_mode="vector_entry_point",
                           variations=split, **BASE, **kw)
        scenes = len(gym.make("ClothDrag-v1", variations=split, **kw).unwrapped.variations)
    score, torn = np.zeros((scenes, n)), np.zeros((scenes, n), bool)
    for i in tqdm(range(scenes), unit="scene", desc=f"{split} {kw or 'defaults'}, d = {offsets.max():g} m"):
        env.reset(seed=[1000 + i] * n, options={"variation": i})
        for _ in range(150):
            *_, info = env.step(offsets / SCALE)
        score[i], torn[i] = info["drape_score"], np.asarray(info["torn_total"]) > 0
    env.close()
    return score, torn


def features(split, kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = gym.make("ClothDrag-v1", variations=split, **kw).unwrapped.variations
    return np.hstack([v.sphere_center[:, :2], v.sphere_radius[:, None], v.material(np.arange(len(v)))])


def pick(pred, centre, margin):
    j = pred.argmax(axis=1)
    keep = pred[np.arange(len(pred)), j] < pred[:, centre] + margin
    j[keep] = centre
    return j


def reached(score, torn, j):
    rows = np.arange(len(j))
    return score[rows, j], torn[rows, j]


p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
p.add_argument("--offset", type=float, nargs="+", default=[0.015, 0.03], help="d (m), at most the residual scale")
p.add_argument("--margin", type=float, nargs="+", default=[0.0, 0.02], help="predicted gain needed to leave the plan")
p.add_argument("--save", help="write the played grids to this .npz")
p.add_argument("--load", help="read the grids from a --save file instead of playing them")
p.add_argument("--write-teacher", nargs=4, metavar=("FILE", "D", "DEGREE", "MARGIN"),
               help="write the action on every training scene (agents.bc_init --teacher) of one row of the table "
                    "(DEGREE 1 or 2), or of the oracle (DEGREE oracle: best untorn offset, if it beats the plan by MARGIN)")
args = p.parse_args()
if args.load is None and any(not 0 < d <= SCALE for d in args.offset):
    p.error(f"every --offset must be in (0, {SCALE}] m")
if any(m < 0 for m in args.margin):
    p.error("every --margin must be >= 0")

if args.load:
    z = np.load(args.load)
    ds = [float(d) for d in z["offsets"]]
    data = {(d, s): (z[f"score_{d}_{s}"], z[f"torn_{d}_{s}"]) for d in ds for s in SETS}
else:
    ds = args.offset
    data = {(d, s): play(split, kw, grid(d)) for d in ds for s, (split, kw) in SETS.items()}
    if args.save:
        np.savez(args.save, offsets=np.array(ds), **{f"score_{d}_{s}": v[0] for (d, s), v in data.items()},
                 **{f"torn_{d}_{s}": v[1] for (d, s), v in data.items()})

x = {s: features(split, kw) for s, (split, kw) in SETS.items()}
mu, sd = x["train"].mean(axis=0), x["train"].std(axis=0) + 1e-12
x = {s: (v - mu) / sd for s, v in x.items()}
n_train = len(x["train"])
fold = np.arange(n_train) % 5

print("Fixed end offset per scene: the plan, the oracle (best of 27 in hindsight) and a ridge map of the "
      "observed scene parameters\n")
print("| d (m) | scenes | plan: mean (under 0.5, tears) | oracle: mean (under 0.5, tears) | degree | margin "
      "| ridge α (CV) | predicted offset: mean (under 0.5, tears) | scenes moved off the plan |")
print("|---|---|---|---|---|---|---|---|---|")
maps = {}
for d in ds:
    centre = int(np.flatnonzero((grid(d) == 0).all(1))[0])
    score_tr, torn_tr = data[(d, "train")]
    y = np.where(torn_tr, 0.0, score_tr)
    for deg in (1, 2):
        a = {s: poly(v, deg) for s, v in x.items()}
        for margin in args.margin:
            # cross-validated choice on the training scenes: alpha, then the out-of-fold offsets
            cv = {}
            for al in ALPHAS:
                j = np.empty(n_train, int)
                for f in range(5):
                    w = fit(a["train"][fold != f], y[fold != f], al)
                    j[fold == f] = pick(a["train"][fold == f] @ w, centre, margin)
                cv[al] = (reached(score_tr, torn_tr, j)[0].mean(), j)
            alpha = max(ALPHAS, key=lambda al: cv[al][0])
            w = fit(a["train"], y, alpha)
            maps[(d, deg, margin)] = grid(d)[pick(a["train"] @ w, centre, margin)] / SCALE
            for s in SETS:
                score, torn = data[(d, s)]
                j = cv[alpha][1] if s == "train" else pick(a[s] @ w, centre, margin)
                r, t = reached(score, torn, j)
                best = score.argmax(axis=1)
                o, ot = reached(score, torn, best)
                pl, pt = score[:, centre], torn[:, centre]
                label = "train (5-fold CV)" if s == "train" else s
                print(f"| {d} | {label} | {pl.mean():.3f} ({(pl < 0.5).sum()}, {pt.sum()}) | {o.mean():.3f} "
                      f"({(o < 0.5).sum()}, {ot.sum()}) | {deg} | {margin} | {alpha:g} | **{r.mean():.3f}** "
                      f"({(r < 0.5).sum()}, {t.sum()}) | {(j != centre).sum()} |")
print()
print("Scenes: the 500 training scenes and 100 test scenes at the training setting (spectral bound, safety 0.9, "
      "float32) and the 100 test scenes at the defaults. Mean final drape score, with the number of scenes "
      "under 0.5 and of torn episodes in brackets. The ridge map is fitted on the training scenes at the "
      "training setting only.")

if args.write_teacher:
    # DEGREE "oracle": the best untorn offset of each training scene in hindsight, if it beats the plan by MARGIN
    path, d, deg, margin = args.write_teacher
    d, margin = float(d), float(margin)
    if deg == "oracle":
        if d not in ds:
            p.error(f"--write-teacher: d={d} was not played")
        score, torn = data[(d, "train")]
        centre = int(np.flatnonzero((grid(d) == 0).all(1))[0])
        j = pick(np.where(torn, -np.inf, score), centre, margin)
        action = grid(d)[j] / SCALE
    elif (d, int(deg), margin) in maps:
        action = maps[(d, int(deg), margin)]
    else:
        p.error(f"--write-teacher: no row with d={d}, degree={deg}, margin={margin} in the table above")
    np.savez(path, action=action, offset_m=action * SCALE)
    print(f"\nteacher ({len(action)} training scenes, {int((action != 0).any(1).sum())} off the plan) → {path}")
