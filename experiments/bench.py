"""DecTL benchmarks: each subcommand prints one table (``--json PATH`` also writes its rows; docs/benchmarks.md).

    python experiments/bench.py envs        # batched domains at B in {1, 64, 1024, 16384} vs their PettingZoo views
    python experiments/bench.py quadrotor   # quadrotor physics (vehicle-steps/s) and decision epochs/s at W worlds
    python experiments/bench.py driving     # highway-env: raw vs the PettingZoo view vs env=intersection/highway,
                                            # in process and on worker processes, beside TorchRL's ParallelEnv
    python experiments/bench.py external    # env=pettingzoo (both adapters) vs the raw PettingZoo env
    python experiments/bench.py workers     # env=pettingzoo with its copies on 0, 1 and 2 Ray actors
    python experiments/bench.py memory      # MAST state size at B=65536 and resident memory over 10^4 steps
    python experiments/bench.py train       # dec_hdrqn on mast_reference 4x4 and 6x6: speed and time to target
    python experiments/bench.py sweep       # the C1 preset's sweep: one run at a time vs seed-batched jobs
    python experiments/bench.py distill     # distillation updates/s and traces/s, one session vs ten
    python experiments/bench.py advising    # a training step (act, step, learn) of every teaching baseline vs none
    python experiments/bench.py lectr       # the LeCTR main job, today's defaults and the previous settings
    python experiments/bench.py launchers   # wall-clock of one small sweep with the basic, joblib and Ray launchers
    python experiments/bench.py fsc         # finite-state controllers: exact evaluations/s, Monte Carlo joint
                                            # steps/s, one G-DICE iteration on NAMO alone and seed-batched
    python experiments/bench.py hbni        # classification filters: frames/s of one stream and of many, and
                                            # the HBNI sampler's sweep time

``python experiments/bench.py <subcommand> --help`` lists a subcommand's own options. An env-step is one joint step
of one episode, measured through ``step_and_maybe_reset`` (the collectors' path, auto-reset included) with random
actions; each figure is the median of ``--repeats`` timings. A new benchmark is a function ``bench_<name>(args)``
that prints its table and returns its rows (a module in ``experiments/benchmarks/``) and one ``add(...)`` line with
its options in ``parser()``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from experiments.benchmarks.domains import (  # noqa: E402
    DRIVING_CASES,
    bench_driving,
    bench_envs,
    bench_memory,
    bench_quadrotor,
)
from experiments.benchmarks.external import WORKER_CASES, bench_external, bench_workers  # noqa: E402
from experiments.benchmarks.fsc import bench_fsc  # noqa: E402
from experiments.benchmarks.launchers import LAUNCHERS, bench_launchers  # noqa: E402
from experiments.benchmarks.perception import bench_hbni  # noqa: E402
from experiments.benchmarks.teaching import bench_advising, bench_lectr  # noqa: E402
from experiments.benchmarks.training import bench_distill, bench_sweep, bench_train  # noqa: E402

BATCHES = [1, 64, 1024, 16384]


def _options(*arguments: tuple[tuple, dict]) -> argparse.ArgumentParser:
    """A parent parser holding a group of options that several subcommands share."""
    parent = argparse.ArgumentParser(add_help=False)
    for flags, kwargs in arguments:
        parent.add_argument(*flags, **kwargs)
    return parent


COMMON = _options((("--json",), {"type": Path, "default": None, "help": "also write the rows as JSON to this path"}),
                  (("--threads",), {"type": int, "default": 0, "help": "torch threads (0: torch's default)"}))
TIMING = _options((("--repeats",), {"type": int, "default": 3, "help": "timings per figure (the median is reported)"}),
                  (("--seconds",), {"type": float, "default": 0.5, "help": "minimum seconds per timing"}),
                  (("--min-calls",), {"type": int, "default": None,
                                      "help": "minimum calls per timing (default: each timing's own, 2-200)"}))
DEVICE = _options((("--device",), {"default": "cpu"}),)


def _batches(default: list[int]) -> argparse.ArgumentParser:
    return _options((("--batches",), {"type": int, "nargs": "+", "default": default,
                                      "help": f"batch sizes (default {default})"}),)


def parser() -> argparse.ArgumentParser:
    """The CLI: one subparser per benchmark, each with only the options it reads."""
    main = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawTextHelpFormatter,
                                   epilog=__doc__.split("\n\n")[1])
    subcommands = main.add_subparsers(dest="what", required=True, metavar="subcommand", help="(listed below)")

    def add(name: str, run, *parents: argparse.ArgumentParser, **defaults) -> argparse.ArgumentParser:
        sub = subcommands.add_parser(name, parents=[COMMON, *parents], description=run.__doc__)
        sub.set_defaults(run=run, **defaults)
        return sub

    add("envs", bench_envs, TIMING, DEVICE, _batches(BATCHES))
    add("quadrotor", bench_quadrotor, TIMING).add_argument(
        "--worlds", type=int, nargs="+", default=[1, 16, 64, 256], help="worlds of 2 quadrotors per batch")
    add("driving", bench_driving, TIMING, seconds=3.0).add_argument(  # a highway-env step costs ~0.1 s
        "--scenarios", nargs="+", choices=list(DRIVING_CASES), default=list(DRIVING_CASES), help="highway-env scenarios")
    add("external", bench_external, TIMING)
    workers = add("workers", bench_workers, TIMING)
    workers.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2], help="Ray actors holding the copies")
    workers.add_argument("--envs", nargs="+", choices=list(WORKER_CASES), default=None, metavar="LABEL",
                         help=f"only these rows (default: all of {list(WORKER_CASES)})")
    memory = add("memory", bench_memory, DEVICE)
    memory.add_argument("--batch", type=int, default=65536, help="MAST episodes stepped at once")
    memory.add_argument("--steps", type=int, default=10_000, help="steps to run (≥ 102)")
    train = add("train", bench_train)
    train.add_argument("--grids", type=int, nargs="+", default=[4, 6], help="grid sizes")
    train.add_argument("--seeds", type=int, default=3, help="seeds per grid (median reported)")
    train.add_argument("--seconds", type=float, default=120.0, help="wall-clock seconds per run")
    train.add_argument("--algo", nargs="+", default=[], metavar="KEY=VALUE",
                       help="dec_hdrqn settings other than the defaults, e.g. batch_size=128 lr=0.002")
    sweep = add("sweep", bench_sweep)
    sweep.add_argument("--grids", type=int, nargs="+", default=[3, 4, 5, 6], help="grid sizes")
    sweep.add_argument("--seeds", type=int, default=10, help="seeds per cell")
    sweep.add_argument("--frames", type=int, default=5_000, help="frames per run")
    sweep.add_argument("--sample", type=int, default=2, help="seeds per cell timed alone (scaled to --seeds)")
    add("distill", bench_distill, TIMING, DEVICE).add_argument(
        "--sessions", type=int, nargs="+", default=[1, 10], help="sessions (seeds) per job")
    add("advising", bench_advising, TIMING, DEVICE, _batches([1024]))
    lectr = add("lectr", bench_lectr)
    lectr.add_argument("--cases", nargs="+", choices=["main job", "previous main job's settings"],
                       default=["main job", "previous main job's settings"], help="which settings of the main job")
    lectr.add_argument("--overrides", nargs="*", default=[], help="further overrides of every case (budget=smoke)")
    lectr.add_argument("--keep", default=None, help="keep each case's run directory under this folder")
    launchers = add("launchers", bench_launchers)
    launchers.add_argument("--jobs", type=int, default=8, help="jobs of the sweep")
    launchers.add_argument("--launchers", nargs="+", choices=list(LAUNCHERS), default=list(LAUNCHERS),
                           help="Hydra launchers to time")
    fsc = add("fsc", bench_fsc, TIMING, DEVICE, _batches([10_000, 100_000, 1_000_000]))
    fsc.add_argument("--controllers", type=int, default=1000, help="controllers per exact evaluation")
    fsc.add_argument("--runs", type=int, nargs="+", default=[1, 10], help="seed-batched runs of a G-DICE iteration")
    hbni = add("hbni", bench_hbni, TIMING, _batches([1, 1000, 10000]))
    hbni.add_argument("--classes", type=int, nargs="+", default=[3, 9], help="class counts (3: C12; 9: the quadrotor "
                                                                              "lattice's cells)")
    hbni.add_argument("--draws", type=int, default=64, help="posterior draws of the HBNI filters")
    return main


def spelled_as_before(argv: list[str]) -> list[str]:
    """The flat option list's spelling as the subcommands': ``train --sweep`` / ``train --distill`` are ``sweep`` /
    ``distill``, and an option prefixed by its subcommand (``--sweep-frames``, ``--memory-steps``) is its own
    (``--frames``, ``--steps``)."""
    if argv[:1] == ["train"]:
        for flag in ("--sweep", "--distill"):
            if flag in argv:
                argv = [flag[2:], *(a for a in argv[1:] if a != flag)]
    if not argv:
        return argv
    prefix = f"--{argv[0]}-"
    return [argv[0], *(f"--{a[len(prefix):]}" if a.startswith(prefix) else a for a in argv[1:])]


def main(argv: list[str] | None = None) -> list[dict]:
    args = parser().parse_args(spelled_as_before(list(sys.argv[1:] if argv is None else argv)))
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"# bench {args.what}: torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"device {getattr(args, 'device', 'cpu')}")
    rows = args.run(args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return rows


if __name__ == "__main__":
    main()
