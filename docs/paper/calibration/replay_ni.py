"""Does the |S_n| curve depend on N_i? Replay a real run's experiences at a smaller N_i.

Takes the experiences each generation of an evolved store dreamt of (real planned and
executed grasps) and dreams them again, generation after generation, on a manifold of
``--samples`` configurations (a fresh uniform generation 0, the same Alg. 1 and BIC as
``gmctl dream``). N_r is proportional to N_i (Eq. 6), so |S_n| per 10^5 should follow the
store's own curve. The planner is not re-run: the experiences are the store's.

With ``--keep-share``, each generation dreams of only that share of its experiences (a seeded
random subset): does a run with fewer successful grasps per generation settle sooner?

    .venv/bin/python docs/paper/calibration/replay_ni.py paper-store/balanced --samples 25000
    .venv/bin/python docs/paper/calibration/replay_ni.py paper-store/aggressive --samples 50000 --keep-share 0.75
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from gmctl.hand.collision import SelfCollisionChecker, sample_free
from gmctl.hand.model import LOWER, UPPER
from gmctl.manifold.dream import generation_rng
from gmctl.manifold.evolve import EvolutionParams, em_seed, evolve
from gmctl.manifold.gmm import BicSettings
from gmctl.store import Store


def main() -> None:
    """Print one JSON line per replayed generation: its |S_n| here and in the store, per 10^5."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store")
    parser.add_argument("--samples", type=int, default=25_000)
    parser.add_argument("--generations", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep-share", type=float, default=1.0)
    args = parser.parse_args()
    store = Store(Path(args.store))
    infos = [i for i in store.generations() if i.index > 0]
    if args.generations:
        infos = infos[: args.generations]
    params = EvolutionParams(**{k: v for k, v in infos[0].params.items() if k in ("beta", "rho", "sigma", "m_max")},
                             n_samples=args.samples)
    bic = BicSettings()
    with SelfCollisionChecker() as checker:
        samples = sample_free(args.samples, rng=generation_rng(args.seed, 0), checker=checker)
        parent = None
        for info in infos:
            generation = store.load_generation(info.index)
            experiences = generation.experience_joints
            if args.keep_share < 1.0:  # a subset of its own seed: the dream's rng stays as it was
                kept = max(1, round(args.keep_share * len(experiences)))
                pick = np.random.default_rng([args.seed, info.index, 1]).choice(len(experiences), kept, replace=False)
                experiences = experiences[np.sort(pick)]
            rng = generation_rng(args.seed, info.index)
            result = evolve(samples, experiences, params, rng, checker, LOWER, UPPER,
                            warm_start=parent, gmm_seed=em_seed(args.seed, info.index), bic_settings=bic,
                            full_scan=bic.full_scan(info.index, parent is not None))
            samples, parent = result.samples, result.mixture
            stored = int(info.stats["new_samples"]) * 100_000 / int(info.params["n_samples"])
            print(json.dumps({"generation": info.index, "experiences": int(len(experiences)),
                              "replay_per_1e5": result.new_samples * 100_000 / args.samples,
                              "store_per_1e5": stored, "components": result.components}), flush=True)


if __name__ == "__main__":
    main()
