"""Floor 3, closed loops: typed scenarios (and their YAML files), the Diagram builders of Figs. 5-9,
the metrics of a run and the health checks of a running state.  Imports only the floors below."""
