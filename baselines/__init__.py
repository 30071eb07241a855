"""Other repairers compared with MORTAR (SafeExp, Nelder-Mead, COBYLA); filled in by the
repair issues, kept here so the package layout matches the design."""
