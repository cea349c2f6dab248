"""Agent 1's on-board chain as dependency-free C (``slungload export onboard``).

:mod:`slungload.onboard.chain` composes the chain from the components the simulation
runs (Eq. 38, the estimator, the payload controller, force reconstruction, Theorem 1);
:mod:`slungload.onboard.export` generates its C, the hand-written API, the replay harness
and the README, and compiles, replays and measures it where a C compiler is found;
:mod:`slungload.onboard.mpc` the transport MPC's part of it (its tables and C, and a
recorded run of the Python MPC to check them against).
"""
