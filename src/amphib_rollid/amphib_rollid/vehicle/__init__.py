"""Vehicle-dynamics half of the compare/localise/learn/add/ladder loop (issue 6).

Pure (no rclpy): reads a recorded run (MCAP), replays its driver inputs through
:class:`amphib_dynamics.vehicle.AmphibVehicle`, compares, ranks missing effects.

Modules: :mod:`.run` (load a run), :mod:`.replay` (simulate with recorded inputs),
:mod:`.compare` (noise floor, metrics per phase), :mod:`.effects` (the library),
:mod:`.diagnose` (diagnose, ladder), :mod:`.report` (HTML + PNG), :mod:`.model` (which
parameter set a run is compared with).
"""
