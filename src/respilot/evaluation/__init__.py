"""The paper's evaluation: workspace metrics (Algorithm 1) and, later, operators, sweeps and reports."""
