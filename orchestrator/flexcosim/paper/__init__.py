"""The paper's examples: runs, metrics, claims, the demo."""
