"""Test-suite settings. Generated C code is compiled without optimisation here: on a fresh machine
the compile time of the model's large functions (minutes at -O1/-O2) would dominate the suite, while
the short simulations in the tests hardly feel the slower code. Benchmarks and users keep -O1/-O2."""
import os

os.environ.setdefault("ANKLEREHAB_COMPILE_OPT", "-O0")
