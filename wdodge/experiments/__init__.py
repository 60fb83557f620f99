"""The paper's experiment pipeline: runs over seeds (experiment), their statistics (run_stats),
learning curves (plot_runs), controller baselines (dodge_baselines), low-level paths
(low_paths) and the headline table of docs/headline.md (headline). Each module runs as
`python -m wdodge.experiments.<name>`."""
