"""Floor 1, the model: INFANTE's parameters and printed numbers, the plant, the paths, the guidance and
backstepping laws, the inner controllers (robust state feedback, corrected laws, ANFSMC) and the
disturbances, each a templated Drake ``LeafSystem`` (or a Drake primitive)."""
