"""The paper's experiment pipeline: runs over seeds (experiment), their statistics (run_stats),
learning curves (plot_runs), controller baselines (dodge_baselines) and low-level paths
(low_paths). Each module runs as `python -m wdodge.experiments.<name>`."""
