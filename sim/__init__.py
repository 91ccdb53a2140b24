"""The simulated table world: scenes, rendering, teachers, cleaning physics and
metrics. Filled by the simulated-world issue; nothing is exported yet."""

__all__: list[str] = []
