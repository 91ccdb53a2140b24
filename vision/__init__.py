"""Vision: camera model, virtual bird's-eye camera (paper 1, eqs. 1-3) and the G
correction (eq. 4). Filled by the vision issue; nothing is exported yet."""

__all__: list[str] = []
