"""The shipped grids' PSS/E files (package data), each under its own licence (gfm_env.grid.GRIDS)."""
