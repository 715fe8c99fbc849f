import argparse
import sys

from validation.runner import main

p = argparse.ArgumentParser(prog="python -m validation")
p.add_argument("cases", nargs="*")
p.add_argument("--quick", action="store_true")
p.add_argument("--out", default="reports")
a = p.parse_args()
sys.exit(main(a.cases, quick=a.quick, out=a.out))
