"""``python -m validation [CASE ...] [--all] [--quick] [--backend cpu|cuda|auto] [--out DIR] [--stale]
[--scheduler local|ADDRESS [--workers N] [--threads T]]``.

``--all`` runs every case (an empty case list is an error); writing to reports/ also rewrites the
README's generated blocks and reports/summary.md. ``--stale`` lists the reports whose recorded
source hash differs from the tree, runs nothing.
"""
import argparse
import sys

from validation.runner import CASES, main, print_stale


def cli(argv=None):
    p = argparse.ArgumentParser(prog="python -m validation", description="run validation cases, write reports/")
    p.add_argument("cases", nargs="*", help=f"case names: {', '.join(CASES)}")
    p.add_argument("--all", action="store_true", help="run every case")
    p.add_argument("--quick", action="store_true", help="the short version of each case")
    p.add_argument("--backend", default="cpu", choices=("cpu", "cuda", "auto"))
    p.add_argument("--out", default="reports")
    p.add_argument("--stale", action="store_true", help="list stale reports (recorded source hash differs); run nothing")
    p.add_argument("--no-readme", action="store_true", help="do not rewrite the README's generated blocks")
    p.add_argument("--scheduler", help="run the cases as Dask tasks: 'local' (a local cluster) or an address")
    p.add_argument("--workers", type=int, help="local cluster: worker processes")
    p.add_argument("--threads", type=int, help="numba threads per case task")
    a = p.parse_args(argv)
    if a.stale:
        return print_stale(a.out)
    if a.scheduler:
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("error: --scheduler needs Dask distributed: pip install 'volcano-sph[sweep]'", file=sys.stderr)
            return 2
    return main(a.cases, quick=a.quick, out=a.out, backend=a.backend, all_cases=a.all,
                readme=False if a.no_readme else None, scheduler=a.scheduler, workers=a.workers, threads=a.threads)


if __name__ == "__main__":
    sys.exit(cli())
