"""The course around the library: its website and the switch that shortens long sweeps.

site      the course as a static website: every lesson executed, then built by Sphinx with myst-nb
testmode  the one switch that shortens long sweeps when the notebooks run under the tests
"""
