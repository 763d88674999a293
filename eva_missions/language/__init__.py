"""Mission language: YAML mission files compiled into py_trees behaviour trees."""
