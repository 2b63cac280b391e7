"""Train Stable-Baselines3 PPO on a registered env id (default: ``common.TRAIN_ENV_ID``) or a named recipe.

Hyperparameters come from ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo format, keyed by env id;
``--conf`` another file); ``--recipe NAME`` trains a named entry of ``agents/hyperparams/ppo*.yml``,
which also holds its env id, env kwargs, evaluation envs and flag defaults. Command-line flags
override both. This script parses the command line; ``agents/experiment.py`` runs the experiment.
Each run directory holds::

    model.zip  vecnormalize.pkl  best_model.zip  evaluations.npz  checkpoints/  tb/  monitor/
    args.json (command line, resolved settings, versions)  config.yml (the zoo entry used)
    train_stats.json (wall time, env-steps/s)

Examples::

    python -m agents.train_ppo                      # the default env id, its ppo.yml entry: 1 M steps
    python -m agents.train_ppo --env ClothDrag-v0 --total-timesteps 200000 --run-name quickstart
    python -m agents.train_ppo --env-kwargs rows=6 cols=6 --total-timesteps 2000 --n-envs 2
    python -m agents.train_ppo --resume runs/quickstart --total-timesteps 400000
    # a reported recipe by name: env kwargs, evaluation envs, budget and hyperparameters from its entry
    python -m agents.train_ppo --recipe ClothDrag-v1-residual-deadzone --seed 0 --run-name resdz_s0
    # pixels: depth images, CnnPolicy, 2 stacked frames (agents/hyperparams/ppo_pixels.yml, docs/training.md)
    python -m agents.train_ppo --recipe ClothDrag-v1-depth --seed 0
"""

from __future__ import annotations

if __package__ in (None, ""):  # `python agents/train_ppo.py`: make `agents` importable
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import argparse
import sys
from pathlib import Path

from agents import common
from agents.experiment import Experiment


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default unless it is None (resolved later: from the entry, the recipe or the run)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        return action.help if action.default is None else super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.train_ppo", formatter_class=_HelpFormatter,
                                description=f"Train Stable-Baselines3 PPO on a registered env id (default "
                                            f"{common.TRAIN_ENV_ID}) or a named recipe of agents/hyperparams.")
    p.add_argument("--env", default=None,
                   help=f"registered Gymnasium env id (default: {common.TRAIN_ENV_ID}, or the --recipe's)")
    p.add_argument("--recipe", default=None, metavar="NAME",
                   help="train a named entry of agents/hyperparams/ppo*.yml (e.g. ClothDrag-v1-residual-deadzone): "
                        "its env id, env kwargs, evaluation env kwargs, hyperparameters and flag defaults "
                        "(eval_train, eval_freq, eval_episodes, save_freq, time_limit, update_threads, "
                        "schedule_progress, vec, heldout); flags given here win, --env-kwargs and --eval-env-kwargs "
                        "add to the recipe's")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO and of the env workers")
    p.add_argument("--total-timesteps", type=int, default=None,
                   help="env steps to train (default: n_timesteps of the hyperparameter entry); "
                        "with --resume, the total including the steps already done")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: from the yml)")
    p.add_argument("--env-kwargs", nargs="+", default=None, metavar="KW",
                   help='env constructor arguments: a JSON object or key=value pairs, e.g. rows=6 cols=6')
    p.add_argument("--params", nargs="+", default=None, metavar="KW",
                   help="override hyperparameter entries, key=value (e.g. n_steps=256 learning_rate=lin_1e-3)")
    p.add_argument("--conf", default=None,
                   help="hyperparameter yml (default: agents/hyperparams/ppo.yml; with --recipe, the ppo*.yml "
                        "file of agents/hyperparams that has the recipe)")
    p.add_argument("--vec", choices=["auto", *sorted(common.VEC_BACKENDS)], default=None,
                   help="vector-env backend of the training envs (default auto: native for ClothDrag ids, else "
                        "subproc; when resuming, the run's)")
    p.add_argument("--heldout", choices=["none", "train", "validation", "test"], default=None,
                   help="after training, evaluate the final model on every scene of this variation set "
                        "(agents.evaluate, with the random and scripted baselines) and write "
                        "<run>/heldout.md and heldout.json (default: none, or the recipe's)")
    p.add_argument("--log-dir", default="runs", help="parent directory of the run directories")
    p.add_argument("--run-name", default=None, help="run directory name (default: <env id or recipe>_s<seed>_<time>)")
    p.add_argument("--resume", default=None, metavar="PATH",
                   help="continue a run: its directory (final model, else latest checkpoint) or a model .zip")
    p.add_argument("--init-from", default=None, metavar="PATH",
                   help="start a new run from a trained run's policy and observation statistics (its final "
                        "model; like rl-zoo's --trained-agent): fine-tune it with other env kwargs, e.g. "
                        "another reward, and other hyperparameters; the observations must match")
    p.add_argument("--teacher", nargs="+", default=None, metavar="NPZ",
                   help="the planner as a teacher: agents.planner --out files (paths or globs) of training "
                        "scenes; the run starts from their behaviour clone (residual actions; agents/teacher.py)")
    p.add_argument("--teacher-copies", type=int, default=None,
                   help="noisy replays per planner episode, labelled back to the planner's path (DART; default 0)")
    p.add_argument("--teacher-noise", type=float, default=None,
                   help="std (m) of the smooth noise of those replays (default 0)")
    p.add_argument("--bc-epochs", type=int, default=None, help="epochs of the clone's fit (default 60)")
    p.add_argument("--bc-weight", type=float, default=None,
                   help="weight of the behaviour-cloning term during PPO (DAPG-style; default 0: none)")
    p.add_argument("--bc-decay", type=float, default=None,
                   help="factor on the BC term's weight per PPO update (default 0.98)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="env steps between evaluations (default: total/20); 0 disables evaluation")
    p.add_argument("--eval-env-kwargs", nargs="+", default=None, metavar="KW",
                   help="env keyword overrides of the evaluation env, e.g. variations=test (held-out scenes)")
    p.add_argument("--eval-train", action=argparse.BooleanOptionalAction, default=None,
                   help="also evaluate on the training env's settings (train_eval/evaluations.npz): the train "
                        "curve next to the held-out one (default: off, or the recipe's)")
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="episodes per evaluation (default 10; when resuming, the run's value)")
    p.add_argument("--save-freq", type=int, default=None,
                   help="env steps between checkpoints (default: total/10); 0 disables checkpoints")
    p.add_argument("--time-limit", type=float, default=None, metavar="MINUTES",
                   help="stop training (and save) after this many minutes of wall time")
    p.add_argument("--schedule-progress", choices=("steps", "budget"), default=None,
                   help="what the hyperparameter schedules (lin_<x>) count (default steps): steps (SB3's progress, "
                        "num_timesteps / total) or budget (whichever of --total-timesteps and --time-limit "
                        "runs out first, so lin_<x> reaches 0 at the time limit on a machine of any speed)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads (1 leaves the cores to the env workers)")
    p.add_argument("--update-threads", type=int, default=None,
                   help="torch CPU threads during PPO's updates, when the envs are idle (default: "
                        "--torch-threads); the rollouts keep --torch-threads")
    p.add_argument("--device", default="cpu", help="torch device")
    p.add_argument("--no-progress-bar", action="store_true", help="disable SB3's progress bar")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    return p


def make_experiment(argv: list[str] | None = None) -> Experiment:
    """The experiment of a command line (settings resolved and checked, nothing built yet)."""
    return Experiment(build_parser().parse_args(argv), argv)


def train(argv: list[str] | None = None) -> Path:
    """Run the script; returns the run directory."""
    return make_experiment(argv).run()


def main(argv: list[str] | None = None) -> int:
    return common.cli_main(train, argv)


if __name__ == "__main__":
    sys.exit(main())
