"""Causal discovery with link assumptions: what the data say, and what you already know.

PCMCI (tigramite) with hsitool's fast GPDC test on the human-goal sample log; then the same with
a link forbidden (theta_g -> v: heading does not set speed here) and one required (v -> d_g:
walking changes the distance). A required link is always tested and reported with its measured
strength and p-value; a forbidden one is never tested.

    python examples/discovery_link_assumptions.py [OUT_DIR]
"""

from __future__ import annotations

from pathlib import Path

from hsitool.causal import CausalGraph, run_discover
from hsitool.causal.params import DiscoverParams
from hsitool.features import compute_features
from hsitool.features.params import FeatureParams
from hsitool.view.samples import example_args


def show(title: str, graph: CausalGraph) -> None:
    print(title)
    for link in graph.links:
        print(
            f"  {link.source} -> {link.target} (lag {link.lag}): "
            f"strength {link.strength:.3f}, p = {link.p_value:.3g}"
        )


def main(out_dir: Path, samples: Path) -> None:
    feats = out_dir / "features"
    compute_features(
        samples / "human_goal_thor.mcap", feats, FeatureParams(scenario="human-goal", rate=5.0)
    )

    free = run_discover(feats, out_dir / "graph", DiscoverParams(test="gpdc-fast", seed=0))
    show("learnt from the data:", free)

    known = run_discover(
        feats,
        out_dir / "graph_assumed",
        DiscoverParams(test="gpdc-fast", seed=0, forbid=("theta_g->v",), require=("v->d_g",)),
    )
    show("with theta_g->v forbidden and v->d_g required:", known)
    assert not any((lk.source, lk.target) == ("theta_g", "v") for lk in known.links)
    assert any((lk.source, lk.target) == ("v", "d_g") for lk in known.links)
    print(f"graphs: {out_dir / 'graph' / 'graph.png'}, {out_dir / 'graph_assumed' / 'graph.png'}")


if __name__ == "__main__":
    args = example_args(__doc__.splitlines()[0])
    main(args.out_dir, args.samples)
