"""The plant FMU: its variable table, code generation, build, and the fast stepping path."""
