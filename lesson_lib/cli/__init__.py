"""The command line, ``python -m lesson_lib``.

main       the sub-commands and their options
arguments  the argument checks: one-line errors naming the argument, exit code 2
"""
