"""The scene-variation cache on the command line: list its files, or prune those this code can
never use again (:func:`cloth_env.envs.variations.prune_cache`).

    python -m cloth_env.cache                      # list
    python -m cloth_env.cache --prune --dry-run    # what would go
    python -m cloth_env.cache --prune
"""
import sys

from .envs.variations import cache_dir, prune_cache


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m cloth_env.cache",
                                description="List or prune the scene-variation cache "
                                            f"(now {cache_dir()}).")
    p.add_argument("--prune", action="store_true", help="delete the files this code can never use again")
    p.add_argument("--dry-run", action="store_true", help="with --prune: list them, delete nothing")
    a = p.parse_args(argv)
    if a.dry_run and not a.prune:
        p.error("--dry-run needs --prune")
    files = sorted(cache_dir().glob("variations-*.npz")) if cache_dir().is_dir() else []
    if not a.prune:
        for f in files:
            print(f"{f}  {f.stat().st_size / 1e6:.1f} MB")
        print(f"{len(files)} cache file(s) in {cache_dir()}")
        return 0
    stale = prune_cache(dry_run=a.dry_run)
    for f in stale:
        print(("would delete " if a.dry_run else "deleted ") + str(f))
    n = sum(f.suffix == ".npz" for f in stale)
    print(f"{n} of {len(files)} cache file(s) {'stale' if a.dry_run else 'deleted'}, {len(files) - n} kept; "
          f"{len(stale) - n} leftover .tmp file(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
