import os

# Tests run single-threaded torch so that timings and results are stable on small machines.
os.environ.setdefault("OMP_NUM_THREADS", "1")
