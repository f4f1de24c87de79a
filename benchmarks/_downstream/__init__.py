"""The downstream benchmark's parts (benchmarks/downstream.py is its command line), in the order data flows.

- ``configs``: what decides a result: the configs, the methods, and each cell's settings (a change reruns it);
- ``runner``: child processes with their logs, and the cached build step every shared folder is made by;
- ``datasets``: the per-task shared steps (demos, fine-tuned models, augmented sets, policy views);
- ``cells``: one (task, method, seed) cell: train ACT, choose its checkpoint, evaluate, write the ledger;
- ``report``: the table, the paired gaps, the issue's target, the JSON and the chart.
"""
