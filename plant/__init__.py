"""The thesis quadrotor (Bresciani, Lund 2008) as a simulation: docs/plant.md.

plant.params   the parameter set (plant/data/thesis.toml) and the thesis's derived figures
plant.effects  the flight effects of docs/effects.md
plant.model    one vehicle: state layout, equations, RK4 (plain floats)
plant.batch    N vehicles at once (numpy), the same equations
plant.cli      quadhil params / quadhil simulate
"""
