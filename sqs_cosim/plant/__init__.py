"""Our own plant FMU: its variable table, code generation, gcc build and reference result."""
