"""The physics core: pure functions of (Config, Params, State) — the operators, the neighbour
search, the pressure Poisson equation, the walls, shifting, motions, probes and one step."""
