"""System assembly and solvers: state layout, integrator tableaux, kernel generation."""
