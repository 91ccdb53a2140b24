"""Learning: GMM/GMR, the paper-1 loss, DMPs and the torch planners. Pure maths and
torch; it imports nothing robot-specific. Filled by the learning issues; nothing is
exported yet."""

__all__: list[str] = []
