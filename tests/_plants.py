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

#: A 2 × 3 evaporator (steam, feed, vent → temperature and pressure), seconds: more MVs
#: than set-points, so a row's spectral estimate has fewer instruments than channels.
EVAPORATOR = """\
name = "evap"
time_unit = "s"
sample_time = 20.0

[[input]]
name = "STEAM"
unit = "kg/h"
op = 1200.0
low = 0.0
high = 3000.0

[[input]]
name = "FEED"
unit = "kg/h"
op = 5000.0
low = 2000.0
high = 8000.0

[[input]]
name = "VENT"
unit = "%"
op = 40.0
low = 0.0
high = 100.0

[[output]]
name = "TEMP"
unit = "degC"
op = 85.0
low = 60.0
high = 110.0

[[output]]
name = "PRES"
unit = "kPa"
op = 150.0
low = 100.0
high = 250.0

[[element]]
output = "TEMP"
input = "STEAM"
gain = 0.02
time_constant = 300.0
delay = 60.0

[[element]]
output = "TEMP"
input = "FEED"
gain = -0.004
time_constant = 400.0
delay = 100.0

[[element]]
output = "TEMP"
input = "VENT"
gain = -0.05
time_constant = 200.0
delay = 40.0

[[element]]
output = "PRES"
input = "STEAM"
k = 0.0002
integrator = true
delay = 20.0

[[element]]
output = "PRES"
input = "FEED"
gain = 0.002
time_constant = 500.0
delay = 140.0

[[element]]
output = "PRES"
input = "VENT"
gain = -1.5
time_constant = 60.0
delay = 20.0
"""

#: A 3 × 3 fired heater (fuel, feed, air → outlet temperature, flue O₂, draft), minutes,
#: with dead times of 1–8 samples and O2/FEED left empty (a new user's model).
FURNACE = """\
# Fired process heater (furnace), 3x3, time unit minutes, sample time 1 min
name = "furnace"
description = "fired heater: coil outlet temperature, flue O2, firebox draft"
time_unit = "min"
sample_time = 1.0

[[input]]
name = "FUEL"
unit = "t/h"
op = 3.0
low = 1.5
high = 4.5
description = "fuel gas flow"

[[input]]
name = "FEED"
unit = "t/h"
op = 120.0
low = 80.0
high = 150.0
description = "process feed flow"

[[input]]
name = "AIR"
unit = "kNm3/h"
op = 50.0
low = 35.0
high = 70.0
description = "combustion air flow"

[[output]]
name = "TOUT"
unit = "degC"
op = 380.0
low = 360.0
high = 400.0
description = "coil outlet temperature"

[[output]]
name = "O2"
unit = "%"
op = 3.0
low = 1.5
high = 6.0
description = "flue gas excess O2"

[[output]]
name = "DRAFT"
unit = "Pa"
op = -50.0
low = -100.0
high = -20.0
description = "firebox draft"

# TOUT row: slow, dead times 4, 3, 6 samples
[[element]]
output = "TOUT"
input = "FUEL"
gain = 10.0          # degC per t/h
time_constant = 12.0
delay = 4.0

[[element]]
output = "TOUT"
input = "FEED"
gain = -0.4          # negative gain
time_constant = 8.0
delay = 3.0

[[element]]
output = "TOUT"
input = "AIR"
gain = -0.15
time_constant = 15.0
delay = 6.0

# O2 row: fast; O2/FEED empty (no element)
[[element]]
output = "O2"
input = "FUEL"
gain = -1.2
time_constant = 2.0
delay = 1.0

[[element]]
output = "O2"
input = "AIR"
gain = 0.12
time_constant = 1.5
delay = 1.0

# DRAFT row
[[element]]
output = "DRAFT"
input = "FUEL"
gain = 3.0
time_constant = 3.0
delay = 2.0

[[element]]
output = "DRAFT"
input = "FEED"
gain = 0.05
time_constant = 10.0
delay = 8.0

[[element]]
output = "DRAFT"
input = "AIR"
gain = 1.0
time_constant = 0.5
delay = 1.0

[mpc]
horizon = 60
control_horizon = 5
r = [1.0, 1.0, 1.0]
rate_limits = [0.1, 3.0, 2.0]
"""
