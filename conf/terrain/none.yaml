# No terrain: no clearance rows in the allocation; the terrain metrics use flat ground at z = 0.
surface: null
