"""Arm files the tests share: the paper's Table 1 link in the ``[beam]``/``[hub]`` form and in the
``[[link]]`` form (the same arm), to which a test appends its own sections."""

#: Table 1 as a single-link file
TABLE1_BEAM = """[beam]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
[hub]
inertia = 5.8598e-4
"""
#: Table 1 as one [[link]] table (append another for a two-link arm)
TABLE1_LINK = """[[link]]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
hub_inertia = 5.8598e-4
"""
