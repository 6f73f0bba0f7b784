"""Small plants the tests write as model files."""

#: A 2 × 2 tank (heater FH and cooler FC → temperature TT and level LT), minutes.
PLANT = """\
name = "tank"
time_unit = "min"
sample_time = 1.0

[[input]]
name = "FH"
unit = "%"
op = 50.0
low = 0.0
high = 100.0

[[input]]
name = "FC"
unit = "%"
op = 50.0
low = 0.0
high = 100.0

[[output]]
name = "TT"
unit = "degC"
op = 40.0
low = 30.0
high = 50.0

[[output]]
name = "LT"
unit = "%"
op = 50.0
low = 20.0
high = 80.0

[[element]]
output = "TT"
input = "FH"
gain = 0.5
time_constant = 5.0
delay = 1.0

[[element]]
output = "TT"
input = "FC"
gain = -0.4
time_constant = 4.0
delay = 1.0

[[element]]
output = "LT"
input = "FH"
gain = 0.3
time_constant = 6.0
delay = 2.0

[[element]]
output = "LT"
input = "FC"
gain = 0.35
time_constant = 8.0
delay = 1.0
"""
