"""Re-runnable speed and quality benchmarks of casadi_sngp, each run as a module from the repository root.

    python -m bench.value_iteration    # V-iteration times; the batched CasADi transition against NumPy RK4
    python -m bench.sngp               # SNGP engine speed (5000 iterations, L = 200, 3,087 samples)
    python -m bench.nguyen             # SNGPRegressor against Operon and gplearn on Nguyen-1…8
    python -m bench.parallel_backends  # a reproduce run with --jobs 1, --jobs 2 and a Dask LocalCluster
    python -m bench.gym_pendulum       # our Baseline and RawGrid in Gymnasium's Pendulum-v1

Every benchmark prints the machine, the command and its figures, each speed figure beside a baseline
measured in the same run, and takes ``--smoke`` for a tiny budget (tests/test_bench.py). The studies that
chose the shipped defaults are in ``studies/``; bench/README.md has the latest figures.
"""
