"""Independent references for the driver model's kernels (``tests/reference/README.md``).

Each module computes one concept of ``docs/model.md`` by its own plain route (Python loops or
plain numpy). A reference reads the data it is fed (parameters, a road's arrays, a norm
context's segment lists) and never calls a function of ``aif_controller`` that computes what it
checks, so that a bug in a helper the kernels share cannot hide from it. Every call of the
production code goes through :mod:`.production`.
"""
