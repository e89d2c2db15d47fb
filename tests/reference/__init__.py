"""Independent reference implementations used as test oracles (they never import cftlab)."""
