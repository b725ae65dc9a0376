"""The course around the library: its website and the switch that shortens long sweeps.

site           the course as a static website: the lessons executed, then built by Sphinx with myst-nb
execution      the lessons executed for it, each in a process of its own, a hung cell given a second run
api_reference  the API reference, generated from the docstrings by autodoc
testmode       the one switch that shortens long sweeps when the notebooks run under the tests
"""
