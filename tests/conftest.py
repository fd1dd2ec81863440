import os

# Tests run single-threaded torch so that timings and results are stable on small machines.
os.environ.setdefault("OMP_NUM_THREADS", "1")

# Records the tests make come from this working tree, which is uncommitted while it is being
# developed; the leaderboards' refusal of such records is tested on its own (test_leaderboard.py).
os.environ.setdefault("GSD_BENCH_ALLOW_DIRTY", "1")
